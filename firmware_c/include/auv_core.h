/*
 * auv_core.h - C99 reference of the AUV bottom-following autopilot core.
 *
 * A statement-by-statement mirror of the Python reference (autopilot/core.py, guidance.py,
 * fuzzy.py, path.py, vehicle.py, params.py): line-of-sight guidance (5)-(13), the fuzzy basis
 * of Lemma 1, the three fin controllers (backstepping (9), unsaturated (21)-(22), saturated
 * (30)-(34)) with their adaptive laws, the vehicle model f_w, f_q, g_q of (3) and the
 * disturbance (39) of Yu, Xiang, Wilson, Zhang; and the terms beyond the paper, each off at its
 * default: robustness (ROB_SGN_BL, ROB_PROJ_W, ROB_PROJ_E, ROB_LEAK), input filters (FLT_*_S),
 * gain schedule of k2 (11) and k3 (18) (GS_ZE_M, GS_K_FRAC), anti-windup of the adaptive laws
 * while (30) clips (ROB_AW) and the prior of w1 (ADAP_W1_PRIOR).
 *
 * Contract
 * --------
 * - Plain C99 + libm. No heap, no static mutable state, no OS calls: every object is owned by the
 *   caller (auv_config: constant during a run; auv_state: carried between steps; auv_output:
 *   written by each step). Functions are re-entrant; distinct states may be stepped from
 *   distinct threads.
 * - Units: SI throughout, angles in rad (z positive down, as in the paper), except the
 *   parameter FIN_DC_MAX_DEG which is in degrees as in the parameter table.
 * - Real type: auv_real is double, or float when built with -DAUV_REAL_FLOAT (the f-suffixed
 *   libm functions are then used). The double build reproduces the Python core to the last bit
 *   except for the fuzzy dot products w_i^T xi (numpy/BLAS sums in another order).
 * - Fixed sizes: at most AUV_MAX_RULES (256) fuzzy rules, AUV_MAX_MF membership functions per
 *   input, 6 candidate fuzzy inputs. sizeof(auv_state) is fixed at compile time.
 * - Shared with Python: the status and error codes, the fixed sizes, the numerical guards, the
 *   defaults of the path (40) and the vehicle field order come from autopilot/data/shared.toml
 *   through the generated auv_shared_gen.h (the parameter table: params.toml, auv_params_gen.h).
 * - Failure reporting, one convention for the whole library (libcanard's): a function that can
 *   fail returns int8_t, >= 0 on success and -AUV_E_<NAME> on failure; the positive codes
 *   AUV_E_* are listed in auv_shared_gen.h and are unique across auv_core and servo_codec.
 *     * configuration (auv_params_*, auv_config_init, auv_vehicle_check, auv_basis_init):
 *       0 or -AUV_E_*; the object written is left unchanged on error (auv_params_set) or must
 *       not be used (auv_config_init);
 *     * a control step never fails hard: auv_step returns a status >= 0 (AUV_STATUS_*), and the
 *       command in out->delta_c is always finite provided the state was (it is the previous
 *       command when the step is refused); only invalid arguments (NULL, a bad dt) give
 *       -AUV_E_ARG, with nothing touched. See auv_step.
 */
#ifndef AUV_CORE_H
#define AUV_CORE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ---- real type ------------------------------------------------------------------------- */
#ifdef AUV_REAL_FLOAT
typedef float auv_real;
/** A literal of type auv_real (the argument must contain '.' or an exponent). */
#define AUV_R(x) x##f
#define AUV_REAL_IS_FLOAT 1
#else
typedef double auv_real;
#define AUV_R(x) x
#define AUV_REAL_IS_FLOAT 0
#endif

/* Generated: the parameter table (params.toml) and the shared constants (shared.toml): status
 * and error codes AUV_STATUS_* / AUV_E_*, AUV_MAX_RULES (a firmware build may lower it with
 * -DAUV_MAX_RULES=N: the Cortex-M4F build uses 64 >= the default 27 rules; a configuration
 * with more rules is then refused with -AUV_E_TOO_MANY_RULES), AUV_N_FUZZY_INPUTS,
 * AUV_HIST_LEN, AUV_N_W, AUV_CLIP_SIGMAS, AUV_PATH_EPS, AUV_PATH_SINUSOID_*,
 * AUV_VEHICLE_FIELDS. */
#include "auv_params_gen.h"
#include "auv_shared_gen.h"

/* ---- fixed sizes ------------------------------------------------------------------------ */
/** Maximum membership functions per input (the upper bound of FZ_N_MF in the table). */
#define AUV_MAX_MF AUV_PARAM_FZ_N_MF_MAX

