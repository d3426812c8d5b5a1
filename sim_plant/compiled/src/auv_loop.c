/* The compiled closed loop of the vertical plane: see auv_loop.h and docs/compiled.md.
 *
 * Each block names the Python it mirrors; the operations are written in the same order (and
 * with the same association) so that the doubles are the same bits. */
#include "auv_loop.h"

/* The C core (firmware_c/src), compiled into this library as one translation unit with the
 * loop: the same sources and floating-point flags as libauvcore_double.so, its calls inlined
 * here (the library exports only the auvl_* functions). The firmware keeps its estimate update
 * out of line to save flash on the Cortex-M4F (AUV_NOINLINE); on the host it is inlined: the
 * same operations, 81 calls a step fewer. */
#include "auv_internal.h"
#undef AUV_NOINLINE
#define AUV_NOINLINE
#include "auv_params.c"
#include "auv_vehicle.c"
#include "auv_guidance.c"
#include "auv_fuzzy.c"
#include "auv_seabed.c"
#include "auv_core.c"

#include <math.h>
#include <stddef.h>
#include <string.h>

#define NAN_ ((double)NAN)

/* sim_plant.models.plant._make_rhs: (1), (3), the fin lag and the disturbances (39). */
static void rhs(const auvl_spec *p, double t, const double s[7], double cmd, double out[7])
{
    const double th = s[2], u = s[3], w = s[4], q = s[5], de = s[6];
    const double d = 1.0 + p->damp * sin(p->dom * t);
    const double ct = cos(th), st = sin(th);
    const double aw_ = fabs(w), aq_ = fabs(q);
    const double w_dot = (p->mzg * q * q + p->m * u * q + p->Zuq * u * q + p->Zuw * u * w
                          + p->Zww * w * aw_ + p->Zqq * q * aq_ + p->WB * ct) * p->inv_w
                         + p->aw * d;
    const double q_dot = (-p->mxg * u * q - p->mzg * w * q + p->Muq * u * q + p->Muw * u * w
                          + p->Mww * w * aw_ + p->Mqq * q * aq_ - p->xGW * ct - p->zGW * st)
                             * p->inv_q
                         + p->aq * d + p->Mud * u * u * p->inv_q * de;
    double de_dot = p->lam > 0 ? (cmd - de) / p->lam : 0.0;
    if (de_dot > p->rate_limit) {
        de_dot = p->rate_limit;
    } else if (de_dot < -p->rate_limit) {
        de_dot = -p->rate_limit;
    }
    out[0] = u * ct + w * st;
    out[1] = -u * st + w * ct;
    out[2] = q;
    out[3] = 0.0;
    out[4] = w_dot;
    out[5] = q_dot;
    out[6] = de_dot;
}

/* Plant.clamp_command */
static double clamp_command(const auvl_spec *p, double dc)
{
    if (!isfinite(dc)) {
        return 0.0;
    }
    if (p->fin_limit) {
        const double lim = p->fin_max;
        return dc > lim ? lim : (dc < -lim ? -lim : dc);
    }
    return dc;
}

/* Plant._advance without fin_end: RK4 over h in n_sub substeps, the command held; the water
 * surface holds z at 0. */
static void advance(const auvl_spec *p, double t, double y[7], double delta_c)
{
    const double cmd = clamp_command(p, delta_c);
    const double hs = p->hs, hh = 0.5 * hs, h6 = hs / 6.0;
    double a[7], b[7], c[7], d[7], tmp[7];
    int i, j;
    if (p->lam <= 0) {
        y[6] = cmd;
    }
    for (i = 0; i < p->n_sub; i++) {
        const double ti = t + (double)i * hs;
        rhs(p, ti, y, cmd, a);
        for (j = 0; j < 7; j++) {
            tmp[j] = y[j] + hh * a[j];
        }
        rhs(p, ti + hh, tmp, cmd, b);
        for (j = 0; j < 7; j++) {
            tmp[j] = y[j] + hh * b[j];
        }
        rhs(p, ti + hh, tmp, cmd, c);
        for (j = 0; j < 7; j++) {
            tmp[j] = y[j] + hs * c[j];
        }
        rhs(p, ti + hs, tmp, cmd, d);
        for (j = 0; j < 7; j++) {
            y[j] += h6 * (a[j] + 2.0 * b[j] + 2.0 * c[j] + d[j]);
        }
        if (y[1] < 0.0) {
            y[1] = 0.0;
        }
    }
    if (p->lam <= 0) {
        y[6] = cmd;
    }
}

/* numpy's pairwise summation (numpy/_core/src/umath/loops_utils.h.src, PW_BLOCKSIZE 128). */
static double pairwise_sum(const double *a, int n)
{
    if (n < 8) {
        double res = 0.;
        int i;
        for (i = 0; i < n; i++) {
            res += a[i];
        }
        return res;
    } else if (n <= 128) {
        double r[8], res;
        int i, j;
        for (j = 0; j < 8; j++) {
            r[j] = a[j];
        }
        for (i = 8; i < n - (n % 8); i += 8) {
            for (j = 0; j < 8; j++) {
                r[j] += a[i + j];
            }
        }
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) {
            res += a[i];
        }
        return res;
    } else {
        int n2 = n / 2;
        n2 -= n2 % 8;
        return pairwise_sum(a, n2) + pairwise_sum(a + n2, n - n2);
    }
}

AUVL_API double auvl_np_sum(const double *x, int n)
{
    /* add.reduce starts from the identity 0.0 and adds the pairwise sum of all n */
    return 0.0 + pairwise_sum(x, n);
}

/* autopilot.core.w_norms: sqrt(add.reduce(W * W, 1)) per row */
static void w_norms(const auv_state *st, int n, double out[3])
{
    double sq[AUV_MAX_RULES];
    int i, r;
    for (i = 0; i < 3; i++) {
        for (r = 0; r < n; r++) {
            sq[r] = st->W[i][r] * st->W[i][r];
        }
        out[i] = sqrt(auvl_np_sum(sq, n));
    }
}

