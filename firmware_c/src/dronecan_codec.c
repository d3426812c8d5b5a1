/* DroneCAN (UAVCAN v0) codec of the fin servo: see include/dronecan_codec.h. C99, no heap, no
 * globals, integers only: float16 values are their raw bits, so no float or double here. */
#include "dronecan_codec.h"

enum { SLOT_ARRAY_COMMAND = 0, SLOT_ACTUATOR_STATUS = 1, SLOT_NODE_STATUS = 2 };

uint16_t dc_crc16(uint16_t crc, const uint8_t *data, size_t len)
{
    size_t i;
    for (i = 0; i < len; ++i) {
        int b;
        crc = (uint16_t)(crc ^ (uint16_t)((uint16_t)data[i] << 8));
        for (b = 0; b < 8; ++b) {
            if (crc & 0x8000u) {
                crc = (uint16_t)((uint16_t)(crc << 1) ^ 0x1021u);
            } else {
                crc = (uint16_t)(crc << 1);
            }
        }
    }
    return crc;
}

uint16_t dc_signature_crc(uint64_t signature)
{
    uint8_t b[8];
    int i;
    for (i = 0; i < 8; ++i) {
        b[i] = (uint8_t)((signature >> (8 * i)) & 0xFFu);
    }
    return dc_crc16(0xFFFFu, b, sizeof b);
}

/* ---- DSDL v0 bit stream ----------------------------------------------------------------- */
/* A value of bitlen bits (<= 32): 8-bit chunks from its least significant end, each written most
 * significant bit first (pydronecan's le_from_be_bits); the stream fills bytes MSB first. The
 * buffer is zeroed beforehand. */
static void put_bits(uint8_t *buf, unsigned *off, uint32_t value, unsigned bitlen)
{
    while (bitlen > 0u) {
        const unsigned n = bitlen >= 8u ? 8u : bitlen;
        const uint32_t chunk = value & ((1u << n) - 1u);
        unsigned i = n;
        while (i-- > 0u) {
            if ((chunk >> i) & 1u) {
                buf[*off >> 3] = (uint8_t)(buf[*off >> 3] | (0x80u >> (*off & 7u)));
            }
            ++*off;
        }
        value = n < 32u ? value >> n : 0u;
        bitlen -= n;
    }
}

/* The reverse (pydronecan's be_from_le_bits); the caller checks the stream is long enough. */
static uint32_t get_bits(const uint8_t *buf, unsigned *off, unsigned bitlen)
{
    uint32_t value = 0;
    unsigned shift = 0;
    while (bitlen > 0u) {
        const unsigned n = bitlen >= 8u ? 8u : bitlen;
        uint32_t chunk = 0;
        unsigned i;
        for (i = 0; i < n; ++i) {
            chunk = (chunk << 1) | ((uint32_t)(buf[*off >> 3] >> (7u - (*off & 7u))) & 1u);
            ++*off;
        }
        value |= chunk << shift;
        shift += n;
        bitlen -= n;
    }
    return value;
}

static void zero(uint8_t *p, size_t n)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        p[i] = 0;
    }
}

/* ---- serialisation ---------------------------------------------------------------------- */
int8_t dc_serialize_array_command(const dc_array_command_t *msg, uint8_t out[60])
{
    unsigned off = 0, i;
    if (msg == NULL || out == NULL) {
        return -AUV_E_ARG;
    }
    if (msg->n < 1u || msg->n > DC_MAX_COMMANDS) {
        return -AUV_E_DC_ARRAY_LENGTH;
    }
    zero(out, (size_t)msg->n * DC_COMMAND_BYTES);
    /* tail array optimisation: the last field is the array of >= 8-bit items, no length */
    for (i = 0; i < msg->n; ++i) {
        put_bits(out, &off, msg->commands[i].actuator_id, 8u);
        put_bits(out, &off, msg->commands[i].command_type, 8u);
        put_bits(out, &off, msg->commands[i].command_value_f16, 16u);
    }
    return (int8_t)(off / 8u);
}

