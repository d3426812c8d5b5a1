/*
 * Fin-servo CAN protocol codec (C99, no heap, no floating point): the frames of
 * autopilot/data/fin_servo.dbc, byte for byte as the Python codec (autopilot/runtime/
 * servo_codec.py, cantools) produces them; tests/vectors/can_frames.txt holds the reference frames.
 *
 * Frames: standard 11-bit ids, DLC 8, little-endian signals, reserved bits 0, byte 7 =
 * CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF) over the id (low byte, high byte) and
 * bytes 0-6.
 *
 * Integer API: every signal is given in the protocol's raw units, the DBC's scaling:
 *   angles       int16_t, 0.01 deg ("cdeg"), [-18000, 18000] = [-180, 180] deg
 *   current      uint8_t, 0.05 A,            [0, 255]       = [0, 12.75] A
 *   voltage      uint8_t, 0.1 V,             [0, 255]       = [0, 25.5] V
 *   temperature  int8_t,  1 degC,            [-40, 125]
 * so there is no float or double anywhere in the codec: a Cortex-M4F build (single-precision
 * FPU) pulls in no soft-float. Physical units <-> raw units: servo_units.h (in the core's real
 * type, outside the codec).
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

/* Raw units (DBC scaling) */
#define SERVO_CDEG_PER_DEG 100        /* angle LSB 0.01 deg */
#define SERVO_ANGLE_RAW_MAX 18000     /* 180 deg: CMD_ANGLE, MEAS_ANGLE, TRACKED_CMD in +-this */
#define SERVO_CURRENT_LSB_PER_A 20    /* CURRENT LSB 0.05 A */
#define SERVO_VOLTAGE_LSB_PER_V 10    /* SUPPLY_VOLTAGE LSB 0.1 V */
#define SERVO_TEMPERATURE_MIN_C (-40)
#define SERVO_TEMPERATURE_MAX_C 125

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
 *   -AUV_E_OUT_OF_RANGE       encode: a raw value outside the DBC range (an angle beyond
 *                             +-18000, a temperature outside [-40, 125], a counter above 15,
 *                             undefined fault bits, ...) / decode: out_of_range
 *   -AUV_E_CAN_UNKNOWN_ID     unknown_id        -AUV_E_CAN_EXTENDED_ID     extended_id
 *   -AUV_E_CAN_WRONG_LENGTH   wrong_length      -AUV_E_CAN_BAD_CRC         bad_crc
 *   -AUV_E_CAN_RESERVED_BITS  reserved_bits     -AUV_E_CAN_REPEATED_COUNTER repeated_counter
 *   -AUV_E_CAN_STALE_COUNTER  stale_counter
 * (the Python decoder's reasons, autopilot.runtime.servo_codec.REASON_CODES, have the same
 * codes). */
#include "auv_shared_gen.h"

typedef struct {
    int16_t angle_cdeg; /* CMD_ANGLE: fin command delta_c [0.01 deg], [-18000, 18000] */
    uint8_t enable;     /* 0 / 1 */
    uint8_t lockstep;   /* 0 / 1 */
    uint8_t counter;    /* 0..15 */
    uint32_t step;      /* control step k */
} servo_cmd_t;

typedef struct {
    int16_t meas_cdeg;    /* MEAS_ANGLE: measured fin angle [0.01 deg], [-18000, 18000] */
    int16_t tracked_cdeg; /* TRACKED_CMD: angle the servo drives to [0.01 deg] */
    uint8_t state;        /* SERVO_STATE_* */
    uint8_t faults;       /* SERVO_FAULT_* bits (ANY is set on encode when another bit is) */
    uint8_t counter;      /* 0..15 */
    uint8_t step_lsb;     /* low byte of the step */
} servo_status_t;

typedef struct {
    uint16_t uptime_s;     /* UPTIME [s] */
    uint8_t current_raw;   /* CURRENT [0.05 A]: 0..255 = [0, 12.75] A */
    int8_t temperature_c;  /* TEMPERATURE [degC], [-40, 125] */
    uint8_t voltage_raw;   /* SUPPLY_VOLTAGE [0.1 V]: 0..255 = [0, 25.5] V */
    uint8_t fw_version;
    uint8_t counter;       /* 0..15 */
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

/* Encode raw values into the 8 data bytes, CRC included: AUV_OK, -AUV_E_OUT_OF_RANGE (out
 * untouched) or -AUV_E_ARG for a NULL pointer. */
int8_t servo_encode_cmd(const servo_cmd_t *cmd, uint8_t out[8]);
int8_t servo_encode_status(const servo_status_t *st, uint8_t out[8]);
int8_t servo_encode_heartbeat(const servo_heartbeat_t *hb, uint8_t out[8]);

/* Decode with validation (extended id, length, CRC, reserved bits, ranges; no counter check),
 * in the Python decoder's order. *out is written only on success; -AUV_E_ARG for NULL. */
int8_t servo_decode_cmd(uint32_t id, int extended, const uint8_t *data, size_t len,
                        servo_cmd_t *out);
int8_t servo_decode_status(uint32_t id, int extended, const uint8_t *data, size_t len,
                           servo_status_t *out);
int8_t servo_decode_heartbeat(uint32_t id, int extended, const uint8_t *data, size_t len,
                              servo_heartbeat_t *out);

void servo_counter_reset(servo_counter_t *t);
/* AUV_OK (counter accepted, t follows it), -AUV_E_CAN_REPEATED_COUNTER,
 * -AUV_E_CAN_STALE_COUNTER, or -AUV_E_ARG for NULL. */
int8_t servo_counter_check(servo_counter_t *t, uint8_t counter);

#ifdef __cplusplus
}
#endif

#endif /* SERVO_CODEC_H */
