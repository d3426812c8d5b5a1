/* main3d.inc - the 3-D image's sample, step, row and path (included by main.c with -DAUV_PIL_3D;
 * README.md, "The 3-D image"). The protocol is the 2-D image's, with the 6-DOF ODOMETRY
 * (autopilot/runtime/mavlink3d.py), both commands in HIL_ACTUATOR_CONTROLS (controls[0] the
 * elevator pair, controls[1] the rudder pair), the row's 3-D values (AUV_PIL_ROW_RUDDER_C ..
 * H_W1_NORM) and the path message AUV_PATH before the first sample. */

/** mavlink3d.quat_to_euler in double (the same expressions and order; GIMBAL_EPS 1e-12):
 *  (phi, theta, psi) of a unit quaternion (w, x, y, z). */
static void quat_to_euler(double qw, double qx, double qy, double qz, double e[3])
{
    const double r31 = 2.0 * (qx * qz - qw * qy);
    if (r31 <= -1.0 + 1e-12 || r31 >= 1.0 - 1e-12) {
        const double r12 = 2.0 * (qx * qy - qw * qz);
        const double r13 = 2.0 * (qw * qy + qx * qz);
        const double r22 = qw * qw - qx * qx + qy * qy - qz * qz;
        const double r23 = 2.0 * (qy * qz - qw * qx);
        e[0] = 0.0;
        if (r31 < 0.0) { /* nose up, +90 deg */
            e[1] = 0.5 * 3.141592653589793;
            e[2] = atan2(r23 - r12, r13 + r22);
        } else {
            e[1] = -0.5 * 3.141592653589793;
            e[2] = atan2(-(r23 + r12), r22 - r13);
        }
        return;
    }
    e[1] = asin(-r31);
    e[0] = atan2(2.0 * (qw * qx + qy * qz), qw * qw - qx * qx - qy * qy + qz * qz);
    e[2] = atan2(2.0 * (qw * qz + qx * qy), qw * qw + qx * qx - qy * qy - qz * qz);
}

/** mavlink3d.sample3_from_fields (in double, the same order of checks) and the lockstep control
 *  time of loop.py; 1 and *m filled (float: the values the host's float build gets), or 0. */
static int sample3_from_odometry(const mavlink_odometry_t *o, auv_meas3 *m)
{
    const float f[13] = {o->x,  o->y,  o->z,  o->q[0],    o->q[1],      o->q[2],   o->q[3],
                         o->vx, o->vy, o->vz, o->rollspeed, o->pitchspeed, o->yawspeed};
    double d[13], n2, e[3], k, t;
    int i;
    if (o->frame_id != MAV_FRAME_LOCAL_NED || o->child_frame_id != MAV_FRAME_BODY_FRD) {
        return 0;
    }
    for (i = 0; i < 13; ++i) {
        if (!isfinite(f[i])) {
            return 0;
        }
        d[i] = (double)f[i];
    }
    if (fabs(d[0]) > AUV_LINK_POS_MAX || fabs(d[1]) > AUV_LINK_POS_MAX
        || fabs(d[2]) > AUV_LINK_POS_MAX) {
        return 0;
    }
    if (fabs(d[7]) > AUV_LINK_VEL_MAX || fabs(d[8]) > AUV_LINK_VEL_MAX
        || fabs(d[9]) > AUV_LINK_VEL_MAX) {
        return 0;
    }
    if (fabs(d[10]) > AUV_LINK_RATE_MAX || fabs(d[11]) > AUV_LINK_RATE_MAX
        || fabs(d[12]) > AUV_LINK_RATE_MAX) {
        return 0;
    }
    n2 = d[3] * d[3] + d[4] * d[4] + d[5] * d[5] + d[6] * d[6];
    if (fabs(n2 - 1.0) > AUV_LINK_QUAT_NORM2_TOL) {
        return 0;
    }
    quat_to_euler(d[3], d[4], d[5], d[6], e);
    k = nearbyint((double)o->time_usec / (g_h * 1e6));
    t = k * g_h;
    m->t = (float)t;
    m->x = o->x;
    m->y = o->y;
    m->z = o->z;
    m->phi = (float)e[0];
    m->theta = (float)e[1];
    m->psi = (float)e[2];
    m->u = o->vx;
    m->v = o->vy;
    m->w = o->vz;
    m->p = o->rollspeed;
    m->q = o->pitchspeed;
    m->r = o->yawspeed;
    return 1;
}

