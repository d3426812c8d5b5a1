/* Fin-servo CAN protocol codec: see include/servo_codec.h. C99, no heap, no globals, integers
 * only (raw units of the DBC): no float or double, so no soft-float on a single-precision FPU. */
#include "servo_codec.h"

uint8_t servo_crc8(const uint8_t *data, size_t len)
{
    uint8_t crc = 0xFFu;
    size_t i;
    for (i = 0; i < len; ++i) {
        int b;
        crc = (uint8_t)(crc ^ data[i]);
        for (b = 0; b < 8; ++b) {
            if (crc & 0x80u) {
                crc = (uint8_t)((uint8_t)(crc << 1) ^ 0x1Du);
            } else {
                crc = (uint8_t)(crc << 1);
            }
        }
    }
    return (uint8_t)(crc ^ 0xFFu);
}

uint8_t servo_frame_crc(uint32_t id, const uint8_t data[8])
{
    uint8_t buf[9];
    size_t i;
    buf[0] = (uint8_t)(id & 0xFFu);
    buf[1] = (uint8_t)((id >> 8) & 0xFFu);
    for (i = 0; i < 7; ++i) {
        buf[2 + i] = data[i];
    }
    return servo_crc8(buf, sizeof buf);
}

static int angle_ok(int16_t raw)
{
    return raw >= -SERVO_ANGLE_RAW_MAX && raw <= SERVO_ANGLE_RAW_MAX;
}

static void put_i16(uint8_t *p, int16_t raw)
{
    const uint16_t u = (uint16_t)raw; /* two's complement, as the DBC's signed signal */
    p[0] = (uint8_t)(u & 0xFFu);
    p[1] = (uint8_t)(u >> 8);
}

static int16_t get_i16(const uint8_t *p)
{
    const uint16_t u = (uint16_t)((uint16_t)p[0] | (uint16_t)((uint16_t)p[1] << 8));
    /* two's complement without an implementation-defined conversion of u > INT16_MAX */
    return (u & 0x8000u) ? (int16_t)(-(int16_t)(uint16_t)(~u & 0x7FFFu) - 1) : (int16_t)u;
}

static void zero8(uint8_t out[8])
{
    size_t i;
    for (i = 0; i < 8; ++i) {
        out[i] = 0;
    }
}

int8_t servo_encode_cmd(const servo_cmd_t *cmd, uint8_t out[8])
{
    if (cmd == NULL || out == NULL) {
        return -AUV_E_ARG;
    }
    if (!angle_ok(cmd->angle_cdeg) || cmd->enable > 1u || cmd->lockstep > 1u ||
        cmd->counter > 15u) {
        return -AUV_E_OUT_OF_RANGE;
    }
    zero8(out);
    put_i16(out, cmd->angle_cdeg);
    out[2] = (uint8_t)(cmd->enable | (uint8_t)(cmd->lockstep << 1) |
                       (uint8_t)(cmd->counter << 4));
    out[3] = (uint8_t)(cmd->step & 0xFFu);
    out[4] = (uint8_t)((cmd->step >> 8) & 0xFFu);
    out[5] = (uint8_t)((cmd->step >> 16) & 0xFFu);
    out[6] = (uint8_t)((cmd->step >> 24) & 0xFFu);
    out[7] = servo_frame_crc(SERVO_CMD_ID, out);
    return AUV_OK;
}

int8_t servo_encode_status(const servo_status_t *st, uint8_t out[8])
{
    uint8_t faults;
    if (st == NULL || out == NULL) {
        return -AUV_E_ARG;
    }
    faults = st->faults;
    if (!angle_ok(st->meas_cdeg) || !angle_ok(st->tracked_cdeg) || st->state > 3u ||
        st->counter > 15u || (faults & 0x70u) != 0u) {
        return -AUV_E_OUT_OF_RANGE;
    }
    if ((faults & 0x0Fu) != 0u) {
        faults = (uint8_t)(faults | SERVO_FAULT_ANY);
    }
    zero8(out);
    put_i16(out, st->meas_cdeg);
    put_i16(out + 2, st->tracked_cdeg);
    out[4] = (uint8_t)(st->state | (uint8_t)(st->counter << 4));
    out[5] = faults;
    out[6] = st->step_lsb;
    out[7] = servo_frame_crc(SERVO_STATUS_ID, out);
    return AUV_OK;
}

int8_t servo_encode_heartbeat(const servo_heartbeat_t *hb, uint8_t out[8])
{
    if (hb == NULL || out == NULL) {
        return -AUV_E_ARG;
    }
    /* every raw current (0..255 = 0..12.75 A) and voltage (0..25.5 V) is in the DBC range */
    if (hb->temperature_c < SERVO_TEMPERATURE_MIN_C ||
        hb->temperature_c > SERVO_TEMPERATURE_MAX_C || hb->counter > 15u) {
        return -AUV_E_OUT_OF_RANGE;
    }
    zero8(out);
    out[0] = (uint8_t)(hb->uptime_s & 0xFFu);
    out[1] = (uint8_t)(hb->uptime_s >> 8);
    out[2] = hb->current_raw;
    out[3] = (uint8_t)hb->temperature_c;
    out[4] = hb->voltage_raw;
    out[5] = hb->fw_version;
    out[6] = (uint8_t)(hb->counter << 4);
    out[7] = servo_frame_crc(SERVO_HEARTBEAT_ID, out);
    return AUV_OK;
}