/* ---- parameters ------------------------------------------------------------------------- */
/** A set of parameter values, indexed by enum auv_param_id (table order of params.toml).
 *  Integer parameters are stored as integral reals, as in Python. */
typedef struct {
    auv_real v[AUV_N_PARAMS];
} auv_params;

/** One row of the parameter table (generated from params.toml), as auv_param_def_get gives
 *  it. The units are not in the library (nothing reads them at run time): they are in
 *  params.toml and in the AUV_PARAM_TABLE rows and enum comments of auv_params_gen.h. */
typedef struct {
    const char *name;  /**< upper case, at most 16 characters (in the library's name table) */
    auv_real def, min, max; /**< default, inclusive bounds */
    uint8_t is_int;    /**< 1 for "int" parameters */
    uint8_t reset;     /**< structural: changing it re-initialises the estimates */
} auv_param_def;

/** The table row of parameter idx into *d: 0, -AUV_E_UNKNOWN_PARAM when idx is out of range,
 *  -AUV_E_ARG for a NULL d (*d untouched on error). The table is stored packed (columns; the
 *  names one string with 16-bit offsets): a row is assembled here, not pointed to. */
int8_t auv_param_def_get(int idx, auv_param_def *d);
/** The name of parameter idx (upper case), NULL when idx is out of range. */
const char *auv_param_name(int idx);
/** Index (>= 0) of a parameter by name (ASCII case-insensitive), -AUV_E_UNKNOWN_PARAM when
 *  unknown. */
int auv_param_index(const char *name);
/** ParamDef.check: value converted to the row's type in *out (may be NULL). 0, or
 *  -AUV_E_UNKNOWN_PARAM, -AUV_E_NONFINITE, -AUV_E_NOT_INTEGER or -AUV_E_OUT_OF_RANGE, checked
 *  in that order; *out untouched on error. */
int8_t auv_param_check(int idx, auv_real value, auv_real *out);
/** All defaults. */
void auv_params_default(auv_params *p);
/** Params.replace(name=value) for one value: check, then the structural (rule count) check of
 *  the resulting set (-AUV_E_TOO_MANY_RULES); p unchanged on error. -AUV_E_ARG for NULL. */
int8_t auv_params_set(auv_params *p, int idx, auv_real value);
/** Check a whole set (every value as auv_param_check, then the structure) as Params(...) does:
 *  0 or -AUV_E_*. On error the offending index goes to *bad_idx (may be NULL; -1 for a
 *  structural error). */
int8_t auv_params_validate(const auv_params *p, int *bad_idx);
/** Number of rules FZ_N_MF ** popcount(FZ_IN_MASK) of a set (values assumed in bounds). */
long auv_params_n_rules(const auv_params *p);

/* ---- vehicle model (3), (39) ------------------------------------------------------------ */
/** Coefficients of (3) in SI units, names of Table I (autopilot.vehicle.Vehicle), in the order
 *  of shared.toml [vehicle] (AUV_VEHICLE_FIELDS): m, W, B, I_yy, x_G, z_G, M_qdot, M_wdot,
 *  M_ww, M_qq, M_uq, M_uw, M_uudelta, Z_wdot, Z_ww, Z_qq, Z_uw, Z_uq, fin_max_rad, lambda_s,
 *  u0, a_w, a_q, d_amp, d_omega. */
typedef struct {
#define AUV_VEHICLE_MEMBER(F) auv_real F;
    AUV_VEHICLE_FIELDS(AUV_VEHICLE_MEMBER)
#undef AUV_VEHICLE_MEMBER
} auv_vehicle;

/** The REMUS 100 of Table I (generated from remus100.toml). */
void auv_vehicle_default(auv_vehicle *v);
/** Vehicle.__post_init__: 0 or -AUV_E_VEHICLE (non-finite coefficient, m - Z_wdot <= 0,
 *  I_yy - M_qdot <= 0, fin_max <= 0, lambda_s < 0, u0 <= 0, g_q(u0) >= 0); -AUV_E_ARG for
 *  NULL. */
int8_t auv_vehicle_check(const auv_vehicle *v);
/** d(t) of (39) [-]. */
auv_real auv_vehicle_d(const auv_vehicle *v, auv_real t);
/** f_w of (3) [m/s^2]; dist = tau_Ew / (m - Z_wdot) [m/s^2]. */
auv_real auv_vehicle_f_w(const auv_vehicle *v, auv_real u, auv_real w, auv_real q,
                         auv_real theta, auv_real dist);
/** f_q of (3) [rad/s^2]; dist = tau_Eq / (I_yy - M_qdot) [rad/s^2]. */
auv_real auv_vehicle_f_q(const auv_vehicle *v, auv_real u, auv_real w, auv_real q,
                         auv_real theta, auv_real dist);