/** The horizontal plane's terms of its last OK step (cycle3.py's lateral columns, the mirror not
 *  undone: the host does it as cycle3 does). */
static void keep_terms_h(const auv_diag *d)
{
    float *r = g_terms_h;
    r[AUV_PIL_ROW_H_X_D - ROW_H_FIRST] = d->g.x_d;
    r[AUV_PIL_ROW_H_Z_D - ROW_H_FIRST] = d->g.z_d;
    r[AUV_PIL_ROW_H_Z_E - ROW_H_FIRST] = d->g.z_e;
    r[AUV_PIL_ROW_H_V_E - ROW_H_FIRST] = d->g.v_e;
    r[AUV_PIL_ROW_H_Q_D - ROW_H_FIRST] = d->g.q_d;
    r[AUV_PIL_ROW_H_Q_E - ROW_H_FIRST] = d->g.q_e;
    r[AUV_PIL_ROW_H_SATURATED - ROW_H_FIRST] = d->saturated ? 1.0f : 0.0f;
    r[AUV_PIL_ROW_H_DELTA_CA - ROW_H_FIRST] = d->delta_ca;
    r[AUV_PIL_ROW_H_E_HAT - ROW_H_FIRST] = d->E_hat;
    r[AUV_PIL_ROW_H_W1_NORM - ROW_H_FIRST] = d->w_norm[1];
}

static void send_row3(uint64_t time_usec, float cmd, float rud, int status, int status_h,
                      float s_before, float sh_before, uint32_t ticks, uint32_t val_ticks)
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
    data[AUV_PIL_ROW_RUDDER_C] = rud;
    data[AUV_PIL_ROW_H_STATUS] = (float)status_h;
    data[AUV_PIL_ROW_S_H] = sh_before;
    data[AUV_PIL_ROW_PSI_U] = g_st3.psi_u;
    data[AUV_PIL_ROW_XI] = g_out3.xi;
    if (g_has_diag_h) {
        memcpy(&data[ROW_H_FIRST], g_terms_h, sizeof g_terms_h);
    }
    data[AUV_PIL_ROW_H_HAS_DIAG] = g_has_diag_h ? 1.0f : 0.0f;
    mavlink_msg_debug_float_array_pack(FW_SYSID, FW_COMPID, &g_tx_msg, time_usec, name, 1u, data);
    tx_send();
}

