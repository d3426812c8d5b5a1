/* The compiled closed loop of the vertical plane (sim_plant.compiled): the plant of
 * sim_plant/models/plant.py (the REMUS model (1)-(3), the fin lag, limit and slew limit, the
 * disturbances (39), classical RK4 with the command held), the measurement with the sensor
 * noise of sim_plant/models/sensors.py (the normal draws made by the caller), the C core's
 * step (firmware_c's auv_step / auv_step_rng, compiled into the same library), the failsafe
 * supervisor (autopilot/supervisor.py, fallback.py, the cycle's navigation freshness), bottom
 * following (autopilot/bottom.py) with the range sensors of sim_plant/models/rangers.py
 * through the link's encoding (autopilot/ranges.py), the truth overlay of
 * sim_plant/analysis.py (with_truth) and the seabed of sim_plant/models/seabed.py (b_true,
 * alt_true, the collision check). One log row per control step, in
 * autopilot.record.LOG_COLUMNS order, written into the caller's array: nothing is allocated in
 * the loop.
 *
 * Built with -ffp-contract=off and without the sin/cos builtins (as firmware_c): every
 * operation is rounded as Python rounds it, so the rows equal sim_plant.closed_loop.run's bit
 * for bit where the operations are the same (docs/compiled.md). */
#ifndef AUV_LOOP_H
#define AUV_LOOP_H

#include <stdint.h>

#include "auv_core.h"

/** Columns of a log row (autopilot.record.LOG_COLUMNS). */
#define AUVL_N_COLS 45
/** The forward-looking sonar's rays at most (sim_plant.models.rangers.ForwardSonar.rays), and
 *  the beam slots: the beams (ids 0-4), then the forward sonar's rays. */
#define AUVL_FWD_RAYS 16
#define AUVL_SLOTS (5 + AUVL_FWD_RAYS)

/** What ended the run (auvl_result.end). */
enum {
    AUVL_END_DURATION = 0,  /**< every step flown */
    AUVL_END_COLLISION = 1, /**< the hull touched the seabed (a collision) */
    AUVL_END_DIVERGED = 2,  /**< the plant's state left [-AUVL_STATE_MAX, AUVL_STATE_MAX] */
    AUVL_END_ARG = -1       /**< a NULL pointer or an inconsistent spec: nothing flown */
};

/** |state| beyond this is a diverged integration (sim_plant.models.plant.STATE_MAX). */
#define AUVL_STATE_MAX 1e30

/** Seabed kinds (auvl_spec.seabed_kind). */
enum {
    AUVL_SB_NONE = 0,     /**< open water */
    AUVL_SB_KNOTS = 1,    /**< piecewise linear between sb_x / sb_d, constant beyond */
    AUVL_SB_SINUSOID = 2, /**< sb_mean + sb_amp sin(sb_k x) */
    AUVL_SB_SPECTRAL = 3  /**< sb_mean + sum_i sb_d[i] sin(sb_x[i] x + sb_p[i]) */
};

/** Sensor noise kinds (auvl_spec.noise_kind). */
enum { AUVL_NOISE_NONE = 0, AUVL_NOISE_WHITE = 1, AUVL_NOISE_GM = 2 };

