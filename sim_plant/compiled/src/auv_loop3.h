/* The compiled closed loop in 3-D (sim_plant.compiled.loop3): the 6-DOF plant of
 * sim_plant/models/plant6.py (the REMUS 100 of Prestero 2001, both fin pairs, their lags, limits
 * and slew limit, the water surface, the ocean current: constant or the random walk's knots),
 * the 3-D cycle of autopilot/cycle3.py (the horizontal plane's C step on the mirrored
 * measurement, the along-track distance xi, the vertical cycle of autopilot/cycle.py through
 * the 2-D loop's own code, the supervisor's 3-D triggers ROLL, XTRACK, MISSION_END,
 * MISSION_HOLD, the rudder logic) and the truth overlay of sim_plant.closed_loop3.with_truth3.
 * One row of autopilot.record3.LOG3_COLUMNS per control step into the caller's array.
 *
 * One translation unit with the 2-D loop (auv_loop3.c includes auv_loop.c) and the C core's
 * sources, built with firmware_c's floating-point flags (docs/compiled.md). */
#ifndef AUV_LOOP3_H
#define AUV_LOOP3_H

#include "auv_loop.h"

/** Columns of a 3-D log row (autopilot.record3.LOG3_COLUMNS). */
#define AUVL3_N_COLS 75

/** What ended the run (auvl_result.end): AUVL_END_* of auv_loop.h, and the plant's own
 *  exceptions of Plant6._advance (sim_plant.models.plant6), raised as PlantError by loop3.py. */
enum {
    AUVL3_END_DOMAIN = 3,  /**< math.sin / cos of an infinite angle (Python's ValueError) */
    AUVL3_END_ZERODIV = 4  /**< a division by cos(theta) = 0 (Python's ZeroDivisionError) */
};

/** Current kinds (auvl_spec3.current_kind). */
enum { AUVL3_CUR_NONE = 0, AUVL3_CUR_CONSTANT = 1, AUVL3_CUR_WALK = 2 };

