/*
 * main.c - the autopilot core as firmware on QEMU mps2-an386 (Cortex-M4F): processor-in-the-loop.
 *
 * The float build of the C core (auv_step, the defaults of the generated parameter table) flies
 * the samples the plant sends over UART0 as MAVLink 2 (the mavgen C library, parsed byte by byte
 * on one channel) and answers each with the fin command, as autopilot/runtime/loop.py does in
 * lockstep. The protocol (README.md of this directory):
 *
 *   host -> firmware: ODOMETRY (331) from the plant (sysid 1, compid 25) = one navigation sample;
 *     ACTUATOR_OUTPUT_STATUS (375) the fin's feedback (counted, unused); HEARTBEAT (0) with
 *     system_status MAV_STATE_POWEROFF = the end of the run (final report, then semihosting
 *     SYS_EXIT: QEMU exits 0); DISTANCE_SENSOR (132): counted unsupported (no bottom following
 *     here); anything else counted and dropped.
 *   firmware -> host (sysid 1, compid 1): per new valid sample HIL_ACTUATOR_CONTROLS (93) then
 *     DEBUG_FLOAT_ARRAY (350) "AUV_ROW"; NAMED_VALUE_INT (252) counters every 200 samples and at
 *     the end; HEARTBEAT (0) at 1 Hz; STATUSTEXT (253) for events.
 *
 * Validation of a sample is that of autopilot/runtime/mavlink_codec.py sample_from_fields, in
 * double (newlib's soft double, as Python's float), with the limits of shared.toml [link]
 * (AUV_LINK_*); the control time is loop.py's lockstep t = k h, k = round(time_usec / (h 1e6)),
 * in double; the float values handed to auv_step are those the host's float build gets from
 * Python (doubles rounded to float32).
 *
 * Watchdog: with no new valid sample for FS_SENS_TMO_S (the parameter, default 0.5 s) after the
 * first one, the held command becomes 0 (neutral fin) and is sent at 10 Hz (flags 0, not
 * lockstep) until a new valid sample clears it.
 *
 * No heap; everything static; bad input is counted and dropped, never trusted.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "auv_core.h"
#include "board.h"
#ifdef AUV_PIL_3D
#include "auv_pil3_gen.h" /* the two planes' vehicles (tools/gen_pil3.py, generated at build time) */
#include "lawnmower.h"
#endif

/* the mavgen library: one channel, no signing code (signed frames are refused, see rx_message),
 * its own parse buffers given by us (mavlink_frame_char_buffer) */
#define MAVLINK_COMM_NUM_BUFFERS 1
#define MAVLINK_NO_SIGNATURE_CHECK
#define MAVLINK_NO_SIGN_PACKET
#include "common/mavlink.h"

#ifndef AUV_FW_VERSION
#define AUV_FW_VERSION "0.1.0"
#endif

/* ---- link constants ----------------------------------------------------------------------- */
#define PLANT_SYSID 1u
#define PLANT_COMPID MAV_COMP_ID_USER1
#define FW_SYSID 1u
#define FW_COMPID MAV_COMP_ID_AUTOPILOT1

/** Report the counters every this many new valid samples. */
#define REPORT_EVERY 200u
/** Heartbeat period [ms]. */
#define HEARTBEAT_MS 1000u
/** Neutral command period while the watchdog is tripped [ms] (10 Hz). */
#define WDG_SEND_MS 100u
/** At most this many STATUSTEXT per STATUSTEXT_WINDOW_MS (the rest are counted, not sent). */
#define STATUSTEXT_MAX 4u
#define STATUSTEXT_WINDOW_MS 1000u
/** A frame the parser is inside of with no byte for this long is given up [ms] and its bytes
 *  after the start byte are parsed again (a start byte in garbage must not swallow the next
 *  real frame while the plant waits for an answer). A real frame's bytes come back to back
 *  (about 50 us apart under QEMU); one given up by a longer stall of the host is lost like a
 *  dropped datagram (the plant's lockstep retransmission answers it). Well below the watchdog's
 *  FS_SENS_TMO_S. */
#define RX_FRAME_TIMEOUT_MS 200u

/* The AUV_ROW layout (AUV_PIL_ROW_*) and the counters (AUV_PIL_COUNTER_*, their names
 * AUV_PIL_COUNTERS) are generated from autopilot/data/shared.toml into auv_shared_gen.h, the
 * same table sim_plant/processes/pil.py reads. */
