/* Internal helpers of the C core: libm names for the chosen real type, constants. */
#ifndef AUV_INTERNAL_H
#define AUV_INTERNAL_H

#include <math.h>
#include <stddef.h>
#include "auv_core.h"

/* C99 compile-time assertion (typedef of an array whose size is negative when false). */
#define AUV_STATIC_ASSERT(cond, tag) typedef char auv_static_assert_##tag[(cond) ? 1 : -1]

#ifdef AUV_REAL_FLOAT
#define R_SIN sinf
#define R_COS cosf
#define R_ATAN2 atan2f
#define R_SQRT sqrtf
#define R_EXP expf
#define R_FABS fabsf
#define R_FMOD fmodf
#define R_FLOOR floorf
#define R_COPYSIGN copysignf
#define R_HYPOT hypotf
#define R_NEARBYINT auv_nearbyintf
#define R_TAN tanf
/* nearbyintf (default rounding mode), exactly (every float: -0.0, inf and NaN included),
 * without libm's nearbyintf / rintf in the firmware image: a float of magnitude 2^23 or more is
 * integral; below, the sum with 2^23 is rounded by the FPU to an integer, ties to even, and the
 * sign kept (nearbyintf(-0.4) is -0.0). (floorf stays libm's: its argument reduction of sinf /
 * cosf links it anyway.) */
static inline float auv_nearbyintf(float x)
{
    if (!(fabsf(x) < 8388608.0f)) {
        return x;
    }
    return copysignf((fabsf(x) + 8388608.0f) - 8388608.0f, x);
}
#else
#define R_SIN sin
#define R_COS cos
#define R_ATAN2 atan2
#define R_SQRT sqrt
#define R_EXP exp
#define R_FABS fabs
#define R_FMOD fmod
#define R_FLOOR floor
#define R_COPYSIGN copysign
#define R_NEARBYINT nearbyint
#define R_TAN tan
#endif

/* A helper kept out of line (one copy of its code for several call sites) where flash matters:
 * the ARM (Cortex-M4F) builds. On the host it is a plain static function the compiler may
 * inline (the same operations: no effect on any result; auv_w_update's calls cost about 500
 * instructions a step of the field preset on x86-64 otherwise). */
#if defined(__GNUC__) && defined(__arm__)
#define AUV_NOINLINE __attribute__((noinline))
#else
#define AUV_NOINLINE
#endif

/* math.pi (the double nearest pi; in the float build the float nearest it). */
#define AUV_PI AUV_R(3.141592653589793)

static inline int auv_isfinite(auv_real x) { return isfinite(x) ? 1 : 0; }

/* ---- the seabed estimator and the online path (auv_seabed.c; autopilot/seabed.py) ------- */
/** What auv_sb_update changes, saved so that a refused step can put it back
 *  (auv_sb_save / auv_sb_restore): the scalars, and the cells written (one per beam at most). */
typedef struct {
    unsigned char tail[sizeof(auv_sb_state) - offsetof(auv_sb_state, z0)]; /**< z0 ... pend_n */
    int n_cells;                      /**< cells saved */
    int slot[AUV_SB_N_BEAMS];
    auv_real ci[AUV_SB_N_BEAMS], cb[AUV_SB_N_BEAMS], cn[AUV_SB_N_BEAMS];
} auv_sb_undo;

/** seabed.initial: an empty grid, the path level at depth z. */
void auv_sb_init(auv_sb_state *sb, auv_real z, auv_real s);
/** Save what a step may change (before auv_sb_update). */
void auv_sb_save(auv_sb_undo *u, const auv_sb_state *sb);
/** Put back what was saved and the cells auv_sb_update recorded in u. */
void auv_sb_restore(const auv_sb_undo *u, auv_sb_state *sb);
/** seabed.lookup: the bottom estimate at x (its cell's, else the nearest filled cell at most
 *  AUV_SB_LOOKBACK behind), NaN when none (or when x / cell is not finite). */
auv_real auv_sb_lookup(const auv_sb_state *sb, auv_real x, auv_real cell);
/** seabed.lookup_cell: auv_sb_lookup and the index of the cell the estimate comes from in
 *  *from (NaN when none). */
auv_real auv_sb_lookup_cell(const auv_sb_state *sb, auv_real x, auv_real cell, auv_real *from);
/** seabed.update: the step's readings into the grid; u (NULL: not recorded) gets the cells
 *  written. */
void auv_sb_update(const auv_config *cfg, auv_sb_state *sb, const auv_ranges *rng, auv_real t,
                   auv_real x, auv_real z, auv_real theta, auv_real u, auv_real w, auv_real q,
                   auv_sb_undo *undo);
/** seabed.generator_target: the terms and the path of this step at the virtual target s;
 *  gamma [rad] the vehicle's flight-path angle theta - atan2(w, u) (CLOSE anchors the path to
 *  the vehicle: its depth, its slope -tan(gamma) within the slope bound, no curvature). */
void auv_sb_target(const auv_config *cfg, auv_sb_state *sb, int32_t mode, auv_real s,
                   auv_real x, auv_real z, auv_real gamma, auv_sb_terms *terms,
                   auv_path *path);
/** seabed.advance: the path's depth and slope after the virtual target moved ds with its z_d''
 *  (sb->z2), then z_d'' moved towards the generator's command z2_cmd (SB_CURV_TAU_M). */
void auv_sb_advance(const auv_config *cfg, auv_sb_state *sb, auv_real z2_cmd, auv_real ds);
/** seabed.beam_dirs and the slope bound into cfg (auv_config_init). */
void auv_sb_config(auv_config *cfg);

#endif