/** g_q = M_uudelta u^2 / (I_yy - M_qdot) [1/s^2] (negative). */
auv_real auv_vehicle_g_q(const auv_vehicle *v, auv_real u);
/** (39) divided by the inertias, scaled: heave [m/s^2] and pitch [rad/s^2] accelerations. */
void auv_vehicle_disturbance(const auv_vehicle *v, auv_real t, auv_real scale,
                             auv_real *dist_w, auv_real *dist_q);

/* ---- paths ------------------------------------------------------------------------------ */
#define AUV_PATH_NPRM 4
struct auv_path;
/** d = (x_d, z_d, x_d', z_d', x_d'', z_d'') at s [m, m/unit s, m/unit s^2]. */
typedef void (*auv_path_derivs_fn)(const struct auv_path *path, auv_real s, auv_real d[6]);
/** A path p_d(s): a derivs function, parameters of the built-in paths, a user context. */
typedef struct auv_path {
    auv_path_derivs_fn derivs;
    auv_real prm[AUV_PATH_NPRM];
    const void *user;
} auv_path;

/** The paper's path (40): x_d = a s, z_d = z0 + b sin(omega s). */
void auv_path_sinusoid(auv_path *p, auv_real a, auv_real z0, auv_real b, auv_real omega);
/** (40) with the paper's values a = 1.5, z0 = 20, b = 1.5, omega = 0.1 (SinusoidPath(); both
 *  from shared.toml [path.sinusoid], AUV_PATH_SINUSOID_*). */
void auv_path_sinusoid_default(auv_path *p);
/** Straight line through (x0, z0), direction (cos gamma, -sin gamma); gamma > 0 climbs. */
void auv_path_straight(auv_path *p, auv_real x0, auv_real z0, auv_real gamma);
/** The online path of bottom following around the virtual target s0 (autopilot.seabed.
 *  LocalPath): x_d = s, z_d = z0 + z1 d + z2 d^2 / 2, d = s - s0; prm = (s0, z0, z1, z2). */
void auv_path_local(auv_path *p, auv_real s0, auv_real z0, auv_real z1, auv_real z2);

/** path.PathPoint: point [m], tangent angle (5) [rad], curvature (6) [1/m], |p_d'|. */
typedef struct {
    auv_real x_d, z_d, v_d, kappa, norm_dp;
} auv_path_point;
/** path_frame: (5), (6) and |p_d'| (floored at AUV_PATH_EPS) at s. */
void auv_path_frame(const auv_path *path, auv_real s, auv_path_point *pp);

/* ---- guidance (7)-(13) ------------------------------------------------------------------ */
/** autopilot.guidance.Guidance, same fields in the same order (SI, rad). */
typedef struct {
    auv_real x_d, z_d, v_d, kappa, norm_dp, U, alpha, x_e, z_e, v_e, s_dot, v_v, z_e_dot,
        v_v_dot, alpha_dot, sinc_term, q_d, q_e;
} auv_guidance;

/** Wrap an angle to [-pi, pi) [rad] (Python's float % semantics). */
auv_real auv_wrap_pi(auv_real a);
/** sin(x)/x, 1 - x^2/6 below |x| < 1e-4. */
auv_real auv_sinc(auv_real x);
/** sqrt(x^2 + y^2) as CPython's math.hypot (double build: the same bits; float: hypotf). */
auv_real auv_hypot(auv_real x, auv_real y);
/** guidance(): (5)-(13) for the vehicle state and path parameter s; never fails (non-finite
 *  results propagate). u_dot, w_dot [m/s^2] feed alpha_dot and U_dot; U floored at u_min. */
void auv_guidance_eval(const auv_path *path, auv_real s, auv_real x, auv_real z,
                       auv_real theta, auv_real u, auv_real w, auv_real q, auv_real u_dot,
                       auv_real w_dot, auv_real k1, auv_real k2, auv_real k_los,
                       auv_real u_min, auv_guidance *g);

/* ---- fuzzy basis (Lemma 1) -------------------------------------------------------------- */
/** Normalised Gaussian grid basis (autopilot.fuzzy.FuzzyBasis). */
typedef struct {
    int n_in;                            /**< selected inputs (popcount of the mask) */
    int n_mf;                            /**< membership functions per input */
    int n_rules;                         /**< n_mf ** n_in <= AUV_MAX_RULES */
    int input[AUV_N_FUZZY_INPUTS];       /**< candidate index of each selected input */
    auv_real centre[AUV_N_FUZZY_INPUTS][AUV_MAX_MF];
    auv_real sigma[AUV_N_FUZZY_INPUTS];
    auv_real lo[AUV_N_FUZZY_INPUTS], hi[AUV_N_FUZZY_INPUTS]; /**< clip bounds */
} auv_basis;