/** Everything a run needs, filled by sim_plant/compiled/loop.py. SI units (m, rad, s). */
typedef struct {
    /* the plant's right-hand side: the constants of sim_plant.models.plant._make_rhs, computed
     * in Python with the same operations */
    double m, inv_w, inv_q, mzg, mxg, Zuq, Zuw, Zww, Zqq, WB, Muq, Muw, Mww, Mqq, xGW, zGW, Mud;
    double aw, aq, damp, dom, lam, rate_limit;
    double fin_max;   /**< rad, the mechanical limit (applied when fin_limit) */
    double h;         /**< s, the control period (cfg->h) */
    double hs;        /**< s, the RK4 substep h / n_sub */
    int32_t n_sub;    /**< RK4 substeps per control period */
    int32_t fin_limit;
    int64_t n_steps;  /**< control steps to fly (rows of the log) */
    double x0[7];     /**< initial x, z, theta, u, w, q, delta */
    /* sensors (sim_plant.models.sensors.SensorStream) */
    int32_t has_sensors; /**< 0: exact measurements */
    int32_t noise_kind;  /**< AUVL_NOISE_* */
    double bias[6], std[6], gm_a[6], gm_b[6];
    const double *noise; /**< (n_noise, 6) standard normal draws, in the generator's order */
    int64_t n_noise;
    int32_t freeze;      /**< 0 none, 1 every channel (the exact sample held), 2 freeze_mask */
    int32_t freeze_mask; /**< bit c: channel c (x, z, theta, u, w, q) held (freeze == 2) */
    double freeze_t;     /**< s, freeze_after_s */
    /* the truth overlay: z_e_true, v_e_true on the configuration's path (0: NaN, the online
     * path of bottom following) */
    int32_t truth_path;
    int32_t fuzzy;       /**< the law has estimates W (cfg->ctrl != 0): their norms logged */
    int32_t n_rules;
    /* the seabed (sim_plant.models.seabed.Seabed) */
    int32_t seabed_kind; /**< AUVL_SB_* */
    int32_t sb_n;        /**< knots / components */
    const double *sb_x, *sb_d, *sb_p;
    double sb_mean, sb_amp, sb_k;
    double clearance;    /**< m, the hull's clearance of the contact check (HULL_RADIUS_M) */
    /* the failsafe supervisor (autopilot.supervisor with autopilot.cycle's navigation
     * freshness, autopilot.fallback's actions): the triggers of a 2-D run without a servo
     * link or a ground-station link, SENSOR, CORE, PITCH, DEPTH, HEIGHT */
    int32_t supervise;
    int32_t act[5];       /**< the action (FS_ACT_*) of SENSOR, CORE, PITCH, DEPTH, HEIGHT */
    double fs_sens_tmo_s, fs_est_max, fs_pitch_rad, fs_depth_max_m, fs_height_m, fs_recover_s;
    double fs_surf_ptch_rad, fs_surf_blend_m, fs_surf_z_m, fs_pitch_kp, fs_pitch_kd;
    double fin_dc_max_rad, fs_surf_trim_rad, fs_trim_tau_s, fin_lambda_s, fin_up, dc_max;
    /** the supervisor's events, AUVL_EV_COLS doubles each (step k, kind, trigger or basis,
     *  action, z [m], the surface basis after the step), at most ev_cap */
    double *events;
    int64_t ev_cap;
    /* bottom following (SB_ENABLE = 1: autopilot.bottom's mode, the core's auv_step_rng) and
     * the range sensors (sim_plant.models.rangers.RangeStream, through the link's
     * DISTANCE_SENSOR encoding, autopilot.ranges) */
    int32_t sb_enable;
    int32_t has_rangers;
    int32_t n_beams;         /**< beams, ids 0 (the altimeter) .. 4 */
    int32_t rg_altimeter;    /**< the altimeter's readings are delivered */
    int32_t rg_dvl_altitude; /**< the DVL reports its altitude (id 5) */
    /* slots 0 .. n_beams-1: the beams; with has_fwd, slot fwd_slot (= n_beams) is the forward
     * sonar (id 6: its rate, ranges and draws) and slots fwd_slot .. fwd_slot + fwd_nrays - 1
     * its rays (their directions, grids, r_max; rangers.forward_rays) */
    int32_t beam_id[AUVL_SLOTS];
    int32_t beam_ngrid[AUVL_SLOTS]; /**< points of the march grid */
    int32_t pad2_;
    double beam_fwd[AUVL_SLOTS], beam_cb[AUVL_SLOTS], beam_costilt[AUVL_SLOTS];
    double beam_rmin[AUVL_SLOTS], beam_rmax[AUVL_SLOTS], beam_rate[AUVL_SLOTS];
    const double *beam_grid[AUVL_SLOTS];  /**< np.linspace(0, r_max, n + 1) of rangers.cast */
    const double *beam_draws[AUVL_SLOTS]; /**< (beam_ndraws, 4): noise, outlier, u_drop, u_out */
    int64_t beam_ndraws[AUVL_SLOTS];
    double rg_noise_sd, rg_dropout_p, rg_out_rate, rg_out_mean, rg_out_sd, rg_latency, rg_eps;
    const double *rg_lost;   /**< (rg_nlost, 2) lost windows [t0, t1) [s] */
    int64_t rg_nlost;
    double dvl_lo, dvl_hi;   /**< m, the DVL altitude's r_min, r_max */
    double *pend;            /**< the readings not delivered yet, AUVL_PEND_COLS each */
    int64_t pend_cap;
    double *march;           /**< scratch: the march grid with the knot crossings */
    int64_t march_cap;
    double sb_alt_m, sb_lost_s, sb_hold_s, sb_close_frac, sb_close_exit, sb_steep_tan;
    double sb_steep_exit_tan, sb_climb_rad;
    /* the forward-looking sonar (RangeSensorModel.forward; the slots above) */
    int32_t has_fwd, fwd_slot, fwd_nrays, pad3_;
} auvl_spec;