static void on_odometry3(const mavlink_message_t *msg)
{
    mavlink_odometry_t o;
    auv_meas3 m;
    uint32_t t0, t1, t2, ticks, val_ticks;
    float s_before, sh_before, cmd, rud;
    int ok, status, status_v, status_h;
    mavlink_msg_odometry_decode(msg, &o);
    if (g_has_last && o.time_usec < g_last_usec) {
        g_n[AUV_PIL_COUNTER_RX_STALE]++;
        return;
    }
    if (g_has_last && o.time_usec == g_last_usec) {
        g_n[AUV_PIL_COUNTER_RX_REPEAT]++; /* the plant re-sent it: the same answer */
        g_rud_tx = g_last_rud;
        send_command(g_last_usec, g_last_cmd, 1);
        return;
    }
#ifdef AUV_PIL_TICK_SYNC
    board_wait_tick();
#endif
    t0 = board_ticks();
    ok = g_path_ok && sample3_from_odometry(&o, &m); /* no path yet: not flyable */
    val_ticks = board_ticks() - t0;
    g_has_last = 1;
    g_last_usec = o.time_usec;
    if (!ok) {
        g_n[AUV_PIL_COUNTER_RX_INVALID]++; /* answered with the held commands: lockstep goes on */
        g_last_cmd = g_cmd;
        g_last_rud = g_rud;
        g_rud_tx = g_rud;
        send_command(g_last_usec, g_cmd, 1);
        return;
    }
    if (!g_started) {
        /* loop3.py / closed_loop3.run3: the horizontal target at 0, the vertical one at the
         * along-track distance of the first valid sample */
        auv_state3_init(&g_cfg, &g_cfg_h, &g_st3, AUV_R(0.0),
                        auv_along_track(&g_hp, AUV_R(0.0), m.x, m.y));
        g_started = 1;
    }
    s_before = g_st3.vert.s;
    sh_before = g_st3.horiz.s;
#ifdef AUV_PIL_TICK_SYNC
    board_wait_tick();
#endif
    t1 = board_ticks();
    status = auv_step3(&g_cfg, &g_cfg_h, &g_hp, &g_st3, &m, &g_out3);
    t2 = board_ticks();
    ticks = t2 - t1;
    if (status < 0) { /* never with these arguments: hold both */
        cmd = g_cmd;
        rud = g_rud;
        status_v = status_h = status;
    } else {
        cmd = g_out3.elevator;
        rud = g_out3.rudder;
        status_v = g_out3.vert.status;
        status_h = g_out3.status_h;
        if (status_v == AUV_STATUS_OK) {
            keep_terms(&g_out3.vert.diag);
            g_has_diag = 1;
        }
        if (status_h == AUV_STATUS_OK) {
            keep_terms_h(&g_out3.horiz.diag);
            g_has_diag_h = 1;
        }
    }
    if (!isfinite(cmd)) { /* the core guarantees finite commands; checked again */
        cmd = 0.0f;
    }
    if (!isfinite(rud)) {
        rud = 0.0f;
    }
    g_cmd = cmd;
    g_last_cmd = cmd;
    g_rud = rud;
    g_last_rud = rud;
    g_n[AUV_PIL_COUNTER_RX_SAMPLE]++;
    if (ticks > g_n[AUV_PIL_COUNTER_STEP_TICKS]) {
        g_n[AUV_PIL_COUNTER_STEP_TICKS] = ticks;
    }
    g_has_valid = 1;
    g_valid_ms = board_ms();
    g_rud_tx = rud;
    send_command(g_last_usec, cmd, 1);
    send_row3(g_last_usec, cmd, rud, status_v, status_h, s_before, sh_before, ticks, val_ticks);
    if (g_tripped) {
        g_tripped = 0;
        send_text(MAV_SEVERITY_NOTICE, "watchdog: valid sample, stepping again");
        send_heartbeat();
    }
    if (g_n[AUV_PIL_COUNTER_RX_SAMPLE] % REPORT_EVERY == 0u) {
        send_report();
    }
}

/** pil_seg_emit: segment i in double rounded to float (autopilot/ccore.py's binding of the
 *  host's float build) into g_hp.seg[i]. */
static void emit_seg(void *ctx, int32_t i, const pil_seg *d)
{
    auv_segment *f = &g_hp.seg[i];
    (void)ctx;
    f->s0 = (auv_real)d->s0;
    f->length = (auv_real)d->length;
    f->x0 = (auv_real)d->x0;
    f->y0 = (auv_real)d->y0;
    f->chi0 = (auv_real)d->chi0;
    f->cx = (auv_real)d->cx;
    f->cy = (auv_real)d->cy;
    f->radius = (auv_real)d->radius;
    f->turn = (auv_real)d->turn;
    f->kind = d->kind;
    f->label = d->label;
}

static void send_path_answer(int32_t n)
{
    char buf[MAVLINK_MSG_NAMED_VALUE_INT_FIELD_NAME_LEN];
    fixed_str(buf, sizeof buf, "PATH_SEGS");
    mavlink_msg_named_value_int_pack(FW_SYSID, FW_COMPID, &g_tx_msg, board_ms(), buf, n);
    tx_send();
}

/** Both planes' configurations for the path (make_config3 of the parameter defaults: the
 *  vertical plane the depth profile at depth_m with its vehicle, disturbance scale 1; the
 *  horizontal plane horizontal_params (the H_* rows, SB_ENABLE 0), the horizontal curve, the
 *  yaw-plane vehicle, disturbance scale 0). 1, or 0 (refused: nothing flies). */