/** Build the basis: 0, or -AUV_E_BASIS on mask outside [1, 63], n_mf outside [1, AUV_MAX_MF], a
 *  non-positive or non-finite range; -AUV_E_TOO_MANY_RULES above AUV_MAX_RULES; -AUV_E_ARG for
 *  NULL. */
int8_t auv_basis_init(auv_basis *b, int mask, int n_mf, const auv_real ranges[6]);
/** Normalised memberships (sum 1) of selected input k (0 <= k < n_in) at x. */
void auv_basis_memberships(const auv_basis *b, int k, auv_real x, auv_real m[AUV_MAX_MF]);
/** xi for the 6 candidate signals, n_rules values (kron, first input slowest). */
void auv_basis_eval(const auv_basis *b, const auv_real signals[6], auv_real xi[AUV_MAX_RULES]);

/* ---- the core --------------------------------------------------------------------------- */
/** Everything constant during a run (autopilot.core.CoreConfig). Build with auv_config_init. */
typedef struct {
    auv_params params;
    auv_path path;
    auv_vehicle vehicle;
    auv_basis basis;
    auv_real h;                 /**< s, control period 1 / CTRL_RATE_HZ */
    auv_real dc_max;            /**< rad, radians(FIN_DC_MAX_DEG) */
    auv_real disturbance_scale; /**< scale of (39) in the backstepping model */
    int ctrl;                   /**< CTRL_TYPE: 0 backstepping, 1 unsaturated, 2 saturated */
    int acc_est;                /**< GUID_ACC_EST */
    auv_real sb_dir[AUV_SB_N_BEAMS][2]; /**< per beam (sin(tilt) cos(azimuth), cos(tilt)) of
                                             SB_DVL_TILT_DEG (autopilot.seabed.beam_dirs) */
    auv_real sb_slope;          /**< the path's climb bound (autopilot.trim: the vehicle's) */
    auv_real sb_desc;           /**< the path's descent bound (autopilot.trim: the vehicle's) */
    auv_real sb_fwd_dir[2];     /**< the forward sonar's lower beam edge (forward, down):
                                     cos, sin of SB_FWD_HALF_DEG (params.Derived.sb_fwd_dir) */
    auv_real w0_prior;          /**< rad, the model's level trim fin (autopilot.trim.level_fin):
                                     w0's start with ADAP_W0_PRIOR = 1 */
    auv_real cap_bnd_rad;       /**< rad, the capture's band on |v_e| (GUID_CAP_BND_DEG;
                                     params.Derived.cap_bnd_rad) */
} auv_config;

/** Navigation data at one control instant (autopilot.core.Measurement). */
typedef struct {
    auv_real t;     /**< s */
    auv_real x, z;  /**< m, earth frame, z down */
    auv_real theta; /**< rad */
    auv_real u, w;  /**< m/s, body */
    auv_real q;     /**< rad/s */
} auv_measurement;

/** Number of input filters: z, theta, w, q (CoreState.flt). */
#define AUV_N_FLT 5

/* ---- bottom following (autopilot.seabed; beyond the paper) ------------------------------ */
/** The seabed inputs of one step (autopilot.seabed.RangeInput): the supervisor's
 *  bottom-following mode (auv_bf_mode; another value climbs like CLIMB) and, per beam (0 the
 *  altimeter, 1-4 the DVL's beams fore, starboard, aft, port), the range of a reading
 *  delivered at this step r [m] (NaN: no reading of the beam at this step; <= 0: the sensor
 *  reported no return) and its age [s] (control time - measurement time); and the forward
 *  sonar's reading fwd_r [m] (first return along body x; NaN none at this step, <= 0 no
 *  return) and its age fwd_age [s]. */
typedef struct {
    int32_t mode;
    auv_real r[AUV_SB_N_BEAMS];
    auv_real age[AUV_SB_N_BEAMS];
    auv_real fwd_r;
    auv_real fwd_age;
} auv_ranges;

/** The seabed estimator's grid and the path generator's state (autopilot.seabed.SeabedState,
 *  the same fields; reals first). Counters wrap modulo 2^32. */