int8_t dc_serialize_actuator_status(const dc_actuator_status_t *msg, uint8_t out[8])
{
    unsigned off = 0;
    if (msg == NULL || out == NULL) {
        return -AUV_E_ARG;
    }
    if (msg->power_rating_pct > 127u) {
        return -AUV_E_OUT_OF_RANGE;
    }
    zero(out, DC_ACTUATOR_STATUS_BYTES);
    put_bits(out, &off, msg->actuator_id, 8u);
    put_bits(out, &off, msg->position_f16, 16u);
    put_bits(out, &off, msg->force_f16, 16u);
    put_bits(out, &off, msg->speed_f16, 16u);
    put_bits(out, &off, 0u, 1u); /* void1 */
    put_bits(out, &off, msg->power_rating_pct, 7u);
    return (int8_t)(off / 8u);
}

int8_t dc_serialize_node_status(const dc_node_status_t *msg, uint8_t out[7])
{
    unsigned off = 0;
    if (msg == NULL || out == NULL) {
        return -AUV_E_ARG;
    }
    if (msg->health > 3u || msg->mode > 7u || msg->sub_mode > 7u) {
        return -AUV_E_OUT_OF_RANGE;
    }
    zero(out, DC_NODE_STATUS_BYTES);
    put_bits(out, &off, msg->uptime_sec, 32u);
    put_bits(out, &off, msg->health, 2u);
    put_bits(out, &off, msg->mode, 3u);
    put_bits(out, &off, msg->sub_mode, 3u);
    put_bits(out, &off, msg->vendor_specific_status_code, 16u);
    return (int8_t)(off / 8u);
}

int8_t dc_deserialize_array_command(const uint8_t *payload, size_t len, dc_array_command_t *out)
{
    dc_array_command_t m;
    unsigned off = 0, i;
    if ((payload == NULL && len > 0u) || out == NULL) {
        return -AUV_E_ARG;
    }
    if (len > DC_ARRAY_COMMAND_MAX_BYTES) {
        return -AUV_E_DC_ARRAY_LENGTH;
    }
    if (len % DC_COMMAND_BYTES != 0u) {
        return -AUV_E_DC_PAYLOAD_SHORT; /* the last command is cut short */
    }
    m.n = (uint8_t)(len / DC_COMMAND_BYTES);
    for (i = 0; i < DC_MAX_COMMANDS; ++i) {
        m.commands[i].actuator_id = 0;
        m.commands[i].command_type = 0;
        m.commands[i].command_value_f16 = 0;
    }
    for (i = 0; i < m.n; ++i) {
        m.commands[i].actuator_id = (uint8_t)get_bits(payload, &off, 8u);
        m.commands[i].command_type = (uint8_t)get_bits(payload, &off, 8u);
        m.commands[i].command_value_f16 = (uint16_t)get_bits(payload, &off, 16u);
    }
    *out = m;
    return AUV_OK;
}

int8_t dc_deserialize_actuator_status(const uint8_t *payload, size_t len,
                                      dc_actuator_status_t *out)
{
    unsigned off = 0;
    if ((payload == NULL && len > 0u) || out == NULL) {
        return -AUV_E_ARG;
    }
    if (len < DC_ACTUATOR_STATUS_BYTES) {
        return -AUV_E_DC_PAYLOAD_SHORT;
    }
    if (len > DC_ACTUATOR_STATUS_BYTES) {
        return -AUV_E_DC_PAYLOAD_LONG;
    }
    out->actuator_id = (uint8_t)get_bits(payload, &off, 8u);
    out->position_f16 = (uint16_t)get_bits(payload, &off, 16u);
    out->force_f16 = (uint16_t)get_bits(payload, &off, 16u);
    out->speed_f16 = (uint16_t)get_bits(payload, &off, 16u);
    (void)get_bits(payload, &off, 1u); /* void1: ignored, as pydronecan */
    out->power_rating_pct = (uint8_t)get_bits(payload, &off, 7u);
    return AUV_OK;
}