/** Everything a 3-D run needs beyond the vertical cycle's spec, filled by loop3.py. SI units. */
typedef struct {
    /* the plant's right-hand side: the constants of plant6._make_rhs6, computed in Python with
     * its operations */
    double m, inv_w, inv_q, mzg, mxg, Zuq, Zuw, Zww, Zqq, WB, Muq, Muw, Mww, Mqq, xGW, zGWB, Mud;
    double aw, aq, damp, dom, lam_e;
    double Zvp, Zrp, Mvp, Mrp, Ixx_Izz;
    double inv[9]; /**< the lateral mass matrix's inverse, by rows (plant6._inverse3) */
    double Yuv, Yvv, Yur, Yrr, Ywp, Ypq, Nuv, Nvv, Nur, Nrr, Nwp, Npq, Kpp, Kprop, Izz_Iyy;
    double Iyy_Ixx, Yud, Nud, lam_r, rate_limit;
    double fin_max, rudder_max; /**< rad, the mechanical limits (applied when fin_limit) */
    int32_t couple, fin_limit;
    int32_t n_sub, current_kind;   /**< RK4 substeps per period; AUVL3_CUR_* */
    double h, hs;                  /**< s, the control period; the RK4 substep h / n_sub */
    int64_t n_steps;               /**< control steps to fly */
    double x0[14];                 /**< x, y, z, phi, theta, psi, u, v, w, p, q, r, de, dr */
    /* the current (sim_plant.models.current.Current): base (bx, by) [m/s] and, for the walk,
     * its knots (north, east) every walk_tau_s [s] (cur_n of them, enough for the run) */
    double cur_bx, cur_by, cur_tau;
    const double *cur_knots;       /**< (cur_n, 2) */
    int64_t cur_n;
    /* the 3-D cycle (autopilot.cycle3.Cycle3Config) */
    double end_s;                  /**< m, MISSION_END beyond this s_h (inf: none) */
    int32_t hold;                  /**< the mission is held (MISSION_HOLD) */
    int32_t h_fuzzy;               /**< the horizontal law has estimates W (its w1 norm) */
    int32_t h_n_rules;
    int32_t act_env, act_mis;      /**< FS_ACT_ENV, FS_ACT_MIS */
    int32_t pad_;
    double fs_roll_rad, fs_xtrack_m;
    /* the seabed b(x, y) when it is not a profile (sim_plant.models.seabed2d.Seabed2D's grid or
     * func; a profile is the vertical spec's seabed_kind, b(x, y) = b(x)) */
    int32_t sb3_kind;              /**< AUVL3_SB_* */
    int32_t sb3_nx, sb3_ny;        /**< the grid's axes (GridDepths.xs, ys) */
    int32_t sb3_n;                 /**< the plane waves' components */
    const double *sb3_xs, *sb3_ys; /**< m, strictly increasing */
    const double *sb3_d;           /**< m, depths (nx, ny), row-major: d[i ny + j] = b(xs[i], ys[j]) */
    const double *sb3_amp, *sb3_kx, *sb3_ky, *sb3_ph; /**< PlaneWaves' (m, rad/m, rad/m, rad) */
    double sb3_mean;               /**< m, PlaneWaves.mean */
    /* the range beams in 3-D (rangers3.beam_direction3): sin(tilt) sin(azimuth) per beam (the
     * vertical spec holds sin(tilt) cos(azimuth), cos(tilt), the grids and the draws) */
    double beam_stbd[AUVL_SLOTS];  /**< the slots' lateral components (auv_loop.h) */
    double *march3;                /**< scratch of the march: its grid with the lines crossed */
    int64_t march3_cap;
    /* per-leg altitudes (autopilot.cycle3.Cycle3Config.altitudes, alt_s, alt_vert): n_alt
     * entries (0: none, the vertical spec and cfg_v throughout); the entry flown at a step is
     * bisect_right(alt_s, s_h) on the horizontal target's s before the step */
    int64_t n_alt;
    const double *alt_s;           /**< m, (n_alt - 1) s_h0 after the first */
    const double *alt_m;           /**< m, (n_alt) the entries' SB_ALT_M */
    const auv_config *const *alt_cfg; /**< (n_alt) the entries' vertical core configuration */
    int32_t *alt_k;                /**< (n_steps) the entry flown at each step (NULL: none) */
} auvl_spec3;

/** Seabed kinds beyond the profile (auvl_spec3.sb3_kind). */
enum { AUVL3_SB_PROFILE = 0, AUVL3_SB_GRID = 1, AUVL3_SB_WAVES = 2 };

/** Fly spec3->n_steps control steps from spec3->x0: the vertical cycle with v (its supervisor,
 *  bottom following, events; its plant and sensor fields are not used: a 3-D measurement is
 *  exact), the vertical core cfg_v / st_v, the horizontal core cfg_h / st_h (its path a
 *  horizontal curve: cfg_h->path.user is the auv_hpath; with per-leg altitudes each step flies
 *  spec3->alt_cfg[entry] on st_v instead of cfg_v, and v's SB_ALT_M the entry's), the range
 *  beams of v over the seabed b(x, y) in 3-D. log: (n_steps, AUVL3_N_COLS) doubles,
 *  res->rows of them written; res->state[0..6] the plant's (x, y, z, phi, theta, psi, u) and
 *  state3[14] the whole state at the end. Returns res->end (AUVL_END_*, AUVL3_END_*). */
AUVL_API int32_t auvl_run3(const auvl_spec3 *spec3, const auvl_spec *v, const auv_config *cfg_v,
                           auv_state *st_v, const auv_config *cfg_h, auv_state *st_h,
                           double *log, double *state3, auvl_result *res);

/** sizeof(auvl_spec3): the Python mirror checks it on load. */
AUVL_API int64_t auvl_abi3(void);

#endif