#define PIL_NAME(n) #n,
static const char *const k_counter_names[AUV_PIL_COUNTER_COUNT] = {AUV_PIL_COUNTERS(PIL_NAME)};
#undef PIL_NAME
/* the row's terms of an OK step: X_E .. V_D, contiguous */
#define ROW_TERMS_FIRST AUV_PIL_ROW_X_E
#define ROW_TERMS_N (AUV_PIL_ROW_V_D - AUV_PIL_ROW_X_E + 1)
/* the row fits the message's array (C99: a negative array size fails the build) */
extern char pil_row_fits[(AUV_PIL_ROW_COUNT <= MAVLINK_MSG_DEBUG_FLOAT_ARRAY_FIELD_DATA_LEN) ? 1 : -1];

/* ---- static state ------------------------------------------------------------------------- */
static auv_config g_cfg; /* the 3-D image: the vertical plane's */
#ifndef AUV_PIL_3D
static auv_state g_st;
static auv_output g_out;
#endif

static mavlink_message_t g_rx_buf;   /* the parser's frame in progress */
static mavlink_status_t g_rx_status; /* the parser's state */
static mavlink_message_t g_rx_msg;   /* the last complete frame */
static mavlink_status_t g_rx_rstatus;
static mavlink_message_t g_tx_msg;
static uint8_t g_tx_bytes[MAVLINK_MAX_PACKET_LEN];

/* the bytes of the frame in progress (from its start byte), and the bytes to parse again */
static uint8_t g_cur[MAVLINK_MAX_PACKET_LEN];
static uint16_t g_cur_n;
static uint8_t g_replay[MAVLINK_MAX_PACKET_LEN];
static uint16_t g_replay_pos, g_replay_len;
static uint32_t g_rx_last_ms;

static uint32_t g_n[AUV_PIL_COUNTER_COUNT]; /* the link's counters (AUV_PIL_COUNTER_*) */
static double g_h;           /* s, control period 1 / CTRL_RATE_HZ in double (loop.py's h) */
static uint32_t g_tmo_ms;    /* ms, FS_SENS_TMO_S */
static float g_cmd;          /* rad, the held command (the last one sent; 0 while tripped) */
static int g_has_last;       /* a sample was answered */
static uint64_t g_last_usec; /* its time_usec */
static float g_last_cmd;     /* the command it was answered with */
static int g_has_valid;      /* a new valid sample was stepped (the watchdog runs) */
static uint32_t g_valid_ms;  /* ms, when the last one arrived */
static int g_tripped;
static uint32_t g_wdg_next_ms, g_hb_next_ms;
static uint32_t g_text_window_ms, g_text_n;
static int g_has_diag;
static float g_terms[ROW_TERMS_N]; /* the last OK step's terms (row X_E .. V_D) */
static int g_done;

#ifdef AUV_PIL_3D
/* ---- the 3-D image (-DAUV_PIL_3D): both fin pairs, auv_step3 (README.md, "The 3-D image") --- */
/** DEBUG_FLOAT_ARRAY array_id of the host's path message "AUV_PATH" (and of this image's answer
 *  NAMED_VALUE_INT "PATH_SEGS"): data[0] kind (1 = lawnmower), data[1..5] LEGS, LENGTH_M,
 *  SPACING_M, RADIUS_M, the depth [m] of autopilot/path3d.py Lawnmower. */
#define PATH_ARRAY_ID 2u
#define PATH_KIND_LAWNMOWER 1.0f
/* the horizontal terms of the row, contiguous: H_X_D .. H_W1_NORM */
#define ROW_H_FIRST AUV_PIL_ROW_H_X_D
#define ROW_H_N (AUV_PIL_ROW_H_W1_NORM - AUV_PIL_ROW_H_X_D + 1)
static auv_config g_cfg_h;  /* the horizontal plane (g_cfg: the vertical one) */
static auv_hpath g_hp;      /* the path's horizontal curve */
static auv_state3 g_st3;
static auv_output3 g_out3;
static int g_path_ok;       /* a path was received and both planes configured */
static int g_started;       /* the state was set at the first valid sample (loop3.py) */
static float g_rud;         /* rad, the held rudder command */
static float g_last_rud;    /* the rudder command the last answered sample got */
static float g_rud_tx;      /* the rudder command of the next HIL_ACTUATOR_CONTROLS */
static int g_has_diag_h;
static float g_terms_h[ROW_H_N]; /* the last OK horizontal step's terms (row H_X_D ..) */
#endif

