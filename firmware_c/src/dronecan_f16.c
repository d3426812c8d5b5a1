/* float <-> float16 bits for the DroneCAN codec: see include/dronecan_f16.h. libuavcan's
 * algorithms (uavcan/marshal/float_spec.cpp), which pydronecan translated; float arithmetic
 * only (one float multiplication each), so the single-precision FPU does it all. */
#include <string.h>

#include "dronecan_f16.h"

static uint32_t bits_of(float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    return u;
}

static float float_of(uint32_t u)
{
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

uint16_t dc_f16_from_f32(float value)
{
    const uint32_t f32infty = 255u << 23;
    const uint32_t f16infty = 31u << 23;
    const float magic = float_of(15u << 23); /* 2^-112 */
    const uint32_t sign_mask = 0x80000000u;
    const uint32_t round_mask = ~0xFFFu;
    uint32_t in = bits_of(value);
    const uint32_t sign = in & sign_mask;
    uint16_t out;
    in ^= sign;
    if (in >= f32infty) { /* Inf or NaN (all exponent bits set) */
        out = (uint16_t)(in > f32infty ? 0x7FFFu : 0x7C00u);
    } else {
        in &= round_mask;
        in = bits_of(float_of(in) * magic);
        in -= round_mask; /* + 0x1000 modulo 2^32 */
        if (in > f16infty) {
            in = f16infty; /* clamp to signed infinity if overflowed */
        }
        out = (uint16_t)((in >> 13) & 0xFFFFu);
    }
    return (uint16_t)(out | (uint16_t)(sign >> 16));
}

uint16_t dc_f16_from_f32_saturated(float value)
{
    if (value > DC_F16_MAX) {
        value = DC_F16_MAX;
    } else if (value < -DC_F16_MAX) {
        value = -DC_F16_MAX;
    }
    return dc_f16_from_f32(value);
}

float dc_f32_from_f16(uint16_t bits)
{
    const float magic = float_of((254u - 15u) << 23); /* 2^112 */
    const float was_infnan = float_of((127u + 16u) << 23);
    uint32_t u = (uint32_t)(bits & 0x7FFFu) << 13; /* exponent / mantissa bits */
    float f = float_of(u) * magic;                   /* exponent adjust */
    u = bits_of(f);
    if (f >= was_infnan) {
        u |= 255u << 23; /* make sure Inf / NaN survive */
    }
    u |= (uint32_t)(bits & 0x8000u) << 16; /* sign bit */
    return float_of(u);
}