typedef struct {
    auv_real cell_i[AUV_SB_N_CELLS]; /**< absolute cell index floor(x / SB_CELL_M) held */
    auv_real cell_b[AUV_SB_N_CELLS]; /**< m, bottom depth estimate of the cell */
    auv_real cell_n[AUV_SB_N_CELLS]; /**< readings averaged (0: empty), at most SB_FORGET_N */
    auv_real z0;      /**< m, the path's depth z_d at the core's s */
    auv_real z1;      /**< the path's slope dz_d/ds at s */
    auv_real z_hold;  /**< m, the depth HOLD holds (set when HOLD begins) */
    auv_real t_valid; /**< s, measurement time of the newest accepted reading (valid when
                           accepted > 0) */
    auv_real z2;      /**< 1/m, the path's z_d'' at s: the generator's command low-passed along
                           s (SB_CURV_TAU_M) */
    auv_real zt;      /**< m, the generator's target of the last step (TRACK: low-passed along
                           s, SB_TGT_TAU_M) */
    auv_real zt_s;    /**< m, the virtual target's s at that step */
    auv_real pend_b[AUV_SB_N_BEAMS]; /**< m, bottom depth of the last reading of the beam's
                                          run of gated readings */
    auv_real fwd_x;  /**< m, the forward sonar's obstacle: x of the newest accepted return
                          (NaN: none) */
    auv_real fwd_b;  /**< m, its depth (on the beam's lower edge) */
    auv_real fwd_px; /**< m, x of the last reading of the run of unconfirmed returns */
    auv_real fwd_pb; /**< m, its depth */
    int32_t mode;                    /**< the mode of the last step (auv_bf_mode) */
    uint32_t accepted;               /**< readings accepted */
    uint32_t rejected[AUV_SB_N_REJECT]; /**< readings rejected, per reason (auv_sb_reject) */
    uint32_t pend_n[AUV_SB_N_BEAMS]; /**< gated readings of the beam's run that agree with its
                                          first (any other outcome of the beam ends the run) */
    uint32_t fwd_pn; /**< returns in the forward run, each agreeing with the one before */
    uint32_t fwd_nr; /**< consecutive forward readings without a return */
} auv_sb_state;

/** The estimator's and generator's terms at one step (autopilot.seabed.SeabedTerms). */
typedef struct {
    auv_real b_under; /**< m, estimated bottom depth under the vehicle (NaN: no estimate) */
    auv_real alt_hat; /**< m, estimated altitude b_under - z (NaN: no estimate) */
    auv_real alt_min; /**< m, the smallest estimated altitude from under the vehicle to
                           SB_LOOK_M ahead (the nearest estimate behind x + SB_LOOK_M; NaN:
                           no estimate under the vehicle) */
    auv_real b_ahead; /**< m, estimated bottom at s + SB_LOOK_M (NaN: none) */
    auv_real rise;    /**< terrain rise ahead -(b(x + L) - b(x)) / L; 0: unknown */
    auv_real z_t;     /**< m, the generator's target */
    auv_real z2;      /**< 1/m, the path's z_d'' at this step (auv_sb_state.z2) */
    auv_real z2_cmd;  /**< 1/m, the generator's command (limited to +-SB_CURV) z2 follows */
    auv_real t_valid; /**< s, measurement time of the newest accepted reading (NaN: none yet) */
    uint32_t accepted;
    uint32_t rejected[AUV_SB_N_REJECT];
    auv_real z_env;   /**< m, the forward obstacle's bound on the path's depth at s (NaN: none) */
} auv_sb_terms;

/** State carried between steps (autopilot.core.CoreState). Counters wrap modulo 2^32. */
typedef struct {
    auv_real s;      /**< path parameter of the virtual target */
    auv_real E_hat;  /**< estimate of the approximation-error bound */
    auv_real delta_c;/**< rad, last command sent */
    auv_real cap;    /**< the capture's weight (GUID_BRK_A > 0, fuzzy laws): 1 capturing, 0
                          tracking (core.CoreState.cap) */
    auv_real hist[AUV_HIST_LEN]; /**< (u, w, q, q earlier, q_d, f_q, n_past) of the last step
                                      (w, q filtered) */
    auv_real flt[AUV_N_FLT]; /**< input filter outputs (z [m], theta [rad], w [m/s], q [rad/s], x [m])
                                  of the last accepted step */
    uint32_t has_hist;  /**< 0 before the first accepted step: hist and flt unset (Python:
                             hist == () and flt == (); core.step sets both on every accepted
                             step and initial_state clears both, so one flag serves both) */
    uint32_t steps;     /**< accepted measurements */
    uint32_t rejected;  /**< measurements rejected as non-finite */
    uint32_t nonfinite; /**< updates refused as non-finite */
    uint32_t has_sb;    /**< 0 before the first accepted step with SB_ENABLE = 1: sb unset
                             (Python: sb == ()); the step then starts the grid empty, the
                             virtual target at the vehicle's x and the path level at its depth */
    auv_sb_state sb;    /**< the seabed estimator and online path (SB_ENABLE = 1) */
    auv_real W[AUV_N_W][AUV_MAX_RULES]; /**< rows w0, w1, w2; the first n_rules are used */
} auv_state;