/* ---- transmit ------------------------------------------------------------------------------ */
static void tx_send(void)
{
    uint16_t n = mavlink_msg_to_send_buffer(g_tx_bytes, &g_tx_msg);
    uart_write(g_tx_bytes, n);
}

/** MAVLink's fixed-size char field from a C string (zero padded; no terminator at full length). */
static void fixed_str(char *dst, size_t cap, const char *src)
{
    size_t i;
    for (i = 0; i < cap && src[i] != '\0'; ++i) {
        dst[i] = src[i];
    }
    for (; i < cap; ++i) {
        dst[i] = '\0';
    }
}

static void send_heartbeat(void)
{
    mavlink_msg_heartbeat_pack(FW_SYSID, FW_COMPID, &g_tx_msg, MAV_TYPE_SUBMARINE,
                               MAV_AUTOPILOT_GENERIC,
                               MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_SAFETY_ARMED, 0u,
                               g_tripped ? MAV_STATE_CRITICAL : MAV_STATE_ACTIVE);
    tx_send();
}

static void send_text(uint8_t severity, const char *text)
{
    char buf[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN];
    uint32_t now = board_ms();
    if (now - g_text_window_ms >= STATUSTEXT_WINDOW_MS) {
        g_text_window_ms = now;
        g_text_n = 0;
    }
    if (g_text_n >= STATUSTEXT_MAX) {
        g_n[AUV_PIL_COUNTER_TX_TXTDROP]++;
        return;
    }
    g_text_n++;
    fixed_str(buf, sizeof buf, text);
    mavlink_msg_statustext_pack(FW_SYSID, FW_COMPID, &g_tx_msg, severity, buf, 0u, 0u);
    tx_send();
}

/** HIL_ACTUATOR_CONTROLS as mavlink_codec.actuator_message(time_usec, cmd, armed=True,
 *  lockstep) builds it. */
static void send_command(uint64_t time_usec, float cmd, int lockstep)
{
    float controls[16];
    memset(controls, 0, sizeof controls);
    controls[0] = cmd;
#ifdef AUV_PIL_3D
    controls[1] = g_rud_tx; /* the rudder pair (mavlink3d.actuator2_message) */
#endif
    mavlink_msg_hil_actuator_controls_pack(
        FW_SYSID, FW_COMPID, &g_tx_msg, time_usec, controls,
        MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_SAFETY_ARMED,
        lockstep ? (uint64_t)HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP : 0u);
    tx_send();
}

static void send_int(const char *name, uint32_t value)
{
    char buf[MAVLINK_MSG_NAMED_VALUE_INT_FIELD_NAME_LEN];
    fixed_str(buf, sizeof buf, name);
    mavlink_msg_named_value_int_pack(FW_SYSID, FW_COMPID, &g_tx_msg, board_ms(), buf,
                                     value > (uint32_t)INT32_MAX ? INT32_MAX : (int32_t)value);
    tx_send();
}

static void send_report(void)
{
    int i;
    g_n[AUV_PIL_COUNTER_STACK_MAX] = board_stack_used();
    for (i = 0; i < AUV_PIL_COUNTER_COUNT; ++i) {
        send_int(k_counter_names[i], g_n[i]);
    }
}

/* ---- a navigation sample ------------------------------------------------------------------ */
#ifndef AUV_PIL_3D
/** sample_from_fields of mavlink_codec.py (in double, the same order of checks and operations)
 *  and the lockstep control time of loop.py; 1 and *m filled (float), or 0 (invalid). */
