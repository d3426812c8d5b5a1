/* cmocka tests of the DroneCAN codec (src/dronecan_codec.c) and its float16 conversion
 * (src/dronecan_f16.c): every line of tests/vectors/dronecan_frames.txt (AUV_VECTORS=dir), made
 * by tools/gen_dronecan_vectors.py with pydronecan: the float16 conversions bit for bit, every
 * encoded transfer byte for byte and decoded back, every receiver result of the malformed frame
 * sequences; and the argument refusals. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dronecan_codec.h"
#include "dronecan_f16.h"

#define MAX_SEQ 24

typedef struct {
    uint32_t id;
    int ext;
    uint8_t data[16];
    size_t len;
} vframe;

static const struct {
    const char *name;
    int code;
} RESULTS[] = {
    {"PENDING", DC_RX_PENDING},
    {"DONE", DC_RX_DONE},
    {"OUT_OF_RANGE", -AUV_E_OUT_OF_RANGE},
    {"DC_NOT_EXTENDED", -AUV_E_DC_NOT_EXTENDED},
    {"DC_SERVICE_FRAME", -AUV_E_DC_SERVICE_FRAME},
    {"DC_ANONYMOUS_FRAME", -AUV_E_DC_ANONYMOUS_FRAME},
    {"DC_UNKNOWN_TYPE", -AUV_E_DC_UNKNOWN_TYPE},
    {"DC_BAD_LENGTH", -AUV_E_DC_BAD_LENGTH},
    {"DC_MISSED_START", -AUV_E_DC_MISSED_START},
    {"DC_BAD_TOGGLE", -AUV_E_DC_BAD_TOGGLE},
    {"DC_TRANSFER_ID", -AUV_E_DC_TRANSFER_ID},
    {"DC_BAD_CRC", -AUV_E_DC_BAD_CRC},
    {"DC_PAYLOAD_SHORT", -AUV_E_DC_PAYLOAD_SHORT},
    {"DC_PAYLOAD_LONG", -AUV_E_DC_PAYLOAD_LONG},
    {"DC_ARRAY_LENGTH", -AUV_E_DC_ARRAY_LENGTH},
};

static int result_code(const char *name, size_t n)
{
    size_t i;
    for (i = 0; i < sizeof RESULTS / sizeof RESULTS[0]; i++) {
        if (strlen(RESULTS[i].name) == n && strncmp(RESULTS[i].name, name, n) == 0) {
            return RESULTS[i].code;
        }
    }
    fail_msg("unknown result name %.*s", (int)n, name);
    return 999;
}

/* the value of key=... in line (up to the next space or end of line), or NULL */
static const char *kv(const char *line, const char *key)
{
    const size_t n = strlen(key);
    const char *p = line;
    while ((p = strstr(p, key)) != NULL) {
        if ((p == line || p[-1] == ' ') && p[n] == '=') {
            return p + n + 1;
        }
        p += n;
    }
    return NULL;
}

static size_t token_len(const char *p)
{
    size_t n = 0;
    while (p[n] != '\0' && p[n] != ' ' && p[n] != '\n' && p[n] != '\r') {
        n++;
    }
    return n;
}

static int hexval(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
}

/* frames=ID#HEX,s:ID#HEX,... -> out; returns the count */
static size_t parse_frames(const char *p, vframe *out, size_t cap)
{
    size_t n = 0;
    assert_non_null(p);
    for (;;) {
        vframe *f;
        char *end;
        assert_true(n < cap);
        f = &out[n];
        memset(f, 0, sizeof *f);
        f->ext = 1;
        if (p[0] == 's' && p[1] == ':') {
            f->ext = 0;
            p += 2;
        }
        f->id = (uint32_t)strtoul(p, &end, 16);
        assert_true(*end == '#');
        p = end + 1;
        while (hexval(p[0]) >= 0 && hexval(p[1]) >= 0) {
            assert_true(f->len < sizeof f->data);
            f->data[f->len++] = (uint8_t)(hexval(p[0]) * 16 + hexval(p[1]));
            p += 2;
        }
        n++;
        if (*p != ',') {
            return n;
        }
        p++;
    }
}

