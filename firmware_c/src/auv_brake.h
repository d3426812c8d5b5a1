/* The braking-curve reference (13') of guidance.py (brake_reference), beyond the paper: a
 * reference flight-path angle that respects the fin's authority (issue 27 item 1,
 * docs/fin-command.md). Defined in auv_guidance.c; the core (auv_core.c) calls
 * auv_guidance_eval_brk. */
#ifndef AUV_BRAKE_H
#define AUV_BRAKE_H

#include "auv_core.h"

/** brake_reference(): the reference closing rate r = z_e / k inside |z_e| <= a k^2,
 *  sign(z_e) sqrt(2 a (|z_e| - a k^2 / 2)) outside, capped at U sin(v_max_deg); *v_v = asin(r / U)
 *  [rad] (as atan2(rho, sqrt(1 - rho^2))) and *v_v_dot [rad/s] its exact time derivative through
 *  z_e_dot [m/s] and U_dot [m/s^2]. a [m/s^2] > 0, v_max_deg [deg] in (0, 90), k [s] > 0; U [m/s]
 *  is floored at AUV_BRK_U_EPS. Finite for finite inputs; never fails. */
void auv_guidance_brake(auv_real z_e, auv_real z_e_dot, auv_real U, auv_real U_dot, auv_real a,
                        auv_real v_max_deg, auv_real k, auv_real *v_v, auv_real *v_v_dot);

/** auv_guidance_eval with the braking-curve reference: brk_a > 0 and the capture's weight cap
 *  >= 1 replace the LOS angle (13) and its derivative by auv_guidance_brake(.., brk_a,
 *  brk_vmax_deg, brk_k, ..); 0 < cap < 1 blends them, cap x (13') + (1 - cap) x (13); brk_a = 0
 *  or cap <= 0 is auv_guidance_eval exactly. */
void auv_guidance_eval_brk(const auv_path *path, auv_real s, auv_real x, auv_real z,
                           auv_real theta, auv_real u, auv_real w, auv_real q, auv_real u_dot,
                           auv_real w_dot, auv_real k1, auv_real k2, auv_real k_los,
                           auv_real u_min, auv_real brk_a, auv_real brk_vmax_deg,
                           auv_real brk_k, auv_real cap, auv_guidance *g);

#endif