static int sample_from_odometry(const mavlink_odometry_t *o, auv_measurement *m)
{
    const float f[13] = {o->x,  o->y,  o->z,  o->q[0],    o->q[1],      o->q[2],   o->q[3],
                         o->vx, o->vy, o->vz, o->rollspeed, o->pitchspeed, o->yawspeed};
    double x, z, qw, qx, qy, qz, vx, vz, qr, n2, th, k, t;
    int i;
    if (o->frame_id != MAV_FRAME_LOCAL_NED || o->child_frame_id != MAV_FRAME_BODY_FRD) {
        return 0;
    }
    for (i = 0; i < 13; ++i) {
        if (!isfinite(f[i])) {
            return 0;
        }
    }
    x = (double)o->x;
    z = (double)o->z;
    qw = (double)o->q[0];
    qx = (double)o->q[1];
    qy = (double)o->q[2];
    qz = (double)o->q[3];
    vx = (double)o->vx;
    vz = (double)o->vz;
    qr = (double)o->pitchspeed;
    if (fabs(x) > AUV_LINK_POS_MAX || fabs(z) > AUV_LINK_POS_MAX) {
        return 0;
    }
    if (fabs(vx) > AUV_LINK_VEL_MAX || fabs(vz) > AUV_LINK_VEL_MAX || fabs(qr) > AUV_LINK_RATE_MAX) {
        return 0; /* max(|vx|, |vz|) > VEL_MAX: the same for finite values */
    }
    n2 = qw * qw + qx * qx + qy * qy + qz * qz;
    if (fabs(n2 - 1.0) > AUV_LINK_QUAT_NORM2_TOL) {
        return 0;
    }
    /* quat_to_theta: the full-circle pitch [rad] */
    th = atan2(2.0 * (qw * qy - qx * qz), qw * qw + qx * qx - qy * qy - qz * qz);
    /* lockstep control time: k = round(time_usec / (h 1e6)) (ties to even, Python's round), t = k h */
    k = nearbyint((double)o->time_usec / (g_h * 1e6));
    t = k * g_h;
    m->t = (float)t;
    m->x = o->x;
    m->z = o->z;
    m->theta = (float)th;
    m->u = o->vx;
    m->w = o->vz;
    m->q = o->pitchspeed;
    return 1;
}
#endif /* !AUV_PIL_3D */

/** The last OK step's terms at their AUV_PIL_ROW_* places (autopilot/cycle.py's row: x_e, z_e,
 *  v_e, q_e, v_v, q_d, s_dot, A, delta_0, delta_1A, E_sgn, comp, delta_ca, saturated, E_hat,
 *  |w0|, |w1|, |w2|, x_d, z_d, v_d). */
static void keep_terms(const auv_diag *d)
{
    float *r = g_terms;
    r[AUV_PIL_ROW_X_E - ROW_TERMS_FIRST] = d->g.x_e;
    r[AUV_PIL_ROW_Z_E - ROW_TERMS_FIRST] = d->g.z_e;
    r[AUV_PIL_ROW_V_E - ROW_TERMS_FIRST] = d->g.v_e;
    r[AUV_PIL_ROW_Q_E - ROW_TERMS_FIRST] = d->g.q_e;
    r[AUV_PIL_ROW_V_V - ROW_TERMS_FIRST] = d->g.v_v;
    r[AUV_PIL_ROW_Q_D - ROW_TERMS_FIRST] = d->g.q_d;
    r[AUV_PIL_ROW_S_DOT - ROW_TERMS_FIRST] = d->g.s_dot;
    r[AUV_PIL_ROW_A - ROW_TERMS_FIRST] = d->A;
    r[AUV_PIL_ROW_DELTA_0 - ROW_TERMS_FIRST] = d->delta_0;
    r[AUV_PIL_ROW_DELTA_1A - ROW_TERMS_FIRST] = d->delta_1A;
    r[AUV_PIL_ROW_E_SGN - ROW_TERMS_FIRST] = d->E_sgn;
    r[AUV_PIL_ROW_COMP - ROW_TERMS_FIRST] = d->comp;
    r[AUV_PIL_ROW_DELTA_CA - ROW_TERMS_FIRST] = d->delta_ca;
    r[AUV_PIL_ROW_SATURATED - ROW_TERMS_FIRST] = d->saturated ? 1.0f : 0.0f;
    r[AUV_PIL_ROW_E_HAT - ROW_TERMS_FIRST] = d->E_hat;
    r[AUV_PIL_ROW_W0_NORM - ROW_TERMS_FIRST] = d->w_norm[0];
    r[AUV_PIL_ROW_W1_NORM - ROW_TERMS_FIRST] = d->w_norm[1];
    r[AUV_PIL_ROW_W2_NORM - ROW_TERMS_FIRST] = d->w_norm[2];
    r[AUV_PIL_ROW_X_D - ROW_TERMS_FIRST] = d->g.x_d;
    r[AUV_PIL_ROW_Z_D - ROW_TERMS_FIRST] = d->g.z_d;
    r[AUV_PIL_ROW_V_D - ROW_TERMS_FIRST] = d->g.v_d;
}