/* M of the vectors for a received transfer */
static void format_transfer(const dc_transfer_t *t, char *buf, size_t cap)
{
    int k = 0;
    unsigned i;
    const char *type = t->data_type_id == DC_ARRAY_COMMAND_ID     ? "AC"
                       : t->data_type_id == DC_ACTUATOR_STATUS_ID ? "ST"
                                                                  : "NS";
    k = snprintf(buf, cap, "%s/%u/%u/%u/", type, t->priority, t->source_node_id, t->transfer_id);
    if (t->data_type_id == DC_ARRAY_COMMAND_ID) {
        const dc_array_command_t *m = &t->msg.array_command;
        for (i = 0; i < m->n; i++) {
            k += snprintf(buf + k, cap - (size_t)k, "%s%u:%u:%04X", i ? "," : "",
                          m->commands[i].actuator_id, m->commands[i].command_type,
                          m->commands[i].command_value_f16);
        }
    } else if (t->data_type_id == DC_ACTUATOR_STATUS_ID) {
        const dc_actuator_status_t *m = &t->msg.actuator_status;
        snprintf(buf + k, cap - (size_t)k, "%u:%04X:%04X:%04X:%u", m->actuator_id,
                 m->position_f16, m->force_f16, m->speed_f16, m->power_rating_pct);
    } else {
        const dc_node_status_t *m = &t->msg.node_status;
        snprintf(buf + k, cap - (size_t)k, "%lu:%u:%u:%u:%u", (unsigned long)m->uptime_sec,
                 m->health, m->mode, m->sub_mode, m->vendor_specific_status_code);
    }
}

static unsigned long next_num(const char **p, int base)
{
    char *end;
    const unsigned long v = strtoul(*p, &end, base);
    assert_true(end != *p);
    *p = end;
    if (**p == '/' || **p == ':' || **p == ',') {
        (*p)++;
    }
    return v;
}

/* msg=M -> the transfer to encode */
static void parse_msg(const char *p, dc_transfer_t *t)
{
    memset(t, 0, sizeof *t);
    assert_non_null(p);
    t->data_type_id = (uint16_t)(p[0] == 'A' ? DC_ARRAY_COMMAND_ID
                                 : p[0] == 'S' ? DC_ACTUATOR_STATUS_ID
                                               : DC_NODE_STATUS_ID);
    p += 3;
    t->priority = (uint8_t)next_num(&p, 10);
    t->source_node_id = (uint8_t)next_num(&p, 10);
    t->transfer_id = (uint8_t)next_num(&p, 10);
    if (t->data_type_id == DC_ARRAY_COMMAND_ID) {
        dc_array_command_t *m = &t->msg.array_command;
        while (*p != ' ' && *p != '\n' && *p != '\0') {
            assert_true(m->n < DC_MAX_COMMANDS);
            m->commands[m->n].actuator_id = (uint8_t)next_num(&p, 10);
            m->commands[m->n].command_type = (uint8_t)next_num(&p, 10);
            m->commands[m->n].command_value_f16 = (uint16_t)next_num(&p, 16);
            m->n++;
        }
    } else if (t->data_type_id == DC_ACTUATOR_STATUS_ID) {
        dc_actuator_status_t *m = &t->msg.actuator_status;
        m->actuator_id = (uint8_t)next_num(&p, 10);
        m->position_f16 = (uint16_t)next_num(&p, 16);
        m->force_f16 = (uint16_t)next_num(&p, 16);
        m->speed_f16 = (uint16_t)next_num(&p, 16);
        m->power_rating_pct = (uint8_t)next_num(&p, 10);
    } else {
        dc_node_status_t *m = &t->msg.node_status;
        m->uptime_sec = (uint32_t)next_num(&p, 10);
        m->health = (uint8_t)next_num(&p, 10);
        m->mode = (uint8_t)next_num(&p, 10);
        m->sub_mode = (uint8_t)next_num(&p, 10);
        m->vendor_specific_status_code = (uint16_t)next_num(&p, 10);
    }
}

static int8_t encode(const dc_transfer_t *t, dc_frame_t *frames, size_t cap)
{
    if (t->data_type_id == DC_ARRAY_COMMAND_ID) {
        return dc_encode_array_command(&t->msg.array_command, t->priority, t->source_node_id,
                                       t->transfer_id, frames, cap);
    }
    if (t->data_type_id == DC_ACTUATOR_STATUS_ID) {
        return dc_encode_actuator_status(&t->msg.actuator_status, t->priority,
                                         t->source_node_id, t->transfer_id, frames, cap);
    }
    return dc_encode_node_status(&t->msg.node_status, t->priority, t->source_node_id,
                                 t->transfer_id, frames, cap);
}

