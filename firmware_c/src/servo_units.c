/* Physical <-> raw units of the fin-servo protocol (servo_units.h), in auv_real. */
#include "servo_units.h"

#include "auv_internal.h"

/* v / res to the nearest integer, ties to even, after the finiteness and DBC range checks. */
static int8_t to_raw(auv_real v, auv_real res, auv_real lo, auv_real hi, long *raw)
{
    if (!auv_isfinite(v)) {
        return -AUV_E_NONFINITE;
    }
    if (v < lo || v > hi) {
        return -AUV_E_OUT_OF_RANGE;
    }
    *raw = (long)R_NEARBYINT(v / res);
    return AUV_OK;
}

int8_t servo_units_angle_to_raw(auv_real deg, int16_t *raw)
{
    long r = 0;
    int8_t e;
    if (raw == NULL) {
        return -AUV_E_ARG;
    }
    e = to_raw(deg, AUV_R(0.01), AUV_R(-180.0), AUV_R(180.0), &r);
    if (e == AUV_OK) {
        *raw = (int16_t)r; /* |r| <= 18000 */
    }
    return e;
}

int8_t servo_units_rad_to_raw(auv_real rad, int16_t *raw)
{
    /* math.degrees: x * (180 / pi) */
    return servo_units_angle_to_raw(rad * (AUV_R(180.0) / AUV_PI), raw);
}

auv_real servo_units_angle_from_raw(int16_t raw)
{
    return (auv_real)raw / (auv_real)SERVO_CDEG_PER_DEG;
}

auv_real servo_units_rad_from_raw(int16_t raw)
{
    /* math.radians: x * (pi / 180) */
    return servo_units_angle_from_raw(raw) * (AUV_PI / AUV_R(180.0));
}

int8_t servo_units_current_to_raw(auv_real amps, uint8_t *raw)
{
    long r = 0;
    int8_t e;
    if (raw == NULL) {
        return -AUV_E_ARG;
    }
    e = to_raw(amps, AUV_R(0.05), AUV_R(0.0), AUV_R(12.75), &r);
    if (e == AUV_OK) {
        *raw = (uint8_t)r; /* 0..255 */
    }
    return e;
}

auv_real servo_units_current_from_raw(uint8_t raw)
{
    return (auv_real)raw / (auv_real)SERVO_CURRENT_LSB_PER_A;
}

int8_t servo_units_voltage_to_raw(auv_real volts, uint8_t *raw)
{
    long r = 0;
    int8_t e;
    if (raw == NULL) {
        return -AUV_E_ARG;
    }
    e = to_raw(volts, AUV_R(0.1), AUV_R(0.0), AUV_R(25.5), &r);
    if (e == AUV_OK) {
        *raw = (uint8_t)r; /* 0..255 */
    }
    return e;
}

auv_real servo_units_voltage_from_raw(uint8_t raw)
{
    return (auv_real)raw / (auv_real)SERVO_VOLTAGE_LSB_PER_V;
}
