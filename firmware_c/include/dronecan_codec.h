/*
 * DroneCAN (UAVCAN v0) codec of the fin servo (C99, no heap, no floating point): the frames of
 * docs/dronecan.md, byte for byte as pydronecan (`dronecan` 1.0.27: DSDL serialisation with the
 * tail array optimisation of CAN 2.0, dronecan.transport.Transfer.to_frames / from_frames)
 * produces and accepts them; tests/vectors/dronecan_frames.txt holds the reference frames
 * (tools/gen_dronecan_vectors.py).
 *
 * Messages (29-bit message frames: priority << 24 | data type id << 8 | source node id):
 *   uavcan.equipment.actuator.ArrayCommand  1010  1..15 x (actuator_id u8, command_type u8,
 *                                                  command_value f16): 4 bytes each, no length
 *                                                  prefix (tail array optimisation); 1 command
 *                                                  = one frame, 15 commands = 9 frames
 *   uavcan.equipment.actuator.Status        1011  actuator_id u8, position f16, force f16,
 *                                                  speed f16, void1, power_rating_pct u7:
 *                                                  8 bytes = a two-frame transfer
 *   uavcan.protocol.NodeStatus               341  uptime_sec u32, health u2, mode u3,
 *                                                  sub_mode u3, vendor_specific_status_code
 *                                                  u16: 7 bytes = one frame
 * DSDL v0 bit order (pydronecan's): a field's value is cut into 8-bit chunks from its least
 * significant end (little-endian), each chunk written most significant bit first into the bit
 * stream; the stream fills each byte from its most significant bit.
 *
 * A transfer longer than 7 bytes starts with the transfer CRC (CRC-16-CCITT-FALSE, poly 0x1021,
 * seeded with the CRC of the data type signature: pydronecan's `base_crc`), low byte first.
 * Every frame ends with the tail byte: start of transfer (0x80), end of transfer (0x40),
 * toggle (0x20, 0 on the first frame, alternating), transfer id (5 bits).
 *
 * float16 values are carried as their raw IEEE 754 binary16 bits (`*_f16`, uint16_t): the
 * codec has no float or double. float <-> float16 (libuavcan's conversion, as pydronecan's
 * f16_from_f32 / f32_from_f16): dronecan_f16.h, outside the codec.
 *
 * Results: the library's one convention (auv_shared_gen.h, from autopilot/data/shared.toml):
 * int8_t, >= 0 on success, -AUV_E_<NAME> on failure.
 */
#ifndef DRONECAN_CODEC_H
#define DRONECAN_CODEC_H

#include <stddef.h>
#include <stdint.h>

#include "auv_shared_gen.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- data types (pydronecan: default_dtid, get_data_type_signature(), base_crc) ---------- */
#define DC_ARRAY_COMMAND_ID ((unsigned)AUV_DC_ARRAY_COMMAND_ID) /* 1010 */
#define DC_ARRAY_COMMAND_SIGNATURE 0xD8A7486238EC3AF3ull
#define DC_ARRAY_COMMAND_CRC 0x5E37u /* CRC-16 of the signature: the transfer CRC's seed */
#define DC_ACTUATOR_STATUS_ID ((unsigned)AUV_DC_STATUS_ID) /* 1011 */
#define DC_ACTUATOR_STATUS_SIGNATURE 0x5E9BBA44FAF1EA04ull
#define DC_ACTUATOR_STATUS_CRC 0x9A63u
#define DC_NODE_STATUS_ID ((unsigned)AUV_DC_NODE_STATUS_ID) /* 341 */
#define DC_NODE_STATUS_SIGNATURE 0x0F0868D0C1A7C6F1ull
#define DC_NODE_STATUS_CRC 0xBE5Fu

/* ---- the profile's priorities (docs/dronecan.md; generated from shared.toml [dronecan]) -- */
#define DC_PRIO_ARRAY_COMMAND ((unsigned)AUV_DC_PRIO_COMMAND)
#define DC_PRIO_ACTUATOR_STATUS ((unsigned)AUV_DC_PRIO_STATUS)
#define DC_PRIO_NODE_STATUS ((unsigned)AUV_DC_PRIO_NODE_STATUS)
#define DC_PRIO_MAX 31u

/* ---- sizes ------------------------------------------------------------------------------ */
#define DC_MAX_COMMANDS 15u
#define DC_COMMAND_BYTES 4u
#define DC_ARRAY_COMMAND_MAX_BYTES 60u /* 15 commands */
#define DC_ACTUATOR_STATUS_BYTES 8u
#define DC_NODE_STATUS_BYTES 7u
#define DC_MAX_FRAMES 9u /* 15 commands: 2 CRC + 60 payload bytes, 7 a frame */
#define DC_RX_BUF_BYTES 62u /* 2 CRC + the longest payload */
#define DC_NODE_ID_MAX 127u
#define DC_TRANSFER_ID_MAX 31u