static int8_t check_frame(uint32_t want, uint32_t id, int extended, const uint8_t *data,
                          size_t len, uint8_t res_mask_b2, uint8_t res_mask_b4,
                          uint8_t res_mask_b5, uint8_t res_mask_b6)
{
    if (extended) {
        return -AUV_E_CAN_EXTENDED_ID;
    }
    if (id != want) {
        return -AUV_E_CAN_UNKNOWN_ID;
    }
    if (len != SERVO_DLC) {
        return -AUV_E_CAN_WRONG_LENGTH;
    }
    if (data[7] != servo_frame_crc(id, data)) {
        return -AUV_E_CAN_BAD_CRC;
    }
    if ((data[2] & res_mask_b2) || (data[4] & res_mask_b4) || (data[5] & res_mask_b5) ||
        (data[6] & res_mask_b6)) {
        return -AUV_E_CAN_RESERVED_BITS;
    }
    return AUV_OK;
}

int8_t servo_decode_cmd(uint32_t id, int extended, const uint8_t *data, size_t len,
                        servo_cmd_t *out)
{
    int16_t raw;
    int8_t r;
    if (data == NULL || out == NULL) {
        return -AUV_E_ARG;
    }
    r = check_frame(SERVO_CMD_ID, id, extended, data, len, 0x0Cu, 0u, 0u, 0u);
    if (r != AUV_OK) {
        return r;
    }
    raw = get_i16(data);
    if (!angle_ok(raw)) {
        return -AUV_E_OUT_OF_RANGE;
    }
    out->angle_cdeg = raw;
    out->enable = (uint8_t)(data[2] & 1u);
    out->lockstep = (uint8_t)((data[2] >> 1) & 1u);
    out->counter = (uint8_t)(data[2] >> 4);
    out->step = (uint32_t)data[3] | ((uint32_t)data[4] << 8) | ((uint32_t)data[5] << 16) |
                ((uint32_t)data[6] << 24);
    return AUV_OK;
}

int8_t servo_decode_status(uint32_t id, int extended, const uint8_t *data, size_t len,
                           servo_status_t *out)
{
    int16_t meas;
    int16_t trk;
    int8_t r;
    if (data == NULL || out == NULL) {
        return -AUV_E_ARG;
    }
    r = check_frame(SERVO_STATUS_ID, id, extended, data, len, 0u, 0x0Cu, 0x70u, 0u);
    if (r != AUV_OK) {
        return r;
    }
    meas = get_i16(data);
    trk = get_i16(data + 2);
    if (!angle_ok(meas) || !angle_ok(trk)) {
        return -AUV_E_OUT_OF_RANGE;
    }
    out->meas_cdeg = meas;
    out->tracked_cdeg = trk;
    out->state = (uint8_t)(data[4] & 3u);
    out->counter = (uint8_t)(data[4] >> 4);
    out->faults = data[5];
    out->step_lsb = data[6];
    return AUV_OK;
}

int8_t servo_decode_heartbeat(uint32_t id, int extended, const uint8_t *data, size_t len,
                              servo_heartbeat_t *out)
{
    int8_t temp;
    int8_t r;
    if (data == NULL || out == NULL) {
        return -AUV_E_ARG;
    }
    r = check_frame(SERVO_HEARTBEAT_ID, id, extended, data, len, 0u, 0u, 0u, 0x0Fu);
    if (r != AUV_OK) {
        return r;
    }
    /* int8 two's complement of byte 3 */
    temp = (data[3] & 0x80u) ? (int8_t)(-(int8_t)(uint8_t)(~data[3] & 0x7Fu) - 1)
                             : (int8_t)data[3];
    if (temp < SERVO_TEMPERATURE_MIN_C || temp > SERVO_TEMPERATURE_MAX_C) {
        return -AUV_E_OUT_OF_RANGE;
    }
    out->uptime_s = (uint16_t)((uint16_t)data[0] | (uint16_t)((uint16_t)data[1] << 8));
    out->current_raw = data[2];
    out->temperature_c = temp;
    out->voltage_raw = data[4];
    out->fw_version = data[5];
    out->counter = (uint8_t)(data[6] >> 4);
    return AUV_OK;
}

void servo_counter_reset(servo_counter_t *t)
{
    if (t == NULL) {
        return;
    }
    t->valid = 0;
    t->last = 0;
    t->stale_run = 0;
}

int8_t servo_counter_check(servo_counter_t *t, uint8_t counter)
{
    uint8_t d;
    if (t == NULL) {
        return -AUV_E_ARG;
    }
    counter = (uint8_t)(counter & 0x0Fu);
    if (!t->valid) {
        t->valid = 1;
        t->last = counter;
        t->stale_run = 0;
        return AUV_OK;
    }
    d = (uint8_t)((uint8_t)(counter - t->last) & 0x0Fu);
    if (d == 0u) {
        return -AUV_E_CAN_REPEATED_COUNTER;
    }
    if (d > 7u) {
        t->stale_run = (uint8_t)(t->stale_run + 1u);
        if (t->stale_run <= 3u) {
            return -AUV_E_CAN_STALE_COUNTER;
        }
    } else {
        t->lost += (uint32_t)(d - 1u);
    }
    t->stale_run = 0;
    t->last = counter;
    return AUV_OK;
}
