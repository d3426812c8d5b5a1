/*
 * Fin-servo CAN protocol codec (C99, no heap): the frames of autopilot/data/fin_servo.dbc,
 * byte for byte as the Python codec (autopilot/runtime/servo_codec.py, cantools) produces them;
 * tests/vectors/can_frames.txt holds the reference frames.
 *
 * Frames: standard 11-bit ids, DLC 8, little-endian signals, reserved bits 0, byte 7 =
 * CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF) over the id (low byte, high byte) and
 * bytes 0-6. Angles are int16 in 0.01 deg, range [-180, 180] deg; encoding rounds to the nearest
 * 0.01 deg, ties to even (nearbyint in the default rounding mode, as Python's round).
 */
#ifndef SERVO_CODEC_H
#define SERVO_CODEC_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SERVO_CMD_ID 0x201u
#define SERVO_STATUS_ID 0x181u
#define SERVO_HEARTBEAT_ID 0x701u
#define SERVO_DLC 8u
#define SERVO_ANGLE_MAX_DEG 180.0

#define SERVO_STATE_DISABLED 0u
#define SERVO_STATE_ENABLED 1u
#define SERVO_STATE_SAFE 2u
#define SERVO_STATE_TIMEOUT 3u

#define SERVO_FAULT_STUCK 0x01u
#define SERVO_FAULT_OFFSET 0x02u
#define SERVO_FAULT_OVERCURRENT 0x04u
#define SERVO_FAULT_SLOW 0x08u
#define SERVO_FAULT_ANY 0x80u

/* Results: the library's one convention (auv_shared_gen.h, from autopilot/data/shared.toml):
 * functions return int8_t, AUV_OK (0) on success, -AUV_E_<NAME> on failure:
 *   -AUV_E_OUT_OF_RANGE       encode: a value outside the DBC range / decode: out_of_range
 *   -AUV_E_NONFINITE          encode: NaN or Inf
 *   -AUV_E_CAN_UNKNOWN_ID     unknown_id        -AUV_E_CAN_EXTENDED_ID     extended_id
 *   -AUV_E_CAN_WRONG_LENGTH   wrong_length      -AUV_E_CAN_BAD_CRC         bad_crc
 *   -AUV_E_CAN_RESERVED_BITS  reserved_bits     -AUV_E_CAN_REPEATED_COUNTER repeated_counter
 *   -AUV_E_CAN_STALE_COUNTER  stale_counter
 * (the Python decoder's reasons, autopilot.runtime.servo_codec.REASON_CODES, have the same
 * codes). */
#include "auv_shared_gen.h"

typedef struct {
    double angle_deg; /* fin command delta_c [deg], [-180, 180] */
    uint8_t enable;   /* 0 / 1 */
    uint8_t lockstep; /* 0 / 1 */
    uint8_t counter;  /* 0..15 */
    uint32_t step;    /* control step k */
} servo_cmd_t;

typedef struct {
    double meas_deg;    /* measured fin angle [deg] */
    double tracked_deg; /* angle the servo drives to [deg] */
    uint8_t state;      /* SERVO_STATE_* */
    uint8_t faults;     /* SERVO_FAULT_* bits (ANY is set on encode when another bit is) */
    uint8_t counter;    /* 0..15 */
    uint8_t step_lsb;   /* low byte of the step */
} servo_status_t;

typedef struct {
    uint16_t uptime_s;
    double current_a;     /* [0, 12.75] A, 0.05 A */
    int8_t temperature_c; /* [-40, 125] degC */
    double voltage_v;     /* [0, 25.5] V, 0.1 V */
    uint8_t fw_version;
    uint8_t counter;      /* 0..15 */
} servo_heartbeat_t;

/* 4-bit rolling counter check (as the Python CounterTracker: max_delta 7, resync after 3). */
typedef struct {
    uint8_t valid;
    uint8_t last;
    uint8_t stale_run;
    uint32_t lost;
} servo_counter_t;

uint8_t servo_crc8(const uint8_t *data, size_t len);
uint8_t servo_frame_crc(uint32_t id, const uint8_t data[8]);

int8_t servo_encode_cmd(const servo_cmd_t *cmd, uint8_t out[8]);
int8_t servo_encode_status(const servo_status_t *st, uint8_t out[8]);
int8_t servo_encode_heartbeat(const servo_heartbeat_t *hb, uint8_t out[8]);

/* Decode with validation (extended id, length, CRC, reserved bits, ranges; no counter check). */
int8_t servo_decode_cmd(uint32_t id, int extended, const uint8_t *data, size_t len,
                        servo_cmd_t *out);
int8_t servo_decode_status(uint32_t id, int extended, const uint8_t *data, size_t len,
                           servo_status_t *out);
int8_t servo_decode_heartbeat(uint32_t id, int extended, const uint8_t *data, size_t len,
                              servo_heartbeat_t *out);

void servo_counter_reset(servo_counter_t *t);
int8_t servo_counter_check(servo_counter_t *t, uint8_t counter);

#ifdef __cplusplus
}
#endif

#endif /* SERVO_CODEC_H */