/** Columns of a pending reading: ident, t_meas [s], range [m] (NaN: no return), r_min,
 *  r_max [m]. */
#define AUVL_PEND_COLS 5
/** The bottom-following mode's transition (an event record: code old * 16 + new, then the
 *  reason: 1 too close (alt_min, alt), 2 no return (age), 3 steep (rise), 4 return found,
 *  5 from CLOSE (alt_min), 6 from STEEP (alt)). */
#define AUVL_EV_BOTTOM 4

/** Columns of an event record (auvl_spec.events). */
#define AUVL_EV_COLS 6
/** Event kinds: FAILSAFE (trigger, action), RECOVERED (trigger), SURFACE BASIS (basis),
 *  SURFACED (z). */
enum { AUVL_EV_FAILSAFE = 0, AUVL_EV_RECOVERED = 1, AUVL_EV_BASIS = 2, AUVL_EV_SURFACED = 3 };
/** Surface bases (autopilot.fallback.surface_basis): 0 none yet, 1 the navigation, 2 attitude
 *  and depth, 3 attitude only, 4 depth only, 5 neither. */

/** The outcome of auvl_run. */
typedef struct {
    int64_t rows;       /**< rows written */
    int32_t end;        /**< AUVL_END_* */
    int32_t pad_;
    double t_end;       /**< s, the time of the collision or divergence ((k + 1) h) */
    double state[7];    /**< the plant's state at the end (x, z, theta, u, w, q, delta) */
    uint32_t rejected;  /**< the core's rejected measurements */
    uint32_t nonfinite; /**< the core's refused updates */
    int64_t noise_used; /**< rows of spec->noise drawn */
    int64_t ev_count;   /**< events (more than ev_cap: the rest not recorded) */
    int32_t has_sb;     /**< the core's seabed state was started (st->has_sb) */
    uint32_t sb_accepted;
    uint32_t sb_rejected[AUV_SB_N_REJECT];
    /* the forward sonar's readings handed to the core (auv_ranges.fwd_r finite): their count,
     * and the sums of fwd_r [m] and fwd_age [s] in step order (a check of the stream) */
    int64_t fwd_n;
    double fwd_sum, fwd_age_sum;
} auvl_result;

/** The library's exported functions (it is built with -fvisibility=hidden: the C core's
 *  functions it holds stay internal, and the loop's calls to them are inlined). */
#define AUVL_API __attribute__((visibility("default")))

/** Fly spec->n_steps control steps from spec->x0 with the C core's auv_step (cfg: made by
 *  auv_config_init; st: initialised by auv_state_init, updated here). log: (n_steps,
 *  AUVL_N_COLS) doubles, res->rows of them written. Returns res->end (AUVL_END_ARG, nothing
 *  flown, for a NULL pointer, n_sub < 1, or spec->noise shorter than n_steps). */
AUVL_API int32_t auvl_run(const auvl_spec *spec, const auv_config *cfg, auv_state *st,
                          double *log, auvl_result *res);

/** The seabed depth b(x) [m] of spec (NaN: no seabed). */
AUVL_API double auvl_seabed_depth(const auvl_spec *spec, double x);

/** numpy's add.reduce of x[0..n) (pairwise summation, 8 accumulators): the same bits. */
AUVL_API double auvl_np_sum(const double *x, int n);

/** sizeof(auvl_spec) * 65536 + sizeof(auvl_result): the Python mirror checks it on load. */
AUVL_API int64_t auvl_abi(void);
/** sizeof(auv_config) * 2^20 + sizeof(auv_state) of the core compiled in: the configuration
 *  and state come from libauvcore_double.so's layout (checked on load). */
AUVL_API int64_t auvl_core_abi(void);

#endif