/** Every term of the law at one step (autopilot.core.Diagnostics, without W). */
typedef struct {
    auv_guidance g;
    auv_real A;        /**< -k3 q_e - v_e + v_v (18) */
    auv_real delta_0;  /**< w0^T xi (21) / model delta_0 for backstepping */
    auv_real delta_1A; /**< (w1^T xi) A / A / g_q for backstepping */
    auv_real E_sgn;    /**< E_hat sgn(q_e) (or sat(q_e / phi)) */
    auv_real comp;     /**< -w2^T xi (33), 0 for the other controllers */
    auv_real delta_ca; /**< unsaturated command */
    int saturated;     /**< the saturated controller clipped the command */
    auv_real E_hat;    /**< estimate used at this step */
    auv_real w_norm[AUV_N_W]; /**< Euclidean norms of the estimates used (0 for backstepping) */
    int has_sb;        /**< SB_ENABLE = 1: sb holds the seabed terms (Python: Diagnostics.sb is
                            not None) */
    auv_sb_terms sb;   /**< the seabed estimator's terms (when has_sb) */
} auv_diag;

/** Result of one step. diag is written only when status is OK or NONFINITE_UPDATE (then it
 *  holds the refused, possibly non-finite, terms); it is meaningful only when status == OK. */
typedef struct {
    auv_real delta_c; /**< rad, fin command to send (always the held one when not OK) */
    int status;       /**< auv_status (>= 0) */
    auv_diag diag;
} auv_output;

/** make_config: validate params (as Params does), the vehicle (Vehicle.__post_init__) and the
 *  path, build the basis, h and dc_max. A NULL path means (40) with the paper's values; a NULL
 *  vehicle means Table I. Returns 0, or -AUV_E_* of the first failing check (*cfg unusable
 *  then). Beyond Python: a non-finite disturbance_scale is refused (-AUV_E_ARG). */
int8_t auv_config_init(auv_config *cfg, const auv_params *params, const auv_path *path,
                       const auv_vehicle *vehicle, auv_real disturbance_scale);
/** initial_state: zero estimates, s = s0, no history, no filter state, neutral fin, counters
 *  0; with ADAP_W1_PRIOR = 1 and a fuzzy controller (CTRL_TYPE != 0) every w1 weight of the
 *  n_rules is 1 / g_q(u0) of cfg's vehicle (beyond the paper). cfg NULL: all estimates zero. */
void auv_state_init(const auv_config *cfg, auv_state *st, auv_real s0);
/**
 * One control period of the nominal length cfg->h (autopilot.core.step), updating *st in place:
 * - a measurement with a non-finite field: only st->rejected += 1; out->delta_c = st->delta_c;
 *   status AUV_STATUS_REJECTED_INPUT;
 * - a non-finite command, s, E_hat or estimate: only st->nonfinite += 1; previous command;
 *   status AUV_STATUS_NONFINITE_UPDATE;
 * - otherwise the command, the estimates (explicit Euler, leakage, projection; w0, w1, E_hat
 *   and with ROB_AW = 2 w2 frozen while (30) clips and ROB_AW >= 1), s, the history and the
 *   input filter outputs are committed; status AUV_STATUS_OK.
 * The law sees the filtered z, theta, w, q (FLT_*_S; the first accepted sample initialises the
 * filters); x and u are used raw.
 * Returns out->status (>= 0), or -AUV_E_ARG for a NULL pointer (nothing touched).
 * Cost: O(n_rules); stack use is independent of AUV_MAX_RULES. Same as auv_step_dt(cfg, st,
 * m, cfg->h, out), bit for bit.
 */
int8_t auv_step(const auv_config *cfg, auv_state *st, const auv_measurement *m,
                auv_output *out);
/**
 * auv_step over a measured period dt [s] instead of cfg->h (autopilot.core.step(..., dt)):
 * dt replaces h in every place the step uses it, the explicit Euler updates of the adaptive
 * laws (22) / (34) and of the virtual target (10), and the backward differences (u_dot, w_dot
 * for (11); f_q_dot, q_d_dot and q_ddot of (9)). The real-time runtime clamps the measured
 * period to [0.5 h, 2 h]; the core takes any finite dt > 0. -AUV_E_ARG (nothing touched) for a
 * NULL pointer or a dt that is not finite and positive.
 */
int8_t auv_step_dt(const auv_config *cfg, auv_state *st, const auv_measurement *m, auv_real dt,
                   auv_output *out);