int8_t dc_deserialize_node_status(const uint8_t *payload, size_t len, dc_node_status_t *out)
{
    unsigned off = 0;
    if ((payload == NULL && len > 0u) || out == NULL) {
        return -AUV_E_ARG;
    }
    if (len < DC_NODE_STATUS_BYTES) {
        return -AUV_E_DC_PAYLOAD_SHORT;
    }
    if (len > DC_NODE_STATUS_BYTES) {
        return -AUV_E_DC_PAYLOAD_LONG;
    }
    out->uptime_sec = get_bits(payload, &off, 32u);
    out->health = (uint8_t)get_bits(payload, &off, 2u);
    out->mode = (uint8_t)get_bits(payload, &off, 3u);
    out->sub_mode = (uint8_t)get_bits(payload, &off, 3u);
    out->vendor_specific_status_code = (uint16_t)get_bits(payload, &off, 16u);
    return AUV_OK;
}

/* ---- frames ----------------------------------------------------------------------------- */
static uint32_t message_id(uint8_t priority, uint16_t data_type_id, uint8_t source_node_id)
{
    return ((uint32_t)priority << 24) | ((uint32_t)data_type_id << 8) | (uint32_t)source_node_id;
}

static size_t frame_count(size_t len)
{
    /* one frame holds 7 bytes and the tail; a longer transfer adds the 2-byte CRC */
    return len <= 7u ? 1u : (len + 2u + 6u) / 7u;
}

int8_t dc_encode_frames(uint16_t data_type_id, uint16_t crc_seed, const uint8_t *payload,
                        size_t len, uint8_t priority, uint8_t source_node_id,
                        uint8_t transfer_id, dc_frame_t *frames, size_t cap)
{
    uint8_t buf[DC_RX_BUF_BYTES];
    size_t total, pos = 0, count, k;
    uint8_t toggle = 0;
    uint32_t id;
    if ((payload == NULL && len > 0u) || frames == NULL) {
        return -AUV_E_ARG;
    }
    if (priority > DC_PRIO_MAX || source_node_id < 1u || source_node_id > DC_NODE_ID_MAX ||
        transfer_id > DC_TRANSFER_ID_MAX || len > DC_RX_BUF_BYTES - 2u) {
        return -AUV_E_OUT_OF_RANGE;
    }
    count = frame_count(len);
    if (cap < count) {
        return -AUV_E_ARG;
    }
    if (count > 1u) {
        const uint16_t crc = dc_crc16(crc_seed, payload, len);
        buf[0] = (uint8_t)(crc & 0xFFu);
        buf[1] = (uint8_t)(crc >> 8);
        for (k = 0; k < len; ++k) {
            buf[2u + k] = payload[k];
        }
        total = len + 2u;
    } else {
        for (k = 0; k < len; ++k) {
            buf[k] = payload[k];
        }
        total = len;
    }
    id = message_id(priority, data_type_id, source_node_id);
    for (k = 0; k < count; ++k) {
        const size_t n = total - pos < 7u ? total - pos : 7u;
        size_t i;
        dc_frame_t *f = &frames[k];
        f->id = id;
        for (i = 0; i < 8u; ++i) {
            f->data[i] = 0;
        }
        for (i = 0; i < n; ++i) {
            f->data[i] = buf[pos + i];
        }
        pos += n;
        f->data[n] = (uint8_t)((k == 0u ? DC_TAIL_SOT : 0u) | (k + 1u == count ? DC_TAIL_EOT : 0u) |
                               toggle | transfer_id);
        f->len = (uint8_t)(n + 1u);
        toggle = (uint8_t)(toggle ^ DC_TAIL_TOGGLE);
    }
    return (int8_t)count;
}

int8_t dc_encode_array_command(const dc_array_command_t *msg, uint8_t priority,
                               uint8_t source_node_id, uint8_t transfer_id, dc_frame_t *frames,
                               size_t cap)
{
    uint8_t p[DC_ARRAY_COMMAND_MAX_BYTES];
    const int8_t n = dc_serialize_array_command(msg, p);
    if (n < 0) {
        return n;
    }
    return dc_encode_frames((uint16_t)DC_ARRAY_COMMAND_ID, (uint16_t)DC_ARRAY_COMMAND_CRC, p,
                            (size_t)n, priority, source_node_id, transfer_id, frames, cap);
}