static uint32_t fbits(float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    return u;
}

static float ffrom(uint32_t u)
{
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

static int is_nan_bits(uint32_t u)
{
    return (u & 0x7F800000u) == 0x7F800000u && (u & 0x007FFFFFu) != 0u;
}

/* the float a vector's value (repr of a double) is set from, as struct.pack('<f') rounds it;
 * beyond the float range the saturation gives the same as pydronecan's on the double */
static float value_as_float(const char *p)
{
    double d = strtod(p, NULL);
    if (d > 1e38) {
        d = 1e38;
    } else if (d < -1e38) {
        d = -1e38;
    }
    return (float)d;
}

static FILE *open_vectors(void)
{
    const char *dir = getenv("AUV_VECTORS");
    char path[512];
    FILE *fp;
    if (dir == NULL) {
        print_message("AUV_VECTORS not set: DroneCAN vectors skipped\n");
        skip();
    }
    snprintf(path, sizeof path, "%s/dronecan_frames.txt", dir);
    fp = fopen(path, "r");
    assert_non_null(fp);
    return fp;
}

static void test_f16_vectors(void **unused)
{
    static char line[8192];
    FILE *fp = open_vectors();
    int n = 0;
    (void)unused;
    while (fgets(line, sizeof line, fp) != NULL) {
        uint32_t in, back, got_back;
        unsigned h, sat;
        if (strncmp(line, "f16 ", 4) != 0) {
            continue;
        }
        in = (uint32_t)strtoul(kv(line, "f32"), NULL, 16);
        h = (unsigned)strtoul(kv(line, "f16"), NULL, 16);
        sat = (unsigned)strtoul(kv(line, "sat"), NULL, 16);
        back = (uint32_t)strtoul(kv(line, "back"), NULL, 16);
        assert_int_equal(dc_f16_from_f32(ffrom(in)), h);
        assert_int_equal(dc_f16_from_f32_saturated(ffrom(in)), sat);
        got_back = fbits(dc_f32_from_f16((uint16_t)h));
        if (is_nan_bits(back)) {
            /* Python's float32 -> double -> float32 may quiet a NaN: NaN and its sign */
            assert_true(is_nan_bits(got_back));
            assert_int_equal(got_back >> 31, back >> 31);
        } else {
            assert_int_equal(got_back, back);
        }
        n++;
    }
    fclose(fp);
    print_message("%d float16 conversions bit for bit\n", n);
    assert_true(n >= 300);
}

static void check_values(const char *line, const dc_transfer_t *t)
{
    const char *p = kv(line, "values");
    unsigned i = 0;
    if (p == NULL) {
        return;
    }
    for (;;) {
        const uint16_t got = dc_f16_from_f32_saturated(value_as_float(p));
        uint16_t want;
        if (t->data_type_id == DC_ARRAY_COMMAND_ID) {
            assert_true(i < t->msg.array_command.n);
            want = t->msg.array_command.commands[i].command_value_f16;
        } else {
            const dc_actuator_status_t *m = &t->msg.actuator_status;
            assert_true(i < 3u);
            want = i == 0 ? m->position_f16 : i == 1 ? m->force_f16 : m->speed_f16;
        }
        assert_int_equal(got, want);
        i++;
        while (*p != ',' && *p != ' ' && *p != '\n' && *p != '\0') {
            p++;
        }
        if (*p != ',') {
            break;
        }
        p++;
    }
}

static void test_encode_vectors(void **unused)
{
    static char line[8192];
    FILE *fp = open_vectors();
    int n = 0, nframes = 0;
    (void)unused;
    while (fgets(line, sizeof line, fp) != NULL) {
        dc_transfer_t t, got;
        vframe want[MAX_SEQ];
        dc_frame_t frames[DC_MAX_FRAMES + 1];
        dc_rx_t rx;
        char text[1024];
        const char *m;
        size_t nw, i;
        int8_t r;
        if (strncmp(line, "encode ", 7) != 0) {
            continue;
        }
        m = kv(line, "msg");
        parse_msg(m, &t);
        nw = parse_frames(kv(line, "frames"), want, MAX_SEQ);
        memset(frames, 0xA5, sizeof frames);
        r = encode(&t, frames, DC_MAX_FRAMES);
        assert_int_equal(r, (int)nw);
        for (i = 0; i < nw; i++) {
            assert_true(want[i].ext);
            assert_int_equal(frames[i].id, want[i].id);
            assert_int_equal(frames[i].len, want[i].len);
            assert_memory_equal(frames[i].data, want[i].data, want[i].len);
        }
        /* exactly the frames needed: one fewer is refused, nothing written past them */
        if (nw > 1u) {
            dc_frame_t few[DC_MAX_FRAMES];
            assert_int_equal(encode(&t, few, nw - 1u), -AUV_E_ARG);
        }
        assert_int_equal(frames[nw].len, 0xA5);
        check_values(line, &t);
        /* and back, frame by frame */
        dc_rx_init(&rx);
        memset(&got, 0, sizeof got);
        for (i = 0; i < nw; i++) {
            r = dc_rx_frame(&rx, want[i].id, 1, want[i].data, want[i].len, &got);
            assert_int_equal(r, i + 1u == nw ? DC_RX_DONE : DC_RX_PENDING);
        }
        format_transfer(&got, text, sizeof text);
        assert_memory_equal(text, m, token_len(m));
        assert_int_equal(strlen(text), token_len(m));
        n++;
        nframes += (int)nw;
    }
    fclose(fp);
    print_message("%d transfers (%d frames) encoded byte for byte and decoded back\n", n,
                  nframes);
    assert_true(n >= 250);
}

static void test_rx_vectors(void **unused)
{
    static char line[8192];
    FILE *fp = open_vectors();
    int n = 0;
    (void)unused;
    while (fgets(line, sizeof line, fp) != NULL) {
        vframe fr[MAX_SEQ];
        dc_rx_t rx;
        dc_transfer_t got, last;
        const char *e, *m;
        size_t nf, i;
        int done = 0;
        if (strncmp(line, "rx ", 3) != 0) {
            continue;
        }
        nf = parse_frames(kv(line, "frames"), fr, MAX_SEQ);
        e = kv(line, "expect");
        assert_non_null(e);
        dc_rx_init(&rx);
        memset(&last, 0, sizeof last);
        for (i = 0; i < nf; i++) {
            size_t k = 0;
            int want, r;
            while (e[k] != ',' && e[k] != ' ' && e[k] != '\n' && e[k] != '\0') {
                k++;
            }
            want = result_code(e, k);
            memset(&got, 0x5A, sizeof got);
            r = dc_rx_frame(&rx, fr[i].id, fr[i].ext, fr[i].data, fr[i].len, &got);
            if (r != want) {
                fail_msg("frame %u of %s: %d, expected %.*s", (unsigned)i, line, r, (int)k, e);
            }
            if (r == DC_RX_DONE) {
                last = got;
                done = 1;
            } else {
                /* *out is written only on DONE */
                uint8_t pattern[sizeof got];
                memset(pattern, 0x5A, sizeof pattern);
                assert_memory_equal(&got, pattern, sizeof got);
            }
            e += k;
            if (*e == ',') {
                e++;
            }
        }
        m = kv(line, "msg");
        assert_int_equal(done, m != NULL);
        if (m != NULL) {
            char text[1024];
            format_transfer(&last, text, sizeof text);
            assert_memory_equal(text, m, token_len(m));
            assert_int_equal(strlen(text), token_len(m));
        }
        n++;
    }
    fclose(fp);
    print_message("%d receiver sequences with their results\n", n);
    assert_true(n >= 50);
}

static void test_crc(void **unused)
{
    const uint8_t check[] = "123456789";
    (void)unused;
    assert_int_equal(dc_crc16(0xFFFFu, check, 9), 0x29B1u); /* CRC-16-CCITT-FALSE */
    assert_int_equal(dc_signature_crc(DC_ARRAY_COMMAND_SIGNATURE), DC_ARRAY_COMMAND_CRC);
    assert_int_equal(dc_signature_crc(DC_ACTUATOR_STATUS_SIGNATURE), DC_ACTUATOR_STATUS_CRC);
    assert_int_equal(dc_signature_crc(DC_NODE_STATUS_SIGNATURE), DC_NODE_STATUS_CRC);
}

static void test_encode_refusals(void **unused)
{
    dc_array_command_t ac;
    dc_actuator_status_t st;
    dc_node_status_t ns;
    dc_frame_t f[DC_MAX_FRAMES];
    uint8_t buf[60];
    (void)unused;
    memset(&ac, 0, sizeof ac);
    memset(&st, 0, sizeof st);
    memset(&ns, 0, sizeof ns);
    ac.n = 1;
    assert_int_equal(dc_encode_array_command(&ac, 1, 10, 0, f, 1), 1);
    assert_int_equal(dc_encode_array_command(&ac, 31, 127, 31, f, 1), 1);
    assert_int_equal(dc_encode_array_command(&ac, 32, 10, 0, f, 1), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(dc_encode_array_command(&ac, 1, 0, 0, f, 1), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(dc_encode_array_command(&ac, 1, 128, 0, f, 1), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(dc_encode_array_command(&ac, 1, 10, 32, f, 1), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(dc_encode_array_command(&ac, 1, 10, 0, f, 0), -AUV_E_ARG);
    assert_int_equal(dc_encode_array_command(&ac, 1, 10, 0, NULL, 1), -AUV_E_ARG);
    assert_int_equal(dc_encode_array_command(NULL, 1, 10, 0, f, 1), -AUV_E_ARG);
    ac.n = 0;
    assert_int_equal(dc_encode_array_command(&ac, 1, 10, 0, f, 1), -AUV_E_DC_ARRAY_LENGTH);
    ac.n = 16;
    assert_int_equal(dc_encode_array_command(&ac, 1, 10, 0, f, 9), -AUV_E_DC_ARRAY_LENGTH);
    ac.n = 15;
    assert_int_equal(dc_encode_array_command(&ac, 1, 10, 0, f, 8), -AUV_E_ARG);
    assert_int_equal(dc_encode_array_command(&ac, 1, 10, 0, f, 9), 9);
    assert_int_equal(dc_serialize_array_command(&ac, buf), 60);
    st.power_rating_pct = 127;
    assert_int_equal(dc_encode_actuator_status(&st, 16, 20, 0, f, 2), 2);
    assert_int_equal(dc_encode_actuator_status(&st, 16, 20, 0, f, 1), -AUV_E_ARG);
    st.power_rating_pct = 128;
    assert_int_equal(dc_encode_actuator_status(&st, 16, 20, 0, f, 2), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(dc_encode_node_status(&ns, 20, 20, 0, f, 1), 1);
    ns.health = 4;
    assert_int_equal(dc_encode_node_status(&ns, 20, 20, 0, f, 1), -AUV_E_OUT_OF_RANGE);
    ns.health = 3;
    ns.mode = 8;
    assert_int_equal(dc_encode_node_status(&ns, 20, 20, 0, f, 1), -AUV_E_OUT_OF_RANGE);
    ns.mode = 7;
    ns.sub_mode = 8;
    assert_int_equal(dc_encode_node_status(&ns, 20, 20, 0, f, 1), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(dc_encode_frames(1010, 0, buf, 61, 1, 10, 0, f, 9), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(dc_encode_frames(1010, 0, NULL, 1, 1, 10, 0, f, 9), -AUV_E_ARG);
}

static void test_rx_arguments(void **unused)
{
    dc_rx_t rx;
    dc_transfer_t t;
    const uint8_t single[] = {1, 1, 0, 0x3C, 0xC0};
    const uint32_t id = (1u << 24) | (DC_ARRAY_COMMAND_ID << 8) | 10u;
    (void)unused;
    dc_rx_init(&rx);
    dc_rx_init(NULL);
    assert_int_equal(dc_rx_frame(NULL, id, 1, single, 5, &t), -AUV_E_ARG);
    assert_int_equal(dc_rx_frame(&rx, id, 1, NULL, 5, &t), -AUV_E_ARG);
    assert_int_equal(dc_rx_frame(&rx, id, 1, single, 5, NULL), -AUV_E_ARG);
    assert_int_equal(dc_rx_frame(&rx, id, 1, NULL, 0, &t), -AUV_E_DC_BAD_LENGTH);
    assert_int_equal(dc_rx_frame(&rx, id, 1, single, 5, &t), DC_RX_DONE);
    assert_int_equal(t.data_type_id, DC_ARRAY_COMMAND_ID);
    assert_int_equal(t.msg.array_command.n, 1);
    assert_int_equal(t.msg.array_command.commands[0].command_value_f16, 0x3C00);
    assert_int_equal(dc_f32_from_f16(0x3C00) > 0.99f && dc_f32_from_f16(0x3C00) < 1.01f, 1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_crc),
        cmocka_unit_test(test_encode_refusals),
        cmocka_unit_test(test_rx_arguments),
        cmocka_unit_test(test_f16_vectors),
        cmocka_unit_test(test_encode_vectors),
        cmocka_unit_test(test_rx_vectors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