/**
 * auv_step_dt with the seabed inputs of the step (autopilot.core.step(cfg, st, m, dt, rng)):
 * with SB_ENABLE = 1 the path is the online one of bottom following (autopilot.seabed): the
 * readings of rng are folded into the grid (each accepted or counted under its rejection reason
 * in st->sb.rejected), then this step's path is built from the grid and rng->mode, and the
 * generator advances with the virtual target; rng NULL: no reading at this step, the mode of the
 * last step (core.step's rng=None). The first accepted step (st->has_sb == 0) starts an empty
 * grid, puts the virtual target at the vehicle's (filtered) x and the path level at its depth.
 * out->diag.has_sb and out->diag.sb carry the estimator's terms. A refused step (status
 * NONFINITE_UPDATE) leaves st->sb as it was, like everything else. With SB_ENABLE = 0 rng is
 * ignored and st->sb untouched: auv_step_rng(cfg, st, m, dt, NULL or any, out) is
 * auv_step_dt(cfg, st, m, dt, out), bit for bit. For the nominal period pass dt = cfg->h (that is
 * auv_step). -AUV_E_ARG (nothing touched) for a NULL cfg, st, m or out, or a dt that is not
 * finite and positive. No heap; stack independent of AUV_MAX_RULES and of the grid size.
 */
int8_t auv_step_rng(const auv_config *cfg, auv_state *st, const auv_measurement *m,
                    auv_real dt, const auv_ranges *rng, auv_output *out);

/* ---- ABI of the public structs (for bindings) ----------------------------------------- */
/** One row of the layout table: a member of a struct, or the struct itself (field ""). */
typedef struct {
    const char *type;  /**< struct name, e.g. "auv_state", "servo_cmd_t" */
    const char *field; /**< member name; "" for the struct itself */
    size_t offset;     /**< offsetof(type, field); 0 for the struct itself */
    size_t size;       /**< sizeof the member (a whole array member); sizeof(type) for "" */
} auv_abi_entry;
/** offsetof and sizeof of every member of every public struct of auv_core.h and
 *  servo_codec.h in this build (double or float), and sizeof each struct: the table autopilot/
 *  ccore.py checks its ctypes mirrors against. *n (not NULL) gets the number of rows. Not part
 *  of the firmware image (src/auv_abi.c is left out of the Cortex-M4F build). */
const auv_abi_entry *auv_abi_layout(size_t *n);

/* ---- 3-D paths (autopilot.path3d; issue 24) --------------------------------------------- */
/** One piece of a 3-D path's horizontal curve (autopilot.path3d.Segment), from arc length s0
 *  [m] over length [m]. kind 0, a straight: from (x0, y0) [m] on course chi0 [rad] (clockwise
 *  from +x, NED). kind 1, an arc: from (x0, y0) on course chi0 about the centre (cx, cy) [m],
 *  radius [m], turn +1 clockwise seen from above (a starboard turn) or -1. label: the leg
 *  (even) or turn (odd) it belongs to (not used by the core). Reals first. */
typedef struct {
    auv_real s0, length, x0, y0, chi0, cx, cy, radius, turn;
    int32_t kind;
    int32_t label;
} auv_segment;

/** The horizontal curve (autopilot.path3d.HorizontalPath): a fixed array of at most
 *  AUV_P3_MAX_SEG segments (caller-owned, no heap), their start arc lengths (starts[i] =
 *  seg[i].s0) and their number n. Build with auv_hpath_init. */
typedef struct {
    auv_segment seg[AUV_P3_MAX_SEG];
    auv_real starts[AUV_P3_MAX_SEG];
    int32_t n;
} auv_hpath;

/** Copy n segments into *hp: 0, or -AUV_E_ARG (hp unchanged) for a NULL pointer, n outside
 *  [1, AUV_P3_MAX_SEG], a non-finite real, a length that is not > 0, a kind other than 0 / 1,
 *  an arc whose radius is not > 0 or whose turn is 0 (or turn / radius not finite), or starts
 *  s0 that do not increase strictly. Contiguity (s0 + length = the next s0) is not checked. */
int8_t auv_hpath_init(auv_hpath *hp, const auv_segment *segs, int n);
/** HorizontalPath.locate: the index of the segment holding arc length s, bisect_right(starts,
 *  s) - 1 clamped at 0 (the first before 0, the last beyond the end and for a NaN s). */
int auv_hpath_locate(const auv_hpath *hp, auv_real s);
/** HorizontalPath.derivs: d = (x_d, y_d, x_d', y_d', x_d'', y_d'') at s [m]; straight along
 *  the end tangents beyond either end. */
void auv_hpath_eval(const auv_hpath *hp, auv_real s, auv_real d[6]);
/** The horizontal curve as an auv_path in (x, y) (the horizontal plane's path in the mirror of
 *  autopilot.core3d): derivs = auv_hpath_eval's, user = hp (which must outlive *p and every
 *  auv_config built from it), prm zero. */