int8_t dc_encode_actuator_status(const dc_actuator_status_t *msg, uint8_t priority,
                                 uint8_t source_node_id, uint8_t transfer_id, dc_frame_t *frames,
                                 size_t cap)
{
    uint8_t p[DC_ACTUATOR_STATUS_BYTES];
    const int8_t n = dc_serialize_actuator_status(msg, p);
    if (n < 0) {
        return n;
    }
    return dc_encode_frames((uint16_t)DC_ACTUATOR_STATUS_ID, (uint16_t)DC_ACTUATOR_STATUS_CRC, p,
                            (size_t)n, priority, source_node_id, transfer_id, frames, cap);
}

int8_t dc_encode_node_status(const dc_node_status_t *msg, uint8_t priority,
                             uint8_t source_node_id, uint8_t transfer_id, dc_frame_t *frames,
                             size_t cap)
{
    uint8_t p[DC_NODE_STATUS_BYTES];
    const int8_t n = dc_serialize_node_status(msg, p);
    if (n < 0) {
        return n;
    }
    return dc_encode_frames((uint16_t)DC_NODE_STATUS_ID, (uint16_t)DC_NODE_STATUS_CRC, p,
                            (size_t)n, priority, source_node_id, transfer_id, frames, cap);
}

/* ---- reception -------------------------------------------------------------------------- */
static void slot_reset(dc_rx_slot_t *s)
{
    s->active = 0;
    s->len = 0;
    s->toggle = 0;
    s->transfer_id = 0;
    s->can_id = 0;
}

void dc_rx_init(dc_rx_t *rx)
{
    size_t i;
    if (rx == NULL) {
        return;
    }
    for (i = 0; i < sizeof rx->slot / sizeof rx->slot[0]; ++i) {
        slot_reset(&rx->slot[i]);
        zero(rx->slot[i].buf, sizeof rx->slot[i].buf);
    }
}

/* payload of a completed transfer -> *out */
static int8_t finish(uint16_t dtid, uint32_t id, uint8_t tid, const uint8_t *payload,
                     size_t len, dc_transfer_t *out)
{
    dc_transfer_t t;
    int8_t r;
    if (dtid == DC_ARRAY_COMMAND_ID) {
        r = dc_deserialize_array_command(payload, len, &t.msg.array_command);
    } else if (dtid == DC_ACTUATOR_STATUS_ID) {
        r = dc_deserialize_actuator_status(payload, len, &t.msg.actuator_status);
    } else {
        r = dc_deserialize_node_status(payload, len, &t.msg.node_status);
    }
    if (r != AUV_OK) {
        return r;
    }
    t.data_type_id = dtid;
    t.priority = (uint8_t)((id >> 24) & 0x1Fu);
    t.source_node_id = (uint8_t)(id & 0x7Fu);
    t.transfer_id = tid;
    *out = t;
    return DC_RX_DONE;
}

static size_t max_payload(uint16_t dtid)
{
    if (dtid == DC_ARRAY_COMMAND_ID) {
        return DC_ARRAY_COMMAND_MAX_BYTES;
    }
    return dtid == DC_ACTUATOR_STATUS_ID ? DC_ACTUATOR_STATUS_BYTES : DC_NODE_STATUS_BYTES;
}

static uint16_t crc_seed(uint16_t dtid)
{
    if (dtid == DC_ARRAY_COMMAND_ID) {
        return (uint16_t)DC_ARRAY_COMMAND_CRC;
    }
    return (uint16_t)(dtid == DC_ACTUATOR_STATUS_ID ? DC_ACTUATOR_STATUS_CRC : DC_NODE_STATUS_CRC);
}