/* ---- constants of the DSDL types -------------------------------------------------------- */
#define DC_COMMAND_TYPE_UNITLESS 0u
#define DC_COMMAND_TYPE_POSITION 1u
#define DC_COMMAND_TYPE_FORCE 2u
#define DC_COMMAND_TYPE_SPEED 3u
#define DC_COMMAND_TYPE_PWM 4u
#define DC_POWER_RATING_PCT_UNKNOWN 127u
#define DC_HEALTH_OK 0u
#define DC_HEALTH_WARNING 1u
#define DC_HEALTH_ERROR 2u
#define DC_HEALTH_CRITICAL 3u
#define DC_MODE_OPERATIONAL 0u
#define DC_MODE_INITIALIZATION 1u
#define DC_MODE_MAINTENANCE 2u
#define DC_MODE_SOFTWARE_UPDATE 3u
#define DC_MODE_OFFLINE 7u

/* ---- tail byte -------------------------------------------------------------------------- */
#define DC_TAIL_SOT 0x80u
#define DC_TAIL_EOT 0x40u
#define DC_TAIL_TOGGLE 0x20u
#define DC_TAIL_TID_MASK 0x1Fu

/* dc_rx_frame's successes */
#define DC_RX_PENDING 0 /* frame taken, the transfer is not complete */
#define DC_RX_DONE 1    /* a transfer completed: *out written */

/** One classic CAN frame: 29-bit id, 1..8 data bytes (the last is the tail byte). */
typedef struct {
    uint32_t id;
    uint8_t data[8];
    uint8_t len;
} dc_frame_t;

typedef struct {
    uint8_t actuator_id;
    uint8_t command_type;       /* DC_COMMAND_TYPE_* */
    uint16_t command_value_f16; /* float16 bits */
} dc_command_t;

typedef struct {
    uint8_t n; /* commands[0..n-1]: encode 1..15, decode 0..15 */
    dc_command_t commands[DC_MAX_COMMANDS];
} dc_array_command_t;

typedef struct {
    uint8_t actuator_id;
    uint16_t position_f16; /* float16 bits [rad] */
    uint16_t force_f16;
    uint16_t speed_f16;
    uint8_t power_rating_pct; /* 0..127, 127: unknown */
} dc_actuator_status_t;

typedef struct {
    uint32_t uptime_sec;
    uint8_t health;   /* 0..3 DC_HEALTH_* */
    uint8_t mode;     /* 0..7 DC_MODE_* */
    uint8_t sub_mode; /* 0..7 */
    uint16_t vendor_specific_status_code;
} dc_node_status_t;

/** A received, validated transfer: data_type_id says which member of msg is set. */
typedef struct {
    uint16_t data_type_id; /* DC_*_ID */
    uint8_t priority;
    uint8_t source_node_id;
    uint8_t transfer_id;
    union {
        dc_array_command_t array_command;
        dc_actuator_status_t actuator_status;
        dc_node_status_t node_status;
    } msg;
} dc_transfer_t;

/** Reassembly of one data type's multi-frame transfer in progress. */
typedef struct {
    uint32_t can_id;      /* 29-bit id of the transfer's frames */
    uint8_t active;       /* a start-of-transfer frame was taken, the end not yet */
    uint8_t transfer_id;  /* of the transfer in progress */
    uint8_t toggle;       /* the toggle the next frame must carry (0 or DC_TAIL_TOGGLE) */
    uint8_t len;          /* bytes in buf: CRC (2) + payload so far */
    uint8_t buf[DC_RX_BUF_BYTES];
} dc_rx_slot_t;

/** The receiver (caller-owned; dc_rx_init before use): one reassembly per data type. */
typedef struct {
    dc_rx_slot_t slot[3]; /* ArrayCommand, Status, NodeStatus */
} dc_rx_t;

/* ---- CRC ------------------------------------------------------------------------------- */
/** CRC-16-CCITT-FALSE (poly 0x1021, no reflection, no final xor) of data, from crc. */
uint16_t dc_crc16(uint16_t crc, const uint8_t *data, size_t len);
/** The transfer CRC's seed of a data type: dc_crc16(0xFFFF, signature little-endian, 8). */
uint16_t dc_signature_crc(uint64_t signature);

/* ---- serialisation (payload bytes, without the transfer CRC) --------------------------- */
/* Return the payload length (>= 0) or -AUV_E_ARG (NULL), -AUV_E_DC_ARRAY_LENGTH (n not 1..15),
 * -AUV_E_OUT_OF_RANGE (a field wider than its bits: power_rating_pct > 127, health > 3,
 * mode or sub_mode > 7). out has room for the type's longest payload (60 / 8 / 7 bytes). */
int8_t dc_serialize_array_command(const dc_array_command_t *msg, uint8_t out[60]);
int8_t dc_serialize_actuator_status(const dc_actuator_status_t *msg, uint8_t out[8]);
int8_t dc_serialize_node_status(const dc_node_status_t *msg, uint8_t out[7]);