#ifndef AUV_PIL_3D
static void send_row(uint64_t time_usec, float cmd, int status, float s_before, uint32_t ticks,
                     uint32_t val_ticks)
{
    static const char name[MAVLINK_MSG_DEBUG_FLOAT_ARRAY_FIELD_NAME_LEN] = "AUV_ROW";
    float data[MAVLINK_MSG_DEBUG_FLOAT_ARRAY_FIELD_DATA_LEN];
    memset(data, 0, sizeof data);
    data[AUV_PIL_ROW_DELTA_C] = cmd;
    data[AUV_PIL_ROW_STATUS] = (float)status;
    data[AUV_PIL_ROW_S] = s_before;
    if (g_has_diag) {
        memcpy(&data[ROW_TERMS_FIRST], g_terms, sizeof g_terms);
    }
    data[AUV_PIL_ROW_HAS_DIAG] = g_has_diag ? 1.0f : 0.0f;
    data[AUV_PIL_ROW_STEP_TICKS] = (float)ticks;
    data[AUV_PIL_ROW_STACK_MAX] = (float)board_stack_used();
    data[AUV_PIL_ROW_VALIDATE_TICKS] = (float)val_ticks;
    mavlink_msg_debug_float_array_pack(FW_SYSID, FW_COMPID, &g_tx_msg, time_usec, name, 1u, data);
    tx_send();
}

static void on_odometry(const mavlink_message_t *msg)
{
    mavlink_odometry_t o;
    auv_measurement m;
    uint32_t t0, t1, t2, ticks, val_ticks;
    float s_before, cmd;
    int ok, status;
    mavlink_msg_odometry_decode(msg, &o);
    if (g_has_last && o.time_usec < g_last_usec) {
        g_n[AUV_PIL_COUNTER_RX_STALE]++;
        return;
    }
    if (g_has_last && o.time_usec == g_last_usec) {
        g_n[AUV_PIL_COUNTER_RX_REPEAT]++; /* the plant re-sent it (lockstep retransmission): the same answer */
        send_command(g_last_usec, g_last_cmd, 1);
        return;
    }
#ifdef AUV_PIL_TICK_SYNC
    board_wait_tick(); /* bench image: the validation's count repeatable too (below) */
#endif
    t0 = board_ticks();
    ok = sample_from_odometry(&o, &m);
    val_ticks = board_ticks() - t0;
    g_has_last = 1;
    g_last_usec = o.time_usec;
    if (!ok) {
        g_n[AUV_PIL_COUNTER_RX_INVALID]++; /* answered with the held command so that lockstep goes on */
        g_last_cmd = g_cmd;
        send_command(g_last_usec, g_cmd, 1);
        return;
    }
    s_before = g_st.s;
#ifdef AUV_PIL_TICK_SYNC
    /* bench image: start the step right after a SysTick interrupt, so that under -icount the
     * step's tick count does not depend on where in a 40-instruction tick it began */
    board_wait_tick();
#endif
    t1 = board_ticks();
    status = auv_step(&g_cfg, &g_st, &m, &g_out);
    t2 = board_ticks();
    ticks = t2 - t1;
    if (status < 0) { /* never with these arguments: hold */
        cmd = g_cmd;
    } else {
        cmd = g_out.delta_c;
        if (status == AUV_STATUS_OK) {
            keep_terms(&g_out.diag);
            g_has_diag = 1;
        }
    }
    if (!isfinite(cmd)) { /* the core guarantees a finite command; checked again */
        cmd = 0.0f;
    }
    g_cmd = cmd;
    g_last_cmd = cmd;
    g_n[AUV_PIL_COUNTER_RX_SAMPLE]++;
    if (ticks > g_n[AUV_PIL_COUNTER_STEP_TICKS]) {
        g_n[AUV_PIL_COUNTER_STEP_TICKS] = ticks;
    }
    g_has_valid = 1;
    g_valid_ms = board_ms();
    send_command(g_last_usec, cmd, 1);
    send_row(g_last_usec, cmd, status, s_before, ticks, val_ticks);
    if (g_tripped) {
        g_tripped = 0;
        send_text(MAV_SEVERITY_NOTICE, "watchdog: valid sample, stepping again");
        send_heartbeat();
    }
    if (g_n[AUV_PIL_COUNTER_RX_SAMPLE] % REPORT_EVERY == 0u) {
        send_report();
    }
}
#endif /* !AUV_PIL_3D */
#ifdef AUV_PIL_3D
#include "main3d.inc"
#endif