int8_t dc_rx_frame(dc_rx_t *rx, uint32_t id, int extended, const uint8_t *data, size_t len,
                   dc_transfer_t *out)
{
    uint16_t dtid;
    uint8_t tail, tid, n;
    dc_rx_slot_t *s;
    size_t i;
    if (rx == NULL || out == NULL || (data == NULL && len > 0u)) {
        return -AUV_E_ARG;
    }
    if (!extended) {
        return -AUV_E_DC_NOT_EXTENDED;
    }
    if (id > 0x1FFFFFFFu) {
        return -AUV_E_OUT_OF_RANGE;
    }
    if (len < 1u || len > 8u) {
        return -AUV_E_DC_BAD_LENGTH;
    }
    if (id & 0x80u) {
        return -AUV_E_DC_SERVICE_FRAME;
    }
    if ((id & 0x7Fu) == 0u) {
        return -AUV_E_DC_ANONYMOUS_FRAME;
    }
    dtid = (uint16_t)((id >> 8) & 0xFFFFu);
    if (dtid == DC_ARRAY_COMMAND_ID) {
        s = &rx->slot[SLOT_ARRAY_COMMAND];
    } else if (dtid == DC_ACTUATOR_STATUS_ID) {
        s = &rx->slot[SLOT_ACTUATOR_STATUS];
    } else if (dtid == DC_NODE_STATUS_ID) {
        s = &rx->slot[SLOT_NODE_STATUS];
    } else {
        return -AUV_E_DC_UNKNOWN_TYPE;
    }
    tail = data[len - 1u];
    tid = (uint8_t)(tail & DC_TAIL_TID_MASK);
    n = (uint8_t)(len - 1u); /* bytes before the tail */

    if (tail & DC_TAIL_SOT) {
        if (s->active && s->can_id == id && s->transfer_id == tid) {
            slot_reset(s); /* a new start of the transfer in progress (pydronecan's key) */
        }
        if (tail & DC_TAIL_EOT) {
            /* single-frame transfer: the transfer in progress (if any) is left alone */
            if (tail & DC_TAIL_TOGGLE) {
                return -AUV_E_DC_BAD_TOGGLE;
            }
            return finish(dtid, id, tid, data, n, out);
        }
        /* first frame of a multi-frame transfer: restarts the type's reassembly */
        slot_reset(s);
        if (tail & DC_TAIL_TOGGLE) {
            return -AUV_E_DC_BAD_TOGGLE;
        }
        if (len != 8u) {
            return -AUV_E_DC_BAD_LENGTH;
        }
        for (i = 0; i < n; ++i) {
            s->buf[i] = data[i];
        }
        s->len = n;
        s->can_id = id;
        s->transfer_id = tid;
        s->toggle = DC_TAIL_TOGGLE;
        s->active = 1;
        return DC_RX_PENDING;
    }
    /* a continuation frame */
    if (!s->active || s->can_id != id) {
        return -AUV_E_DC_MISSED_START;
    }
    if (tid != s->transfer_id) {
        return -AUV_E_DC_TRANSFER_ID; /* a frame of another transfer: this one goes on */
    }
    if ((uint8_t)(tail & DC_TAIL_TOGGLE) != s->toggle) {
        slot_reset(s);
        return -AUV_E_DC_BAD_TOGGLE;
    }
    if (!(tail & DC_TAIL_EOT) && len != 8u) {
        slot_reset(s);
        return -AUV_E_DC_BAD_LENGTH;
    }
    if ((size_t)s->len + n > 2u + max_payload(dtid)) {
        slot_reset(s);
        return dtid == DC_ARRAY_COMMAND_ID ? -AUV_E_DC_ARRAY_LENGTH : -AUV_E_DC_PAYLOAD_LONG;
    }
    for (i = 0; i < n; ++i) {
        s->buf[s->len + i] = data[i];
    }
    s->len = (uint8_t)(s->len + n);
    s->toggle = (uint8_t)(s->toggle ^ DC_TAIL_TOGGLE);
    if (!(tail & DC_TAIL_EOT)) {
        return DC_RX_PENDING;
    }
    {
        const uint16_t want = (uint16_t)((uint16_t)s->buf[0] | (uint16_t)((uint16_t)s->buf[1] << 8));
        const size_t plen = (size_t)s->len - 2u;
        slot_reset(s); /* the bytes stay in buf until the next start */
        if (dc_crc16(crc_seed(dtid), s->buf + 2, plen) != want) {
            return -AUV_E_DC_BAD_CRC;
        }
        return finish(dtid, id, tid, s->buf + 2, plen, out);
    }
}
