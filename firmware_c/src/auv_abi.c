/* Layout of the public structs (offsetof / sizeof of every member) for the ctypes binding:
 * autopilot/ccore.py compares its mirrors with this table at load, tests/test_c_abi.py field by
 * field, for the double and the float build. Host only (not in the Cortex-M4F image). */
#include <stddef.h>

#include "auv_core.h"
#include "servo_codec.h"

#define AUV_ABI_T(T) {#T, "", 0u, sizeof(T)},
#define AUV_ABI_F(T, F) {#T, #F, offsetof(T, F), sizeof(((T *)0)->F)},
#define AUV_ABI_VEHICLE(F) AUV_ABI_F(auv_vehicle, F)

static const auv_abi_entry auv_abi_table[] = {
    AUV_ABI_T(auv_params)
    AUV_ABI_F(auv_params, v)

    AUV_ABI_T(auv_path)
    AUV_ABI_F(auv_path, derivs)
    AUV_ABI_F(auv_path, prm)
    AUV_ABI_F(auv_path, user)

    AUV_ABI_T(auv_vehicle)
    AUV_VEHICLE_FIELDS(AUV_ABI_VEHICLE)

    AUV_ABI_T(auv_path_point)
    AUV_ABI_F(auv_path_point, x_d)
    AUV_ABI_F(auv_path_point, z_d)
    AUV_ABI_F(auv_path_point, v_d)
    AUV_ABI_F(auv_path_point, kappa)
    AUV_ABI_F(auv_path_point, norm_dp)

    AUV_ABI_T(auv_guidance)
    AUV_ABI_F(auv_guidance, x_d)
    AUV_ABI_F(auv_guidance, z_d)
    AUV_ABI_F(auv_guidance, v_d)
    AUV_ABI_F(auv_guidance, kappa)
    AUV_ABI_F(auv_guidance, norm_dp)
    AUV_ABI_F(auv_guidance, U)
    AUV_ABI_F(auv_guidance, alpha)
    AUV_ABI_F(auv_guidance, x_e)
    AUV_ABI_F(auv_guidance, z_e)
    AUV_ABI_F(auv_guidance, v_e)
    AUV_ABI_F(auv_guidance, s_dot)
    AUV_ABI_F(auv_guidance, v_v)
    AUV_ABI_F(auv_guidance, z_e_dot)
    AUV_ABI_F(auv_guidance, v_v_dot)
    AUV_ABI_F(auv_guidance, alpha_dot)
    AUV_ABI_F(auv_guidance, sinc_term)
    AUV_ABI_F(auv_guidance, q_d)
    AUV_ABI_F(auv_guidance, q_e)

    AUV_ABI_T(auv_basis)
    AUV_ABI_F(auv_basis, n_in)
    AUV_ABI_F(auv_basis, n_mf)
    AUV_ABI_F(auv_basis, n_rules)
    AUV_ABI_F(auv_basis, input)
    AUV_ABI_F(auv_basis, centre)
    AUV_ABI_F(auv_basis, sigma)
    AUV_ABI_F(auv_basis, lo)
    AUV_ABI_F(auv_basis, hi)

    AUV_ABI_T(auv_config)
    AUV_ABI_F(auv_config, params)
    AUV_ABI_F(auv_config, path)
    AUV_ABI_F(auv_config, vehicle)
    AUV_ABI_F(auv_config, basis)
    AUV_ABI_F(auv_config, h)
    AUV_ABI_F(auv_config, dc_max)
    AUV_ABI_F(auv_config, disturbance_scale)
    AUV_ABI_F(auv_config, ctrl)
    AUV_ABI_F(auv_config, acc_est)
    AUV_ABI_F(auv_config, sb_dir)
    AUV_ABI_F(auv_config, sb_slope)

    AUV_ABI_T(auv_measurement)
    AUV_ABI_F(auv_measurement, t)
    AUV_ABI_F(auv_measurement, x)
    AUV_ABI_F(auv_measurement, z)
    AUV_ABI_F(auv_measurement, theta)
    AUV_ABI_F(auv_measurement, u)
    AUV_ABI_F(auv_measurement, w)
    AUV_ABI_F(auv_measurement, q)

    AUV_ABI_T(auv_state)
    AUV_ABI_F(auv_state, s)
    AUV_ABI_F(auv_state, E_hat)
    AUV_ABI_F(auv_state, delta_c)
    AUV_ABI_F(auv_state, hist)
    AUV_ABI_F(auv_state, flt)
    AUV_ABI_F(auv_state, has_hist)
    AUV_ABI_F(auv_state, steps)
    AUV_ABI_F(auv_state, rejected)
    AUV_ABI_F(auv_state, nonfinite)
    AUV_ABI_F(auv_state, has_sb)
    AUV_ABI_F(auv_state, sb)
    AUV_ABI_F(auv_state, W)

    AUV_ABI_T(auv_ranges)
    AUV_ABI_F(auv_ranges, mode)
    AUV_ABI_F(auv_ranges, r)
    AUV_ABI_F(auv_ranges, age)

    AUV_ABI_T(auv_sb_state)
    AUV_ABI_F(auv_sb_state, cell_i)
    AUV_ABI_F(auv_sb_state, cell_b)
    AUV_ABI_F(auv_sb_state, cell_n)
    AUV_ABI_F(auv_sb_state, z0)
    AUV_ABI_F(auv_sb_state, z1)
    AUV_ABI_F(auv_sb_state, z_hold)
    AUV_ABI_F(auv_sb_state, t_valid)
    AUV_ABI_F(auv_sb_state, z2)
    AUV_ABI_F(auv_sb_state, pend_b)
    AUV_ABI_F(auv_sb_state, mode)
    AUV_ABI_F(auv_sb_state, accepted)
    AUV_ABI_F(auv_sb_state, rejected)
    AUV_ABI_F(auv_sb_state, pend_n)

    AUV_ABI_T(auv_sb_terms)
    AUV_ABI_F(auv_sb_terms, b_under)
    AUV_ABI_F(auv_sb_terms, alt_hat)
    AUV_ABI_F(auv_sb_terms, alt_min)
    AUV_ABI_F(auv_sb_terms, b_ahead)
    AUV_ABI_F(auv_sb_terms, rise)
    AUV_ABI_F(auv_sb_terms, z_t)
    AUV_ABI_F(auv_sb_terms, z2)
    AUV_ABI_F(auv_sb_terms, z2_cmd)
    AUV_ABI_F(auv_sb_terms, t_valid)
    AUV_ABI_F(auv_sb_terms, accepted)
    AUV_ABI_F(auv_sb_terms, rejected)

    AUV_ABI_T(auv_diag)
    AUV_ABI_F(auv_diag, g)
    AUV_ABI_F(auv_diag, A)
    AUV_ABI_F(auv_diag, delta_0)
    AUV_ABI_F(auv_diag, delta_1A)
    AUV_ABI_F(auv_diag, E_sgn)
    AUV_ABI_F(auv_diag, comp)
    AUV_ABI_F(auv_diag, delta_ca)
    AUV_ABI_F(auv_diag, saturated)
    AUV_ABI_F(auv_diag, E_hat)
    AUV_ABI_F(auv_diag, w_norm)
    AUV_ABI_F(auv_diag, has_sb)
    AUV_ABI_F(auv_diag, sb)

    AUV_ABI_T(auv_output)
    AUV_ABI_F(auv_output, delta_c)
    AUV_ABI_F(auv_output, status)
    AUV_ABI_F(auv_output, diag)

    AUV_ABI_T(servo_cmd_t)
    AUV_ABI_F(servo_cmd_t, angle_cdeg)
    AUV_ABI_F(servo_cmd_t, enable)
    AUV_ABI_F(servo_cmd_t, lockstep)
    AUV_ABI_F(servo_cmd_t, counter)
    AUV_ABI_F(servo_cmd_t, step)

    AUV_ABI_T(servo_status_t)
    AUV_ABI_F(servo_status_t, meas_cdeg)
    AUV_ABI_F(servo_status_t, tracked_cdeg)
    AUV_ABI_F(servo_status_t, state)
    AUV_ABI_F(servo_status_t, faults)
    AUV_ABI_F(servo_status_t, counter)
    AUV_ABI_F(servo_status_t, step_lsb)

    AUV_ABI_T(servo_heartbeat_t)
    AUV_ABI_F(servo_heartbeat_t, uptime_s)
    AUV_ABI_F(servo_heartbeat_t, current_raw)
    AUV_ABI_F(servo_heartbeat_t, temperature_c)
    AUV_ABI_F(servo_heartbeat_t, voltage_raw)
    AUV_ABI_F(servo_heartbeat_t, fw_version)
    AUV_ABI_F(servo_heartbeat_t, counter)

    AUV_ABI_T(servo_counter_t)
    AUV_ABI_F(servo_counter_t, valid)
    AUV_ABI_F(servo_counter_t, last)
    AUV_ABI_F(servo_counter_t, stale_run)
    AUV_ABI_F(servo_counter_t, lost)
};

const auv_abi_entry *auv_abi_layout(size_t *n)
{
    if (n != NULL) {
        *n = sizeof auv_abi_table / sizeof auv_abi_table[0];
    }
    return auv_abi_table;
}