/* ---- receive -------------------------------------------------------------------------------- */
static void rx_message(const mavlink_message_t *msg)
{
    if (msg->sysid != PLANT_SYSID || msg->compid != PLANT_COMPID) {
        g_n[AUV_PIL_COUNTER_RX_FOREIGN]++;
        return;
    }
    if (msg->magic != MAVLINK_STX || (msg->incompat_flags & MAVLINK_IFLAG_SIGNED) != 0u) {
        g_n[AUV_PIL_COUNTER_RX_UNEXP]++; /* MAVLink 1, or signed (the link is unsigned) */
        return;
    }
    switch (msg->msgid) {
    case MAVLINK_MSG_ID_ODOMETRY:
#ifdef AUV_PIL_3D
        on_odometry3(msg);
#else
        on_odometry(msg);
#endif
        break;
#ifdef AUV_PIL_3D
    case MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY:
        on_path(msg);
        break;
#endif
    case MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
        g_n[AUV_PIL_COUNTER_RX_FINSTAT]++;
        break;
    case MAVLINK_MSG_ID_HEARTBEAT:
        if (mavlink_msg_heartbeat_get_system_status(msg) == MAV_STATE_POWEROFF) {
            g_done = 1;
        } else {
            g_n[AUV_PIL_COUNTER_RX_HBEAT]++;
        }
        break;
    case MAVLINK_MSG_ID_DISTANCE_SENSOR:
        g_n[AUV_PIL_COUNTER_RX_UNSUPP]++;
        break;
    default:
        g_n[AUV_PIL_COUNTER_RX_UNEXP]++;
        break;
    }
}

/** Parse the bytes after the start byte of an abandoned frame again (before any new byte). */
static void rx_resync(void)
{
    uint16_t rem = (uint16_t)(g_replay_len - g_replay_pos);
    uint16_t n = g_cur_n > 0u ? (uint16_t)(g_cur_n - 1u) : 0u;
    g_n[AUV_PIL_COUNTER_RX_GARBAGE]++; /* the frame's start byte */
    /* cur and the bytes still to replay are disjoint parts of at most one frame's worth of
     * bytes: n + rem <= MAVLINK_MAX_PACKET_LEN */
    if ((uint32_t)n + rem > sizeof g_replay) {
        n = (uint16_t)(sizeof g_replay - rem); /* not reached; bounded anyway */
    }
    memmove(&g_replay[n], &g_replay[g_replay_pos], rem);
    memcpy(g_replay, &g_cur[1], n);
    g_replay_pos = 0;
    g_replay_len = (uint16_t)(n + rem);
    g_cur_n = 0;
}

static void rx_parse(uint8_t c)
{
    uint8_t r;
    if (g_rx_status.parse_state <= MAVLINK_PARSE_STATE_IDLE) {
        g_cur_n = 0;
    }
    if (g_cur_n < sizeof g_cur) {
        g_cur[g_cur_n++] = c;
    }
    r = mavlink_frame_char_buffer(&g_rx_buf, &g_rx_status, c, &g_rx_msg, &g_rx_rstatus);
    if (r == MAVLINK_FRAMING_OK) {
        g_cur_n = 0;
        rx_message(&g_rx_msg);
    } else if (r == MAVLINK_FRAMING_BAD_CRC || r == MAVLINK_FRAMING_BAD_SIGNATURE) {
        g_n[AUV_PIL_COUNTER_RX_BADCRC]++;
        rx_resync();
    } else if (g_rx_status.parse_state <= MAVLINK_PARSE_STATE_IDLE) {
        if (g_cur_n <= 1u) {
            g_n[AUV_PIL_COUNTER_RX_GARBAGE]++; /* a byte outside a frame */
            g_cur_n = 0;
        } else {
            rx_resync(); /* the parser gave the frame up (bad length or flags) */
        }
    }
}

static void rx_byte(uint8_t c)
{
    rx_parse(c);
    while (g_replay_pos < g_replay_len && !g_done) {
        rx_parse(g_replay[g_replay_pos++]);
    }
}

