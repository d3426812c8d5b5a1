/*
 * servo_units.h - physical units <-> the raw units of the fin-servo protocol (servo_codec.h),
 * outside the codec, in the core's real type auv_real (float on the Cortex-M4F, so no
 * soft-double there; double on the host).
 *
 * To raw: a non-finite value gives -AUV_E_NONFINITE, a value outside the DBC range of the signal
 * (checked on the physical value, as the Python codec does) -AUV_E_OUT_OF_RANGE; otherwise the
 * value divided by the signal's resolution, rounded to the nearest integer, ties to even
 * (nearbyint in the default rounding mode: cantools' round()), and AUV_OK. *raw is untouched on
 * error. In the double build the result is the raw value the Python codec (cantools) encodes,
 * bit for bit; in the float build it can differ by one LSB for values within float32 rounding
 * of a rounding boundary.
 *
 * From raw: raw / (LSBs per unit), the correctly rounded quotient: the double build gives the
 * value the Python decoder returns (round(raw * scale, digits)).
 */
#ifndef SERVO_UNITS_H
#define SERVO_UNITS_H

#include <stdint.h>

#include "auv_core.h"
#include "servo_codec.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Angle [deg] -> [0.01 deg], range [-180, 180] deg (CMD_ANGLE, MEAS_ANGLE, TRACKED_CMD). */
int8_t servo_units_angle_to_raw(auv_real deg, int16_t *raw);
/** math.degrees(rad) [deg] -> [0.01 deg] (the fin command delta_c of the core). */
int8_t servo_units_rad_to_raw(auv_real rad, int16_t *raw);
/** [0.01 deg] -> deg. */
auv_real servo_units_angle_from_raw(int16_t raw);
/** [0.01 deg] -> math.radians(deg) [rad] (the measured fin angle, as servo_link.py does). */
auv_real servo_units_rad_from_raw(int16_t raw);
/** Current [A] -> [0.05 A], range [0, 12.75] A (CURRENT). */
int8_t servo_units_current_to_raw(auv_real amps, uint8_t *raw);
/** [0.05 A] -> A. */
auv_real servo_units_current_from_raw(uint8_t raw);
/** Supply voltage [V] -> [0.1 V], range [0, 25.5] V (SUPPLY_VOLTAGE). */
int8_t servo_units_voltage_to_raw(auv_real volts, uint8_t *raw);
/** [0.1 V] -> V. */
auv_real servo_units_voltage_from_raw(uint8_t raw);

#ifdef __cplusplus
}
#endif

#endif /* SERVO_UNITS_H */