AUVL_API double auvl_seabed_depth(const auvl_spec *p, double x)
{
    switch (p->seabed_kind) {
    case AUVL_SB_KNOTS: {
        /* Seabed.depth: bisect_right(xs, x), linear between the knots */
        const double *xs = p->sb_x, *ds = p->sb_d;
        int lo = 0, hi = p->sb_n;
        while (lo < hi) {
            const int mid = (lo + hi) / 2;
            if (x < xs[mid]) {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        if (lo == 0) {
            return ds[0];
        }
        if (lo == p->sb_n) {
            return ds[p->sb_n - 1];
        }
        return ds[lo - 1] + (ds[lo] - ds[lo - 1]) * (x - xs[lo - 1]) / (xs[lo] - xs[lo - 1]);
    }
    case AUVL_SB_SINUSOID: /* Sinusoid.__call__ */
        return p->sb_mean + p->sb_amp * sin(p->sb_k * x);
    case AUVL_SB_SPECTRAL: { /* SpectralSum.__call__ (np.dot: BLAS order, not reproduced) */
        double acc = 0.0;
        int i;
        for (i = 0; i < p->sb_n; i++) {
            acc += p->sb_d[i] * sin(p->sb_x[i] * x + p->sb_p[i]);
        }
        return p->sb_mean + acc;
    }
    default:
        return NAN_;
    }
}


/* ---- the failsafe supervisor (autopilot.supervisor, autopilot.fallback, autopilot.cycle) ---- */

/* Python's float % (the sign of the divisor): CPython's float_rem */
static double py_mod(double vx, double wx)
{
    double mod = fmod(vx, wx);
    if (mod != 0.0) {
        if ((wx < 0) != (mod < 0)) {
            mod += wx;
        }
    } else {
        mod = copysign(0.0, wx);
    }
    return mod;
}

/* fallback.pitch_set */
static double pitch_set(const auvl_spec *p, double z)
{
    const double th = p->fs_surf_ptch_rad, blend = p->fs_surf_blend_m;
    double f;
    if (!(z < blend)) {
        return th;
    }
    if (z <= p->fs_surf_z_m) {
        return 0.0;
    }
    f = z / blend;
    return th * (f > 0.25 ? f : 0.25);
}

/* fallback.pitch_loop */
static double pitch_loop(const auvl_spec *p, double theta, double q, double theta_set)
{
    const double lim = p->fin_dc_max_rad;
    double e = theta - theta_set, d;
    if (!(isfinite(e) && isfinite(q))) {
        return 0.0;
    }
    e = py_mod(e + AUV_PI, 2.0 * AUV_PI) - AUV_PI;
    d = -p->fin_up * (p->fs_pitch_kp * e + p->fs_pitch_kd * q);
    return d > lim ? lim : (d < -lim ? -lim : d);
}

/* fallback._held */
static double held(const auvl_spec *p, double trim)
{
    const double lim = p->fin_dc_max_rad;
    if (!isfinite(trim)) {
        return 0.0;
    }
    return trim > lim ? lim : (trim < -lim ? -lim : trim);
}

/* fallback.surface_basis as a code (auv_loop.h) */
static int surface_basis(int fresh, int att, int depth)
{
    if (fresh) {
        return 1;
    }
    if (att) {
        return depth ? 2 : 3;
    }
    return depth ? 4 : 5;
}

/* fallback.surface_fin */
static double surface_fin(const auvl_spec *p, int att, int depth, double theta, double q,
                          double z, double trim)
{
    double th_c, lack, margin;
    if (att) {
        return pitch_loop(p, theta, q, depth ? pitch_set(p, z) : p->fs_surf_ptch_rad);
    }
    th_c = p->fs_surf_ptch_rad;
    lack = isfinite(theta) ? 1.0 - theta / th_c : 1.0;
    margin = p->fs_surf_trim_rad * (lack > 1.0 ? 1.0 : (lack > 0.0 ? lack : 0.0));
    if (depth) {
        margin *= pitch_set(p, z) / th_c;
    }
    return held(p, trim + p->fin_up * margin);
}

/* supervisor.fin_reference */
static double fin_reference(double x, double cmd, double dt, double lam, double limit)
{
    const double c = cmd > limit ? limit : (cmd < -limit ? -limit : cmd);
    if (!isfinite(c)) {
        return x;
    }
    if (lam <= 0.0) {
        return c;
    }
    return c + (x - c) * exp(-dt / lam);
}

/* fallback.trim_update */
static double trim_update(const auvl_spec *p, double trim, double fin, double dt)
{
    const double tau = p->fs_trim_tau_s;
    const double a = tau > dt ? dt / tau : 1.0;
    const double out = trim + (fin - trim) * a;
    return isfinite(out) ? out : trim;
}

/* cycle._moved */
static int moved(const double v[6], int group, double h)
{
    const double th = v[2], u = v[3], w = v[4], q = v[5];
    double c, sn, rate;
    if (group == 2) {
        return fabs(q) * h > 1e-6;
    }
    c = cos(th);
    sn = sin(th);
    rate = group == 0 ? u * c + w * sn : -u * sn + w * c;
    return fabs(rate) * h > 2e-5;
}

/* The supervisor's state and the cycle's freshness bookkeeping (CycleState, SupervisorState);
 * a time "none" is has_* = 0. Triggers in the order of supervisor._conditions: SENSOR, CORE,
 * PITCH, DEPTH, HEIGHT, then the 3-D ones ROLL, XTRACK, MISSION_END, MISSION_HOLD. */
#define AUVL_N_TRIG 9
typedef struct {
    int active[AUVL_N_TRIG], has_cond[AUVL_N_TRIG], has_clear[AUVL_N_TRIG];
    double cond_since[AUVL_N_TRIG], clear_since[AUVL_N_TRIG];
    int has_start, surfaced, basis;
    double start;
    int has_prev, has_pos; /* prev_vals; pos_t, depth_t, att_t (set together first) */
    double prev[6], pos_t, depth_t, att_t;
    int has_sensor;
    double sensor_t;
    double fin_ref, fin_trim;
} sup_t;

/* the Trigger value of each (autopilot.supervisor.Trigger) */
static const int SUP_TRIGGER[AUVL_N_TRIG] = {0, 4, 5, 6, 7, 10, 11, 15, 16};

/* The horizontal plane's view for the supervisor's 3-D triggers (autopilot.cycle3's lateral
 * tuple of SupervisorInput, without a rudder servo link); NULL: a 2-D vehicle. */
typedef struct {
    double phi;        /* rad, roll of the sample */
    double y_e;        /* m, the horizontal law's cross-track error (0: no step yet) */
    int mission_end;   /* s_h >= end_s (MISSION_END) */
    int mission_hold;  /* the mission is held (MISSION_HOLD) */
    double fs_roll_rad, fs_xtrack_m;
    int act_env, act_mis; /* FS_ACT_ENV (ROLL, XTRACK), FS_ACT_MIS (the mission's two) */
} auvl_lat;

static void add_event(const auvl_spec *p, auvl_result *res, int64_t k, int kind, int code,
                      int act, double z)
{
    if (res->ev_count < p->ev_cap) {
        double *e = p->events + res->ev_count * AUVL_EV_COLS;
        e[0] = (double)k;
        e[1] = (double)kind;
        e[2] = (double)code;
        e[3] = (double)act;
        e[4] = z;
        e[5] = 0.0;
    }
    res->ev_count++;
}

/* cycle's freshness of the sample vals at t (its supervise branch, before the supervisor) */
static void freshness(sup_t *s, const double vals[6], double t, double h)
{
    int c, same = s->has_prev, finite = 1;
    for (c = 0; c < 6; c++) {
        if (s->has_prev && vals[c] != s->prev[c]) {
            same = 0;
        }
        if (!isfinite(vals[c])) {
            finite = 0;
        }
    }
    if (!same && finite) {
        if (!s->has_pos) {
            s->pos_t = s->depth_t = s->att_t = t;
            s->has_pos = 1;
        } else {
            if (vals[0] != s->prev[0] || !moved(vals, 0, h)) {
                s->pos_t = t;
            }
            if (vals[1] != s->prev[1] || vals[1] <= 0.0 || !moved(vals, 1, h)) {
                s->depth_t = t;
            }
            if (vals[2] != s->prev[2] || !moved(vals, 2, h)) {
                s->att_t = t;
            }
        }
        /* min(pos_t, depth_t, att_t): Python's min keeps the first of equals */
        s->sensor_t = s->pos_t;
        if (s->depth_t < s->sensor_t) {
            s->sensor_t = s->depth_t;
        }
        if (s->att_t < s->sensor_t) {
            s->sensor_t = s->att_t;
        }
        s->has_sensor = 1;
    }
    memcpy(s->prev, vals, sizeof s->prev);
    s->has_prev = 1;
}

/* supervisor.supervise for a 2-D vehicle, armed, no servo or ground-station link. Returns the
 * action; *fin the override (when the action is not NONE). */
static int supervise(const auvl_spec *p, sup_t *s, auvl_result *res, int64_t k, double t,
                     int core_status, double est_max, double z_e, const auvl_lat *lat,
                     double *fin)
{
    const double *sv = s->prev; /* x, z, theta, u, w, q of this sample */
    const int n_trig = lat ? AUVL_N_TRIG : 5;
    double start;
    int fresh, on[AUVL_N_TRIG] = {0}, acts[AUVL_N_TRIG] = {0}, i, act = 0, att, depth;
    int ended = 0;
    if (!s->has_start) {
        s->start = t;
        s->has_start = 1;
    }
    start = s->start;
    fresh = s->has_sensor && (t - s->sensor_t) <= p->fs_sens_tmo_s;
    on[0] = (t - (s->has_sensor ? s->sensor_t : start)) > p->fs_sens_tmo_s;
    on[1] = core_status == AUV_STATUS_NONFINITE_UPDATE || !isfinite(est_max)
            || est_max > p->fs_est_max;
    on[2] = fresh && fabs(sv[2]) > p->fs_pitch_rad;
    on[3] = fresh && sv[1] > p->fs_depth_max_m;
    for (i = 0; i < 5; i++) {
        acts[i] = p->act[i];
    }
    if (lat) {
        /* the mission's end or hold: HEIGHT and XTRACK off (armed, lateral) */
        ended = s->active[7] || s->active[8] || lat->mission_hold;
        on[5] = fresh && fabs(lat->phi) > lat->fs_roll_rad;
        on[6] = fresh && !ended && fabs(lat->y_e) > lat->fs_xtrack_m;
        on[7] = lat->mission_end != 0; /* armed */
        on[8] = lat->mission_hold != 0;
        acts[5] = acts[6] = lat->act_env;
        acts[7] = acts[8] = lat->act_mis;
    }
    on[4] = fresh && !ended && -z_e > p->fs_height_m;
    for (i = 0; i < n_trig; i++) {
        if (on[i]) {
            s->has_clear[i] = 0;
            if (!s->has_cond[i]) {
                s->has_cond[i] = 1;
                s->cond_since[i] = t;
            }
            if (!s->active[i] && t - s->cond_since[i] >= 0.0) {
                s->active[i] = 1;
                add_event(p, res, k, AUVL_EV_FAILSAFE, SUP_TRIGGER[i], acts[i], 0.0);
            }
        } else {
            s->has_cond[i] = 0;
            if (s->active[i] && i == 0) { /* SENSOR: the one recoverable trigger here */
                if (!s->has_clear[i]) {
                    s->has_clear[i] = 1;
                    s->clear_since[i] = t;
                }
                if (t - s->clear_since[i] >= p->fs_recover_s) {
                    s->active[i] = 0;
                    s->has_clear[i] = 0;
                    add_event(p, res, k, AUVL_EV_RECOVERED, SUP_TRIGGER[i], 0, 0.0);
                }
            }
        }
    }
    for (i = 0; i < n_trig; i++) {
        if (s->active[i] && acts[i] > act) {
            act = acts[i];
        }
    }
    att = fresh || (s->has_pos && t - s->att_t <= p->fs_sens_tmo_s);
    depth = fresh || (s->has_pos && t - s->depth_t <= p->fs_sens_tmo_s);
    if (act == 2) { /* SURFACE */
        const int nb = surface_basis(fresh, att, depth);
        *fin = surface_fin(p, att, depth, sv[2], sv[5], sv[1], s->fin_trim);
        if (nb != s->basis) {
            if (s->basis != 0 || nb != 1) {
                add_event(p, res, k, AUVL_EV_BASIS, nb, 0, 0.0);
            }
            s->basis = nb;
        }
        if (depth && !s->surfaced && sv[1] <= p->fs_surf_z_m) {
            s->surfaced = 1;
            add_event(p, res, k, AUVL_EV_SURFACED, 0, 0, sv[1]);
        }
    } else if (act == 1) { /* NEUTRAL */
        *fin = att ? pitch_loop(p, sv[2], sv[5], 0.0) : held(p, s->fin_trim);
    } else if (act == 3) { /* DISARM */
        *fin = 0.0;
    }
    return act;
}

/* ---- the range sensors (sim_plant.models.rangers) and the link (autopilot.ranges) ---- */

/* np.interp(x, xs, ds) (numpy's arr_interp: left and right the end values) */
static double np_interp(double x, const double *xs, const double *ds, int n)
{
    int lo = 0, hi = n, j;
    double slope, r;
    if (isnan(x)) {
        return x;
    }
    if (x < xs[0]) {
        return ds[0];
    }
    if (x > xs[n - 1]) {
        return ds[n - 1];
    }
    while (lo < hi) { /* j: xs[j] <= x < xs[j + 1] */
        const int mid = (lo + hi) / 2;
        if (x < xs[mid]) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    j = lo - 1;
    if (j == n - 1 || xs[j] == x) {
        return ds[j];
    }
    slope = (ds[j + 1] - ds[j]) / (xs[j + 1] - xs[j]);
    r = slope * (x - xs[j]) + ds[j];
    if (isnan(r)) {
        r = slope * (x - xs[j + 1]) + ds[j + 1];
        if (isnan(r) && ds[j] == ds[j + 1]) {
            r = ds[j];
        }
    }
    return r;
}

/* Seabed.depth_array at one point: np.interp for knots, the analytic profiles' array forms
 * (SpectralSum.array adds its components one by one, from the mean) */
static double depth_array1(const auvl_spec *p, double x)
{
    if (p->seabed_kind == AUVL_SB_KNOTS) {
        return np_interp(x, p->sb_x, p->sb_d, p->sb_n);
    }
    if (p->seabed_kind == AUVL_SB_SPECTRAL) {
        double out = p->sb_mean;
        int i;
        for (i = 0; i < p->sb_n; i++) {
            out += p->sb_d[i] * sin(p->sb_x[i] * x + p->sb_p[i]);
        }
        return out;
    }
    return auvl_seabed_depth(p, x);
}

/* rangers._refine */
static double refine(const auvl_spec *p, double x, double z, double dx, double dz, double lo,
                     double g_lo, double hi, double g_hi)
{
    while (hi - lo > 1e-4) {
        const double mid = 0.5 * (lo + hi);
        const double g = z + dz * mid - auvl_seabed_depth(p, x + dx * mid);
        if (g >= 0.0) {
            hi = mid;
            g_hi = g;
        } else {
            lo = mid;
            g_lo = g;
        }
    }
    return lo + (hi - lo) * (-g_lo) / (g_hi - g_lo);
}

/* The march of a ray over an analytic sum of sinusoids (rangers.cast over a SpectralSum,
 * rangers3.cast3 over PlaneWaves), with the same result as evaluating g(r) = z + dz r - b(the
 * ray's point at r) at every grid point in turn, but skipping the points where g is certainly
 * negative. With a bound gmax >= dg/dr along the ray (dz + the sum of |a_i| times the ray's
 * rate of phase of component i), from a point r0 with g(r0) = g0 < 0, g stays below -SLACK
 * before r0 + (-g0 - 2 SLACK) / gmax. The computed g differs from the exact one by far less than
 * SLACK (1e-9 m: 40 terms of at most a few metres round at 1e-14 m), so a skipped point's
 * computed g would have been negative: the first point with g >= 0 is the same point, and the
 * bracket's lower end (the point before it) is evaluated by the same g_at as the full march
 * evaluates it. g_at(ray, r) computes g at r; g0 = g(0) < 0. Returns 1 and the bracket
 * (br[0], br[1]) = (r_lo, g_lo), (br[2], br[3]) = (r_hi, g_hi) of the first hit, 0 for none. */
#define AUVL_MARCH_SLACK_M 1e-9
typedef double (*auvl_ray_g)(const void *ray, double r);

static int march_bounded(const double *grid, int n, double g0, double gmax, auvl_ray_g g_at,
                         const void *ray, double br[4])
{
    int i, last = 0; /* the last grid index evaluated (0: r = 0, g0) */
    double g_last = g0;
    double r_safe = (-g0 - 2.0 * AUVL_MARCH_SLACK_M) / gmax;
    for (i = 1; i < n; i++) {
        const double r = grid[i];
        double g;
        if (r < r_safe) {
            continue; /* g(r) < -SLACK: not a hit */
        }
        g = g_at(ray, r);
        if (g >= 0.0) {
            /* the bracket's lower end: the point before this one (r = 0: g0, as the full
             * march starts), evaluated now if it was skipped */
            br[0] = 0.0;
            br[1] = g0;
            if (i - 1 == last) {
                if (last > 0) {
                    br[0] = grid[last];
                    br[1] = g_last;
                }
            } else {
                br[0] = grid[i - 1];
                br[1] = g_at(ray, br[0]);
            }
            br[2] = r;
            br[3] = g;
            return 1;
        }
        last = i;
        g_last = g;
        r_safe = r + (-g - 2.0 * AUVL_MARCH_SLACK_M) / gmax;
    }
    return 0;
}

/* a ray of the 2-D march: from (x, z) along (dx, dz) */
typedef struct {
    const auvl_spec *p;
    double x, z, dx, dz;
} ray2_t;

/* g(r) of a 2-D ray over the profile as the march evaluates it (depth_array1) */
static double ray2_g(const void *ray, double r)
{
    const ray2_t *q = (const ray2_t *)ray;
    return q->z + q->dz * r - depth_array1(q->p, q->x + q->dx * r);
}

/* rangers.cast's march over a SpectralSum (march_bounded): |b'| <= sum_i |a_i k_i| */
static double march_spectral(const auvl_spec *p, double x, double z, double dx, double dz,
                             const double *grid, int n, double g0)
{
    const ray2_t ray = {p, x, z, dx, dz};
    double lip = 0.0, br[4];
    int i;
    for (i = 0; i < p->sb_n; i++) {
        lip += fabs(p->sb_d[i] * p->sb_x[i]);
    }
    if (!march_bounded(grid, n, g0, (dz + fabs(dx) * lip) * (1.0 + 1e-12) + 1e-300, ray2_g,
                       &ray, br)) {
        return NAN_;
    }
    return refine(p, x, z, dx, dz, br[0], br[1], br[2], br[3]);
}

/* rangers.cast's march over the profile from (x, z), b0 = b(x) > z, along (dx, dz) (dz >= 0):
 * the slant range [m] of beam b, NaN for None, -1 when the scratch is too small. The 3-D loop's
 * casts over a profile seabed (rangers3.cast3) share it with their own direction. */
static double cast_ray(const auvl_spec *p, int b, double x, double z, double b0, double dx,
                       double dz)
{
    const double *grid = p->beam_grid[b];
    int n = p->beam_ngrid[b], i;
    double g_prev, r_prev;
    if (p->seabed_kind == AUVL_SB_KNOTS && dx != 0.0) {
        /* np.union1d(grid, (inside - x) / dx), inside: the knots strictly between x and the
         * ray's end: a merge of two sorted lists without repeats */
        const double r_max = p->beam_rmax[b];
        const double x_end = x + dx * r_max;
        const double lo = dx > 0 ? x : x_end, hi = dx > 0 ? x_end : x;
        int i0 = -1, i1 = -1, k, ig = 0, m = 0;
        for (k = 0; k < p->sb_n; k++) {
            if (p->sb_x[k] > lo && p->sb_x[k] < hi) {
                if (i0 < 0) {
                    i0 = k;
                }
                i1 = k;
            }
        }
        if (i0 >= 0) {
            const int nc = i1 - i0 + 1;
            int ic = 0;
            if ((int64_t)(n + nc) > p->march_cap) {
                return -1.0; /* the scratch is too small: a defect of loop.py */
            }
            while (ig < n || ic < nc) {
                double v;
                const int kk = dx > 0 ? i0 + ic : i1 - ic; /* increasing r */
                const double c = ic < nc ? (p->sb_x[kk] - x) / dx : 0.0;
                if (ic >= nc || (ig < n && grid[ig] <= c)) {
                    v = grid[ig++];
                } else {
                    v = c;
                    ic++;
                }
                if (m == 0 || v != p->march[m - 1]) {
                    p->march[m++] = v;
                }
            }
            grid = p->march;
            n = m;
        }
    }
    g_prev = z - b0;
    r_prev = 0.0;
    if (p->seabed_kind == AUVL_SB_SPECTRAL) {
        return march_spectral(p, x, z, dx, dz, grid, n, g_prev);
    }
    for (i = 1; i < n; i++) {
        const double r = grid[i];
        const double g = z + dz * r - depth_array1(p, x + dx * r);
        if (g >= 0.0) {
            return refine(p, x, z, dx, dz, r_prev, g_prev, r, g);
        }
        r_prev = r;
        g_prev = g;
    }
    return NAN_;
}

/* rangers.cast: the slant range [m] of beam b, NaN for None */
static double cast(const auvl_spec *p, int b, double x, double z, double theta)
{
    const double b0 = auvl_seabed_depth(p, x);
    const double st_ = sin(theta), ct_ = cos(theta);
    const double fwd = p->beam_fwd[b], cb = p->beam_cb[b];
    const double dx = ct_ * fwd + st_ * cb, dz = -st_ * fwd + ct_ * cb;
    if (z >= b0) {
        return 0.0;
    }
    if (dz < 0.0) {
        return NAN_;
    }
    return cast_ray(p, b, x, z, b0, dx, dz);
}

/* The true slant range [m] of beam b at the pose ctx points to (NaN: none; < 0: a scratch too
 * small): the 2-D loop's cast2 (rangers.cast), the 3-D loop's cast3 (rangers3.cast3). */
typedef double (*auvl_cast_fn)(const auvl_spec *p, int b, const void *ctx);

typedef struct {
    double x, z, theta;
} pose2_t;

static double cast2(const auvl_spec *p, int b, const void *ctx)
{
    const pose2_t *q = (const pose2_t *)ctx;
    return cast(p, b, q->x, q->z, q->theta);
}

/* the range stream's state (RangeStream) and the link's collector (ranges.RangeCollector) */
typedef struct {
    int64_t next_n[6], n_meas[6]; /* per stream entry: the beams, then the forward sonar */
    int has_last[6];
    double t_last[6];
    int64_t head, count; /* the pending ring */
    double col_r[5], col_a[5], dvl_r, dvl_a, fwd_r, fwd_a;
    int col_any, has_dvl;
} rng_t;

static int lost_at(const auvl_spec *p, double t)
{
    int64_t i;
    for (i = 0; i < p->rg_nlost; i++) {
        if (p->rg_lost[2 * i] <= t && t < p->rg_lost[2 * i + 1]) {
            return 1;
        }
    }
    return 0;
}

/* The true range [m] of stream entry b (NaN: none; < 0: a scratch too small): cast_fn's of
 * the beam, or for the forward sonar (RangeStream._forward_range) the shortest of its rays'. */
static double true_range(const auvl_spec *p, int b, auvl_cast_fn cast_fn, const void *pose)
{
    double best = NAN_;
    int k;
    if (!(p->has_fwd && b == p->fwd_slot)) {
        return cast_fn(p, b, pose);
    }
    for (k = 0; k < p->fwd_nrays; k++) {
        const double r = cast_fn(p, p->fwd_slot + k, pose);
        if (r < 0.0) {
            return r;
        }
        if (!isnan(r) && (isnan(best) || r < best)) {
            best = r;
        }
    }
    return best;
}

/* RangeStream._measure of beam b at t: the range [m], NaN for no return; 0: ok, -1: the draws
 * ran out (a defect of loop.py) */
static int measure(const auvl_spec *p, rng_t *rs, int b, double t, auvl_cast_fn cast_fn,
                   const void *pose, double *out)
{
    const double *d;
    double dt, r;
    if (rs->n_meas[b] >= p->beam_ndraws[b]) {
        return -1;
    }
    d = p->beam_draws[b] + rs->n_meas[b] * 4; /* noise, outlier, u_drop, u_out */
    rs->n_meas[b]++;
    dt = rs->has_last[b] ? t - rs->t_last[b] : 1.0 / p->beam_rate[b];
    rs->t_last[b] = t;
    rs->has_last[b] = 1;
    r = true_range(p, b, cast_fn, pose);
    if (r < 0.0) {
        return -1; /* the march scratch was too small */
    }
    if (!isnan(r) && (lost_at(p, t) || d[2] < p->rg_dropout_p)) {
        r = NAN_;
    }
    if (!isnan(r)) {
        r += p->rg_noise_sd * d[0];
        if (p->rg_out_rate > 0.0 && d[3] < -expm1(-p->rg_out_rate * dt)) {
            r += p->rg_out_mean + p->rg_out_sd * d[1];
        }
        r = 0.0 > r ? 0.0 : r; /* max(r, 0.0) */
        if (!(p->beam_rmin[b] <= r && r <= p->beam_rmax[b])) {
            r = NAN_;
        }
    }
    *out = r;
    return 0;
}

static int push(const auvl_spec *p, rng_t *rs, double ident, double t, double r, double rmin,
                double rmax)
{
    double *e;
    if (rs->count >= p->pend_cap) {
        return -1;
    }
    e = p->pend + ((rs->head + rs->count) % p->pend_cap) * AUVL_PEND_COLS;
    e[0] = ident;
    e[1] = t;
    e[2] = r;
    e[3] = rmin;
    e[4] = rmax;
    rs->count++;
    return 0;
}

/* autopilot.ranges._cm */
static double cm(double v)
{
    const double c = rint(v * 100.0);
    return c < 0 ? 0.0 : (c > 65535.0 ? 65535.0 : c);
}

/* ranges.decode(ranges.encode(...)) of a pending reading at control time t, then
 * RangeCollector.add */
static void deliver(rng_t *rs, const double *e, double t)
{
    const int ident = (int)e[0];
    const double mn = cm(e[3]), mx = cm(e[4]);
    const double ms = fmod(rint(e[1] * 1000.0), 4294967296.0);
    double cur, r, age;
    int invalid;
    if (isnan(e[2])) {
        cur = mx + 1 < 65535.0 ? mx + 1 : 65535.0;
        invalid = 1;
    } else {
        cur = cm(e[2]);
        invalid = 0;
    }
    age = t - ms / 1000.0;
    r = (invalid || cur < mn || cur > mx) ? 0.0 : cur / 100.0;
    if (ident == 5) {
        rs->dvl_r = r;
        rs->dvl_a = age;
        rs->has_dvl = 1;
    } else if (ident == 6) { /* the forward sonar: kept apart */
        rs->fwd_r = r;
        rs->fwd_a = age;
    } else {
        rs->col_r[ident] = r;
        rs->col_a[ident] = age;
    }
    rs->col_any = 1;
}

/* one control step of the stream at t with the true pose (cast_fn's), delivered readings into
 * rng (RangeCollector.take; no reading: NaN ranges, ages 0). -1: a buffer ran out. */
static int ranges_step(const auvl_spec *p, rng_t *rs, double t, auvl_cast_fn cast_fn,
                       const void *pose, auv_ranges *rng)
{
    int b, dvl_beams = 0, has_short = 0;
    double shortest = 0.0;
    for (b = 0; b < 5; b++) {
        rs->col_r[b] = NAN_;
        rs->col_a[b] = 0.0;
    }
    rs->col_any = 0;
    rs->has_dvl = 0;
    rs->fwd_r = NAN_;
    rs->fwd_a = 0.0;
    for (b = 0; b < p->n_beams; b++) {
        if (t + p->rg_eps >= (double)rs->next_n[b] / p->beam_rate[b]) {
            double r;
            if (measure(p, rs, b, t, cast_fn, pose, &r) < 0) {
                return -1;
            }
            rs->next_n[b] = (int64_t)floor((t + p->rg_eps) * p->beam_rate[b]) + 1;
            if (p->beam_id[b] == 0) {
                if (p->rg_altimeter && push(p, rs, 0.0, t, r, p->beam_rmin[b],
                                            p->beam_rmax[b]) < 0) {
                    return -1;
                }
                continue;
            }
            if (push(p, rs, (double)p->beam_id[b], t, r, p->beam_rmin[b], p->beam_rmax[b]) < 0) {
                return -1;
            }
            dvl_beams++;
            if (!isnan(r)) {
                const double v = r * p->beam_costilt[b];
                if (!has_short || v < shortest) {
                    shortest = v;
                    has_short = 1;
                }
            }
        }
    }
    if (dvl_beams && p->rg_dvl_altitude) {
        if (push(p, rs, 5.0, t, has_short ? shortest : NAN_, p->dvl_lo, p->dvl_hi) < 0) {
            return -1;
        }
    }
    if (p->has_fwd) { /* the forward sonar (id 6), its own rate; after the DVL's altitude */
        const int f = p->fwd_slot;
        if (t + p->rg_eps >= (double)rs->next_n[f] / p->beam_rate[f]) {
            double r;
            if (measure(p, rs, f, t, cast_fn, pose, &r) < 0) {
                return -1;
            }
            rs->next_n[f] = (int64_t)floor((t + p->rg_eps) * p->beam_rate[f]) + 1;
            if (push(p, rs, 6.0, t, r, p->beam_rmin[f], p->beam_rmax[f]) < 0) {
                return -1;
            }
        }
    }
    while (rs->count > 0) {
        const double *e = p->pend + rs->head * AUVL_PEND_COLS;
        if (!(t + p->rg_eps >= e[1] + p->rg_latency)) {
            break;
        }
        deliver(rs, e, t);
        rs->head = (rs->head + 1) % p->pend_cap;
        rs->count--;
    }
    if (rs->col_any && rs->has_dvl && isnan(rs->col_r[0])) {
        rs->col_r[0] = rs->dvl_r;
        rs->col_a[0] = rs->dvl_a;
    }
    for (b = 0; b < 5; b++) {
        rng->r[b] = rs->col_r[b];
        rng->age[b] = rs->col_a[b];
    }
    rng->fwd_r = rs->fwd_r;
    rng->fwd_age = rs->fwd_a;
    return 0;
}

/* the result's check of the forward readings handed to the core */
static void count_fwd(auvl_result *res, const auv_ranges *rng)
{
    if (!isnan(rng->fwd_r)) {
        res->fwd_n++;
        res->fwd_sum += rng->fwd_r;
        res->fwd_age_sum += rng->fwd_age;
    }
}

/* ---- the bottom-following mode (autopilot.bottom) ---- */

enum { BF_TRACK = 0, BF_HOLD = 1, BF_CLIMB = 2, BF_STEEP = 3, BF_CLOSE = 4 };

typedef struct {
    int mode, has_start;
    double start;
} bf_t;

/* bottom.bottom_mode from the seabed terms of the last step (has_terms 0: none yet) */
static int bottom_mode(const auvl_spec *p, bf_t *bs, auvl_result *res, int64_t k, double t,
                       int has_terms, double t_valid, double alt, double alt_min, double rise)
{
    const double alt_set = p->sb_alt_m;
    double age;
    int lost, alt_ok, min_ok, steep, old = bs->mode, nw, why = 0;
    double v1 = NAN_, v2 = NAN_;
    if (!bs->has_start) {
        bs->start = t;
        bs->has_start = 1;
    }
    if (!has_terms) {
        t_valid = alt = alt_min = NAN_;
        rise = 0.0;
    }
    age = t - (t_valid == t_valid ? t_valid : bs->start);
    if (!isfinite(age)) {
        age = (double)INFINITY;
    }
    lost = age > p->sb_lost_s;
    alt_ok = isfinite(alt);
    min_ok = isfinite(alt_min);
    steep = isfinite(rise) && rise > p->sb_steep_tan;
    if (old == BF_CLOSE && !lost && !(min_ok && alt_min > p->sb_close_exit * alt_set)) {
        nw = BF_CLOSE;
    } else if (!lost && min_ok && alt_min < p->sb_close_frac * alt_set) {
        nw = BF_CLOSE;
        why = 1;
        v1 = alt_min;
        v2 = alt;
    } else if (lost) {
        nw = (old == BF_CLIMB || age > p->sb_lost_s + p->sb_hold_s) ? BF_CLIMB : BF_HOLD;
        why = 2;
        v1 = age;
    } else if (steep) {
        nw = BF_STEEP;
        why = 3;
        v1 = rise;
    } else if (old == BF_STEEP && ((alt_ok && alt < p->sb_close_exit * alt_set)
                                   || rise > p->sb_steep_exit_tan)) {
        nw = BF_STEEP;
    } else {
        nw = BF_TRACK;
        if (old == BF_HOLD || old == BF_CLIMB) {
            why = 4;
        } else if (old == BF_CLOSE) {
            why = 5;
            v1 = alt_min;
        } else if (old == BF_STEEP) {
            why = 6;
            v2 = alt;
        }
    }
    if (nw != old) {
        if (res->ev_count < p->ev_cap) {
            double *e = p->events + res->ev_count * AUVL_EV_COLS;
            e[0] = (double)k;
            e[1] = (double)AUVL_EV_BOTTOM;
            e[2] = (double)(old * 16 + nw);
            e[3] = (double)why;
            e[4] = v1;
            e[5] = v2;
        }
        res->ev_count++;
        bs->mode = nw;
    }
    return nw;
}

/* The vertical cycle's state across steps (autopilot.cycle.CycleState but the core's own):
 * the law's terms of the last accepted step, the W norms of the estimates it used, the seabed
 * terms' t_valid, the supervisor, the bottom-following mode. */
typedef struct {
    auv_diag last;
    int has_last, mode;
    double last_tv, norms[3], pre_norms[3];
    sup_t sup;
    bf_t bf;
} vcyc_t;

static void vcycle_init(vcyc_t *vc)
{
    memset(vc, 0, sizeof *vc);
    vc->mode = -1;
    vc->last_tv = NAN_;
}

/* autopilot.cycle.cycle, armed with valid navigation, on the measurement m: the bottom-following
 * mode (SB_ENABLE: rng holds the readings delivered at this tick, its mode set here), the
 * core's step, CLOSE's climb fin, the supervisor (lat: its 3-D inputs, NULL in 2-D), the fin
 * reference and trim. Writes the cycle's row (the 36 columns of LogRow before the truth
 * overlay: the measured state, fin_meas in column 6) into row; *cmd the command (finite),
 * *act the supervisor's action (0 without it). Returns 0, or -1 when the core refused its
 * arguments (a defect of the caller). */
static int vcycle(const auvl_spec *p, const auv_config *cfg, auv_state *st, vcyc_t *vc,
                  auvl_result *res, int64_t k, const auv_measurement *m, auv_ranges *rng,
                  const auvl_lat *lat, double fin_meas, double *cmd_out, int *act_out,
                  double *row)
{
    const double t = m->t, h = p->h;
    const double vals[6] = {m->x, m->z, m->theta, m->u, m->w, m->q};
    auv_output out;
    double cmd, s_logged;
    int status, j, c, act = 0;
    s_logged = st->s;
    if (p->sb_enable) {
        if (!st->has_sb) {
            s_logged = m->x; /* the online path's first step puts s at the vehicle's x */
        }
        vc->mode = bottom_mode(p, &vc->bf, res, k, t, vc->has_last, vc->last_tv,
                               vc->last.sb.alt_hat, vc->last.sb.alt_min, vc->last.sb.rise);
        rng->mode = (int32_t)vc->mode;
    }
    if (p->fuzzy) {
        w_norms(st, p->n_rules, vc->pre_norms); /* Diagnostics.W: the estimates used */
    }
    status = p->sb_enable ? auv_step_rng(cfg, st, m, cfg->h, rng, &out)
                          : auv_step(cfg, st, m, &out);
    if (status < 0) {
        return -1;
    }
    if (status == AUV_STATUS_OK) {
        vc->last = out.diag;
        memcpy(vc->norms, vc->pre_norms, sizeof vc->norms);
        vc->has_last = 1;
        /* SeabedTerms.t_valid: the state's, once a reading was accepted (ccore) */
        vc->last_tv = st->sb.accepted > 0 ? st->sb.t_valid : NAN_;
    }
    cmd = out.delta_c;
    if (p->sb_enable && vc->mode == BF_CLOSE) { /* bottom.close_fin: climb at SB_CLIMB_DEG */
        cmd = pitch_loop(p, m->theta, m->q, p->sb_climb_rad);
        status = 12; /* autopilot.cycle.STATUS_SUPERVISOR */
    }
    if (!isfinite(cmd)) {
        cmd = 0.0;
    }
    if (p->supervise) {
        sup_t *sup = &vc->sup;
        double est = 0.0, fin = 0.0;
        const int64_t ev0 = res->ev_count;
        int64_t j64;
        int i, r;
        freshness(sup, vals, t, h);
        if (p->n_rules > 0) { /* np.maximum.reduce(np.abs(W)): NaN propagates */
            est = fabs(st->W[0][0]);
            for (i = 0; i < 3; i++) {
                for (r = 0; r < p->n_rules; r++) {
                    const double a = fabs(st->W[i][r]);
                    if (a > est || isnan(a)) {
                        est = isnan(est) ? est : a;
                    }
                }
            }
        }
        if (fabs(st->E_hat) > est) { /* max(est, abs(E_hat)) */
            est = fabs(st->E_hat);
        }
        act = supervise(p, sup, res, k, t, status, est, vc->has_last ? vc->last.g.z_e : 0.0,
                        lat, &fin);
        if (act == 3) {
            cmd = 0.0;
        } else if (act != 0) {
            cmd = fin;
            status = 12; /* autopilot.cycle.STATUS_SUPERVISOR */
        }
        sup->fin_ref = fin_reference(sup->fin_ref, cmd, h, p->fin_lambda_s, p->dc_max);
        if (sup->has_sensor && sup->sensor_t == t) {
            sup->fin_trim = trim_update(p, sup->fin_trim, sup->fin_ref, h);
        }
        for (j64 = ev0; j64 < res->ev_count && j64 < p->ev_cap; j64++) {
            p->events[j64 * AUVL_EV_COLS + 5] = (double)sup->basis; /* after the step */
        }
    }
    /* the row (cycle's LogRow) */
    row[0] = t;
    row[1] = m->x;
    row[2] = m->z;
    row[3] = m->theta;
    row[4] = m->w;
    row[5] = m->q;
    row[6] = fin_meas;
    row[7] = cmd;
    row[12] = s_logged;
    if (vc->has_last) {
        const auv_diag *d = &vc->last;
        const auv_guidance *g = &d->g;
        row[8] = g->x_e;
        row[9] = g->z_e;
        row[10] = g->v_e;
        row[11] = g->q_e;
        row[13] = m->u;
        row[14] = g->v_v;
        row[15] = g->q_d;
        row[16] = g->s_dot;
        row[17] = d->A;
        row[18] = d->delta_0;
        row[19] = d->delta_1A;
        row[20] = d->E_sgn;
        row[21] = d->comp;
        row[22] = d->delta_ca;
        row[23] = d->saturated ? 1.0 : 0.0;
        row[24] = d->E_hat;
        row[25] = vc->norms[0];
        row[26] = vc->norms[1];
        row[27] = vc->norms[2];
        row[29] = g->x_d;
        row[30] = g->z_d;
        row[31] = g->v_d;
    } else {
        for (j = 8; j < 12; j++) {
            row[j] = NAN_;
        }
        for (j = 13; j < 28; j++) {
            row[j] = NAN_;
        }
        row[29] = row[30] = row[31] = NAN_;
    }
    row[28] = (double)status;
    row[32] = row[33] = row[34] = row[35] = NAN_; /* bf_mode, alt_hat, b_hat, sb_rejected */
    if (p->sb_enable) {
        row[32] = (double)vc->mode;
        if (vc->has_last) {
            double rej = 0.0;
            for (c = 0; c < AUV_SB_N_REJECT; c++) {
                rej += (double)vc->last.sb.rejected[c];
            }
            row[33] = vc->last.sb.alt_hat;
            row[34] = vc->last.sb.b_under;
            row[35] = rej;
        }
    }
    *cmd_out = cmd;
    *act_out = act;
    return 0;
}

AUVL_API int64_t auvl_abi(void)
{
    return (int64_t)sizeof(auvl_spec) * 65536 + (int64_t)sizeof(auvl_result);
}

AUVL_API int64_t auvl_core_abi(void)
{
    return (int64_t)sizeof(auv_config) * 1048576 + (int64_t)sizeof(auv_state);
}

AUVL_API int32_t auvl_run(const auvl_spec *p, const auv_config *cfg, auv_state *st, double *log,
                          auvl_result *res)
{
    double y[7], frozen[7];
    double e[6];
    auv_measurement m;
    int has_frozen = 0, has_e = 0, act;
    vcyc_t vc;
    rng_t rs;
    auv_ranges rng;
    int64_t k, inoise = 0;
    const int64_t n = p ? p->n_steps : 0;
    const double h = p ? p->h : 0.0;
    int c;
    if (!p || !cfg || !st || !log || !res || p->n_sub < 1) {
        if (res) {
            res->end = AUVL_END_ARG;
        }
        return AUVL_END_ARG;
    }
    if (p->has_sensors && p->noise_kind != AUVL_NOISE_NONE && p->n_noise < n) {
        res->end = AUVL_END_ARG;
        return AUVL_END_ARG;
    }
    memset(res, 0, sizeof *res);
    vcycle_init(&vc);
    memset(&rs, 0, sizeof rs);
    memset(&rng, 0, sizeof rng);
    for (c = 0; c < AUV_SB_N_BEAMS; c++) {
        rng.r[c] = NAN_;
    }
    rng.fwd_r = NAN_;
    memcpy(y, p->x0, sizeof y);
    res->end = AUVL_END_DURATION;
    for (k = 0; k < n; k++) {
        const double t = (double)k * h;
        double vals[6];
        double *row = log + k * AUVL_N_COLS;
        double cmd, s_logged, ze, ve, bt, at;
        /* the measurement (closed_loop.run, SensorStream.__call__) */
        if (p->has_sensors && p->freeze == 1 && t >= p->freeze_t) {
            if (!has_frozen) {
                memcpy(frozen, y, sizeof(double) * 6);
                has_frozen = 1;
            }
            memcpy(vals, frozen, sizeof vals);
        } else if (p->has_sensors) {
            for (c = 0; c < 6; c++) {
                vals[c] = y[c] + p->bias[c];
            }
            if (p->noise_kind == AUVL_NOISE_GM) {
                const double *nz = p->noise + inoise * 6;
                for (c = 0; c < 6; c++) {
                    e[c] = has_e ? p->gm_a[c] * e[c] + p->gm_b[c] * nz[c] : p->std[c] * nz[c];
                    vals[c] = vals[c] + e[c];
                }
                has_e = 1;
                inoise++;
            } else if (p->noise_kind == AUVL_NOISE_WHITE) {
                const double *nz = p->noise + inoise * 6;
                for (c = 0; c < 6; c++) {
                    vals[c] = vals[c] + p->std[c] * nz[c];
                }
                inoise++;
            }
            if (p->freeze == 2 && t >= p->freeze_t) {
                if (!has_frozen) {
                    memcpy(frozen, vals, sizeof vals);
                    has_frozen = 1;
                }
                for (c = 0; c < 6; c++) {
                    if (p->freeze_mask & (1 << c)) {
                        vals[c] = frozen[c];
                    }
                }
            }
        } else {
            memcpy(vals, y, sizeof vals);
        }
        m.t = t;
        m.x = vals[0];
        m.z = vals[1];
        m.theta = vals[2];
        m.u = vals[3];
        m.w = vals[4];
        m.q = vals[5];
        /* the range readings of this tick (bottom following) */
        if (p->sb_enable && p->has_rangers) {
            const pose2_t pose = {y[0], y[1], y[2]};
            if (ranges_step(p, &rs, t, cast2, &pose, &rng) < 0) {
                res->end = AUVL_END_ARG;
                res->rows = k;
                return AUVL_END_ARG;
            }
            count_fwd(res, &rng);
        }
        /* the cycle (autopilot.cycle.cycle) */
        if (vcycle(p, cfg, st, &vc, res, k, &m, &rng, NULL, y[6], &cmd, &act, row) < 0) {
            res->end = AUVL_END_ARG;
            res->rows = k;
            return AUVL_END_ARG;
        }
        s_logged = row[12];
        /* analysis.with_truth: the measured state into *_meas, the true one in its place */
        row[36] = m.x;
        row[37] = m.z;
        row[38] = m.theta;
        row[39] = m.w;
        row[40] = m.q;
        row[1] = y[0];
        row[2] = y[1];
        row[3] = y[2];
        row[4] = y[4];
        row[5] = y[5];
        row[6] = y[6];
        if (vc.has_last) {
            row[13] = y[3];
        }
        if (p->truth_path) {
            auv_guidance gt;
            auv_guidance_eval(&cfg->path, s_logged, y[0], y[1], y[2], y[3], y[4], 0.0, 0.0,
                              0.0, 0.0, 0.0, 1.0, 1e-3, &gt);
            ze = gt.z_e;
            ve = gt.v_e;
        } else if (row[29] == row[29] && row[30] == row[30] && row[31] == row[31]) {
            /* analysis._errors_at: (7) at the row's own path point (the online path) */
            const double alpha = atan2(y[4], y[3]);
            const double cd = cos(row[31]), sd = sin(row[31]);
            ze = (y[0] - row[29]) * sd + (y[1] - row[30]) * cd;
            ve = auv_wrap_pi(y[2] - alpha - row[31]);
        } else {
            ze = ve = NAN_;
        }
        row[41] = ze;
        row[42] = ve;
        if (p->seabed_kind != AUVL_SB_NONE) {
            bt = auvl_seabed_depth(p, y[0]);
            at = bt - y[1];
        } else {
            bt = at = NAN_;
        }
        row[43] = bt;
        row[44] = at;
        /* the plant over [t, t + h] (Plant.advance) */
        advance(p, t, y, cmd);
        res->rows = k + 1;
        for (c = 0; c < 7; c++) {
            if (!(y[c] >= -AUVL_STATE_MAX && y[c] <= AUVL_STATE_MAX)) {
                res->end = AUVL_END_DIVERGED;
                break;
            }
        }
        if (res->end == AUVL_END_DIVERGED) {
            res->t_end = t + h;
            break;
        }
        if (p->seabed_kind != AUVL_SB_NONE && y[1] + p->clearance >= auvl_seabed_depth(p, y[0])) {
            res->end = AUVL_END_COLLISION;
            res->t_end = (double)(k + 1) * h;
            break;
        }
    }
    memcpy(res->state, y, sizeof y);
    res->rejected = st->rejected;
    res->nonfinite = st->nonfinite;
    res->noise_used = inoise;
    res->has_sb = st->has_sb ? 1 : 0;
    res->sb_accepted = st->sb.accepted;
    for (c = 0; c < AUV_SB_N_REJECT; c++) {
        res->sb_rejected[c] = st->sb.rejected[c];
    }
    return res->end;
}