/* ---- time-driven work --------------------------------------------------------------------- */
static void periodic(void)
{
    uint32_t now = board_ms();
    if (g_rx_status.parse_state > MAVLINK_PARSE_STATE_IDLE &&
        now - g_rx_last_ms >= RX_FRAME_TIMEOUT_MS) {
        /* a frame that never ends: give it up, parse its bytes after the start byte again */
        g_rx_status.parse_state = MAVLINK_PARSE_STATE_IDLE;
        rx_resync();
        while (g_replay_pos < g_replay_len && !g_done) {
            rx_parse(g_replay[g_replay_pos++]);
        }
        g_rx_last_ms = now;
    }
    if (g_has_valid && !g_tripped && now - g_valid_ms > g_tmo_ms) {
        char text[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
        uint32_t ms = g_tmo_ms, div = 100000u;
        size_t i = 0;
        const char *head = "watchdog: no valid sample for ", *tail = " ms, fin neutral";
        g_tripped = 1;
        g_n[AUV_PIL_COUNTER_WDG_TRIPS]++;
        g_cmd = 0.0f; /* neutral fin */
#ifdef AUV_PIL_3D
        g_rud = 0.0f; /* both pairs */
#endif
        g_wdg_next_ms = now;
        while (*head) {
            text[i++] = *head++;
        }
        while (div > 1u && ms / div == 0u) {
            div /= 10u;
        }
        for (; div > 0u; div /= 10u) {
            text[i++] = (char)('0' + (ms / div) % 10u);
        }
        while (*tail && i < MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN) {
            text[i++] = *tail++;
        }
        text[i] = '\0';
        send_text(MAV_SEVERITY_CRITICAL, text);
        send_heartbeat();
    }
    if (g_tripped && (int32_t)(now - g_wdg_next_ms) >= 0) {
        g_wdg_next_ms += WDG_SEND_MS;
        if ((int32_t)(now - g_wdg_next_ms) >= 0) {
            g_wdg_next_ms = now + WDG_SEND_MS; /* late (the host did not read): no burst */
        }
#ifdef AUV_PIL_3D
        g_rud_tx = 0.0f;
#endif
        send_command(g_last_usec, 0.0f, 0);
    }
    if ((int32_t)(now - g_hb_next_ms) >= 0) {
        g_hb_next_ms += HEARTBEAT_MS;
        if ((int32_t)(now - g_hb_next_ms) >= 0) {
            g_hb_next_ms = now + HEARTBEAT_MS;
        }
        send_heartbeat();
    }
}

/** The core's configuration and state from the generated defaults (out of main's frame: the
 *  parameter set is only needed here). */
static void __attribute__((noinline)) fw_init(void)
{
    auv_params p;
#ifdef AUV_PIL_3D
    memset(&g_out3, 0, sizeof g_out3); /* (g_cfg: the path message configures both planes) */
#else
    memset(&g_out, 0, sizeof g_out); /* auv_step leaves it untouched on an error return */
#endif
    auv_params_default(&p);
    if (auv_config_init(&g_cfg, &p, NULL, NULL, AUV_R(1.0)) != AUV_OK) {
        board_exit(0); /* the generated defaults are valid: not reached */
    }
#ifndef AUV_PIL_3D
    auv_state_init(&g_cfg, &g_st, AUV_R(0.0));
#endif
    g_h = 1.0 / (double)p.v[AUV_P_CTRL_RATE_HZ];
    g_tmo_ms = (uint32_t)(p.v[AUV_P_FS_SENS_TMO_S] * 1000.0f + 0.5f);
    g_cmd = 0.0f;
    g_rx_status.parse_state = MAVLINK_PARSE_STATE_IDLE;
}

int main(void)
{
    uint8_t c;
    board_init();
    fw_init();
    /* "firmware up": the first heartbeat, then the boot text */
    send_heartbeat();
    g_hb_next_ms = board_ms() + HEARTBEAT_MS;
#ifdef AUV_PIL_3D
    send_text(MAV_SEVERITY_INFO, "auv firmware " AUV_FW_VERSION " up (3-D)");
#else
    send_text(MAV_SEVERITY_INFO, "auv firmware " AUV_FW_VERSION " up");
#endif
    while (!g_done) {
        while (!g_done && uart_getc(&c)) {
            g_rx_last_ms = board_ms();
            rx_byte(c);
        }
        if (!g_done) {
            periodic();
        }
    }
    /* POWEROFF: the final report, everything out of the UART, then leave QEMU with status 0 */
    send_report();
    uart_flush();
    board_exit(1);
}