static int __attribute__((noinline)) configure3(int32_t n, double depth_m)
{
    auv_params p, ph;
    auv_vehicle vv, vh;
    auv_path pv, phz;
    /* the segments are in g_hp.seg already (emit_seg): auv_hpath_init validates them and
     * copies them onto themselves (an exact overlap: the same values) */
    if (auv_hpath_init(&g_hp, g_hp.seg, (int)n) != AUV_OK) {
        return 0;
    }
#define PIL3_SET_VV(F, V) vv.F = (auv_real)(V);
#define PIL3_SET_VH(F, V) vh.F = (auv_real)(V);
    AUV_PIL3_VERT_VEHICLE(PIL3_SET_VV)
    AUV_PIL3_YAW_VEHICLE(PIL3_SET_VH)
#undef PIL3_SET_VV
#undef PIL3_SET_VH
    auv_params_default(&p);
    ph = p;
    /* core3d.horizontal_params: every H_* row in place of the row it stands for (the list
     * generated from autopilot.core3d.HORIZONTAL_ROWS by tools/gen_pil3.py) */
#define PIL3_H_ROW(hrow, vrow) ph.v[AUV_P_##vrow] = ph.v[AUV_P_##hrow];
    AUV_PIL3_H_ROWS(PIL3_H_ROW)
#undef PIL3_H_ROW
    ph.v[AUV_P_SB_ENABLE] = AUV_R(0.0);
    auv_path_profile(&pv, (auv_real)depth_m, AUV_R(0.0));
    auv_path_horizontal(&phz, &g_hp);
    if (auv_config_init(&g_cfg, &p, &pv, &vv, AUV_R(1.0)) != AUV_OK
        || auv_config_init(&g_cfg_h, &ph, &phz, &vh, AUV_R(0.0)) != AUV_OK) {
        return 0;
    }
    return 1;
}

/** The host's path message (DEBUG_FLOAT_ARRAY "AUV_PATH", array_id PATH_ARRAY_ID), before the
 *  first sample: the lawnmower's segments built in double (lawnmower.c, as path3d.py builds
 *  them), both planes configured; answered with NAMED_VALUE_INT PATH_SEGS = the number of
 *  segments, or -1 (refused: a kind other than lawnmower, numbers Lawnmower refuses, a path
 *  after the first step). Any other DEBUG_FLOAT_ARRAY: RX_UNEXP. */
static void on_path(const mavlink_message_t *msg)
{
    mavlink_debug_float_array_t a;
    double legs_d, depth;
    int32_t n = -1;
    mavlink_msg_debug_float_array_decode(msg, &a);
    if (a.array_id != PATH_ARRAY_ID || strncmp(a.name, "AUV_PATH", sizeof a.name) != 0) {
        g_n[AUV_PIL_COUNTER_RX_UNEXP]++;
        return;
    }
    legs_d = (double)a.data[1];
    depth = (double)a.data[5];
    /* (x >= v && x <= v: x == v without -Wfloat-equal's warning; false for a NaN) */
    if (!g_started && a.data[0] >= PATH_KIND_LAWNMOWER && a.data[0] <= PATH_KIND_LAWNMOWER
        && legs_d >= 1.0 && legs_d <= (double)AUV_P3_MAX_SEG && nearbyint(legs_d) >= legs_d
        && nearbyint(legs_d) <= legs_d) {
        n = pil_lawnmower((int32_t)legs_d, (double)a.data[2], (double)a.data[3],
                          (double)a.data[4], depth, AUV_P3_MAX_SEG, emit_seg, NULL, NULL);
        if (n >= 1 && !configure3(n, depth)) {
            n = -1;
        }
    }
    g_path_ok = n >= 1;
    send_path_answer(n);
    send_text(n >= 1 ? MAV_SEVERITY_INFO : MAV_SEVERITY_ERROR,
              n >= 1 ? "3-D path: lawnmower configured" : "3-D path refused");
}