void auv_path_horizontal(auv_path *p, const auv_hpath *hp);
/** DepthProfile: x_d = s, z_d = z0 + slope s (slope = tan of the flight-path angle, > 0
 *  descends); prm = (z0, slope, 0, 0). */
void auv_path_profile(auv_path *p, auv_real z0, auv_real slope);

/* ---- the 3-D core (autopilot.core3d; issue 24) ------------------------------------------ */
/** Navigation at one control instant (autopilot.core3d.Measurement3): t [s]; x, y, z [m] NED;
 *  phi, theta, psi [rad]; u, v, w [m/s] body velocity over ground; p, q, r [rad/s]. */
typedef struct {
    auv_real t, x, y, z, phi, theta, psi, u, v, w, p, q, r;
} auv_meas3;

/** The state of both planes (autopilot.core3d.Core3State). */
typedef struct {
    auv_state vert;  /**< the vertical plane (depth profile, or the seabed's online path) */
    auv_state horiz; /**< the horizontal plane (the mirror: z' = y, theta' = -psi) */
    auv_real psi_u;  /**< rad, the unwrapped heading of the last accepted step (NaN: none) */
    auv_real xi;     /**< m, the along-track distance of the last step (NaN: none) */
} auv_state3;

/** Result of one 3-D step (autopilot.core3d.Step3Output; vert / horiz are each plane's
 *  auv_output: the diagnostics as auv_step documents them). */
typedef struct {
    auv_real elevator; /**< rad, the elevator pair's command (vert.delta_c) */
    auv_real rudder;   /**< rad, the rudder pair's command (-horiz.delta_c) */
    auv_real xi;       /**< m, the along-track distance the vertical plane flew on */
    int status;        /**< the larger of the two planes' status */
    int status_h;      /**< the horizontal plane's status */
    auv_output vert;
    auv_output horiz;
} auv_output3;

/** initial_state3: each plane's auv_state_init (the horizontal target at s_h0, the vertical at
 *  s_v0: pass s_h0 for core3d's default), psi_u and xi NaN. */
void auv_state3_init(const auv_config *vert, const auv_config *horiz, auv_state3 *st,
                     auv_real s_h0, auv_real s_v0);
/** core3d.unwrap: psi next to psi_prev (psi_prev NaN: psi). */
auv_real auv_unwrap(auv_real psi_prev, auv_real psi);
/** core3d.along_track: s + x_e (7) of (x, y) at the arc length s of the horizontal curve. */
auv_real auv_along_track(const auv_hpath *hp, auv_real s, auv_real x, auv_real y);
/**
 * core3d.step3 over the nominal periods (vert->h, horiz->h), no seabed readings: the
 * horizontal plane's auv_step on the mirror (t, x, y, -psi_u, u, v, -r) of the heading
 * unwrapped next to st->psi_u (a non-finite psi goes to the step as it is: rejected; the
 * unwrapped heading is kept only from an OK step), then xi = auv_along_track of the measured
 * (x, y) at the horizontal target before the step (x or y not finite: the last xi), then the
 * vertical plane's step on (t, xi, z, theta, u, w, q). vert and horiz are built with
 * auv_config_init (horiz with the auv_path_horizontal of hp and SB_ENABLE = 0; vert with
 * auv_path_profile, or any path with SB_ENABLE = 1). *st is updated in place, *out written.
 * Returns out->status (>= 0), or -AUV_E_ARG for a NULL pointer or an empty hp (nothing
 * touched).
 */
int8_t auv_step3(const auv_config *vert, const auv_config *horiz, const auv_hpath *hp,
                 auv_state3 *st, const auv_meas3 *m, auv_output3 *out);
/** auv_step3 over a measured period dt [s] of both planes (step3(..., dt)); -AUV_E_ARG
 *  (nothing touched) for a dt that is not finite and positive. */
int8_t auv_step3_dt(const auv_config *vert, const auv_config *horiz, const auv_hpath *hp,
                    auv_state3 *st, const auv_meas3 *m, auv_real dt, auv_output3 *out);
/** auv_step3_dt with the vertical plane's seabed inputs (step3(..., dt, rng); auv_step_rng:
 *  rng NULL for no reading at this step; ignored with SB_ENABLE = 0). For the nominal period
 *  pass dt = vert->h. */
int8_t auv_step3_rng(const auv_config *vert, const auv_config *horiz, const auv_hpath *hp,
                     auv_state3 *st, const auv_meas3 *m, auv_real dt, const auv_ranges *rng,
                     auv_output3 *out);

#ifdef __cplusplus
}
#endif
#endif /* AUV_CORE_H */
