/*
 * float <-> IEEE 754 binary16 bits for the DroneCAN codec (dronecan_codec.h carries float16
 * values as raw uint16_t bits and has no floating point). libuavcan's conversions, bit for bit
 * pydronecan's dronecan.transport.f16_from_f32 / f32_from_f16 (which apply them to the value
 * rounded to float32): NaN -> 0x7FFF (with its sign), +-inf -> 0x7C00 / 0xFC00, a finite value
 * beyond the binary16 range -> +-inf, subnormals, -0 -> 0x8000.
 */
#ifndef DRONECAN_F16_H
#define DRONECAN_F16_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define DC_F16_MAX 65504.0f /* the largest finite binary16 */

/** pydronecan's f16_from_f32 (libuavcan's float16 conversion). */
uint16_t dc_f16_from_f32(float value);

/** What pydronecan writes for a float16 field set to value (a saturated DSDL field: the value
 * clamped to [-65504, 65504] first, NaN kept, then f16_from_f32): +-inf and overflow give
 * +-65504 (0x7BFF / 0xFBFF), NaN 0x7FFF. */
uint16_t dc_f16_from_f32_saturated(float value);

/** pydronecan's f32_from_f16 (libuavcan's): the float a float16 field decodes to. */
float dc_f32_from_f16(uint16_t bits);

#ifdef __cplusplus
}
#endif

#endif /* DRONECAN_F16_H */