/* Payload bytes -> message: AUV_OK, -AUV_E_DC_PAYLOAD_SHORT / _LONG, -AUV_E_DC_ARRAY_LENGTH
 * (ArrayCommand: more than 60 bytes; a length that is not a multiple of 4 is _SHORT), -AUV_E_ARG.
 * The void bit of Status is ignored (as pydronecan). */
int8_t dc_deserialize_array_command(const uint8_t *payload, size_t len, dc_array_command_t *out);
int8_t dc_deserialize_actuator_status(const uint8_t *payload, size_t len,
                                      dc_actuator_status_t *out);
int8_t dc_deserialize_node_status(const uint8_t *payload, size_t len, dc_node_status_t *out);

/* ---- transfers -> frames --------------------------------------------------------------- */
/* Encode one message transfer into frames[0..count-1]; return the frame count (1..9) or
 * -AUV_E_ARG (NULL, or cap smaller than the count: frames untouched), -AUV_E_OUT_OF_RANGE
 * (priority > 31, source node id not 1..127, transfer id > 31, a field too wide),
 * -AUV_E_DC_ARRAY_LENGTH (ArrayCommand n not 1..15). */
int8_t dc_encode_array_command(const dc_array_command_t *msg, uint8_t priority,
                               uint8_t source_node_id, uint8_t transfer_id, dc_frame_t *frames,
                               size_t cap);
int8_t dc_encode_actuator_status(const dc_actuator_status_t *msg, uint8_t priority,
                                 uint8_t source_node_id, uint8_t transfer_id, dc_frame_t *frames,
                                 size_t cap);
int8_t dc_encode_node_status(const dc_node_status_t *msg, uint8_t priority,
                             uint8_t source_node_id, uint8_t transfer_id, dc_frame_t *frames,
                             size_t cap);
/** Frames of any message transfer of a payload (the CRC seeded with crc_seed when it takes
 * more than one frame): the frame count or -AUV_E_ARG / -AUV_E_OUT_OF_RANGE as above (a data
 * type id > 65535 or a payload longer than DC_RX_BUF_BYTES - 2 is out of range). */
int8_t dc_encode_frames(uint16_t data_type_id, uint16_t crc_seed, const uint8_t *payload,
                        size_t len, uint8_t priority, uint8_t source_node_id,
                        uint8_t transfer_id, dc_frame_t *frames, size_t cap);

/* ---- frames -> transfers --------------------------------------------------------------- */
/** Forget every transfer in progress. */
void dc_rx_init(dc_rx_t *rx);

/*
 * Take one received frame (id, extended flag, data[0..len-1], the tail byte last). Returns
 *   DC_RX_DONE (1)     a transfer completed and was validated: *out written (only then);
 *   DC_RX_PENDING (0)  a frame of a multi-frame transfer taken;
 *   or refuses the frame, in this order of checks:
 *   -AUV_E_ARG                 NULL rx, data (with len > 0) or out
 *   -AUV_E_DC_NOT_EXTENDED     a standard 11-bit frame
 *   -AUV_E_OUT_OF_RANGE        an id wider than 29 bits
 *   -AUV_E_DC_BAD_LENGTH       len 0 (no tail byte) or > 8
 *   -AUV_E_DC_SERVICE_FRAME    a service frame (bit 7)
 *   -AUV_E_DC_ANONYMOUS_FRAME  source node id 0
 *   -AUV_E_DC_UNKNOWN_TYPE     a data type id other than 1010, 1011, 341
 *   then the tail, for the type's transfer in progress (its slot):
 *   -AUV_E_DC_MISSED_START     no start of transfer, and no transfer in progress with this id
 *                              (the slot is left as it is: another key)
 *   -AUV_E_DC_TRANSFER_ID      no start of transfer, the transfer id is not that of the transfer
 *                              in progress with this id (that transfer goes on)
 *   -AUV_E_DC_BAD_TOGGLE       the toggle is not 0 on a first frame, or does not alternate
 *   -AUV_E_DC_BAD_LENGTH       a frame before the end of a multi-frame transfer with len < 8
 *   -AUV_E_DC_ARRAY_LENGTH / -AUV_E_DC_PAYLOAD_LONG  more payload than the type can have
 *   -AUV_E_DC_BAD_CRC          the transfer CRC of a multi-frame transfer
 *   -AUV_E_DC_PAYLOAD_SHORT / _LONG / -AUV_E_DC_ARRAY_LENGTH  the payload of the completed
 *                              transfer (dc_deserialize_*)
 * The other refusals after the type is known drop the type's transfer in progress. A frame with
 * start of transfer and the id and transfer id of the transfer in progress restarts it (as
 * pydronecan's TransferManager, keyed by (id, transfer id)); the first frame of any multi-frame
 * transfer of the type too (one reassembly per type); a single-frame transfer of another key
 * leaves it alone. No timeouts: dc_rx_init forgets a stale transfer.
 */
int8_t dc_rx_frame(dc_rx_t *rx, uint32_t id, int extended, const uint8_t *data, size_t len,
                   dc_transfer_t *out);

#ifdef __cplusplus
}
#endif

#endif /* DRONECAN_CODEC_H */
