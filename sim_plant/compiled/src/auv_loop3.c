/* The compiled closed loop in 3-D: see auv_loop3.h and docs/compiled.md ("3-D").
 *
 * This file is the library's one translation unit: it includes the 2-D loop (auv_loop.c, which
 * includes the C core's sources) and the C core's 3-D path and step (auv_path3d.c,
 * auv_core3d.c), so that the vertical cycle of both loops is the same C code (vcycle). Each
 * block names the Python it mirrors; the operations are written in its order and association,
 * so that the doubles are the same bits. */
#include "auv_loop.c"
#include "auv_path3d.c"
#include "auv_core3d.c"

#include "auv_loop3.h"

/* Current.velocity_ned (north, east) at t [s]; -1: the knots ran out (a defect of loop3.py) */
static int current_at(const auvl_spec3 *p, double t, double *vx, double *vy)
{
    double s, f;
    int64_t k;
    if (p->current_kind != AUVL3_CUR_WALK || t <= 0.0) {
        *vx = p->cur_bx;
        *vy = p->cur_by;
        return 0;
    }
    s = t / p->cur_tau;
    k = (int64_t)s;
    if (k + 1 >= p->cur_n) {
        return -1;
    }
    f = s - (double)k;
    {
        const double n0 = p->cur_knots[2 * k], e0 = p->cur_knots[2 * k + 1];
        const double n1 = p->cur_knots[2 * k + 2], e1 = p->cur_knots[2 * k + 3];
        *vx = p->cur_bx + n0 + f * (n1 - n0);
        *vy = p->cur_by + e0 + f * (e1 - e0);
    }
    return 0;
}

/* plant6._make_rhs6's rhs: heave and pitch term for term as plant._make_rhs, the coupling,
 * the lateral equations through the inverse mass matrix, the fin lags, the kinematics.
 * Returns 0, AUVL3_END_DOMAIN (math.sin / cos of an infinite angle raise ValueError in
 * Python), AUVL3_END_ZERODIV (cos(theta) == 0: ZeroDivisionError), -1 (the current's knots
 * ran out). */
static int rhs6(const auvl_spec3 *p, double t, const double s[14], double ce, double cr,
                double o[14])
{
    const double ph = s[3], th = s[4], ps = s[5], u = s[6], v = s[7], w = s[8], pp = s[9];
    const double q = s[10], r = s[11], de = s[12], dr = s[13];
    const double m = p->m, mzg = p->mzg, mxg = p->mxg, WB = p->WB;
    double d, ct, st, cf, sf, aw_, aq_, cwz, cmq, ctf, w_dot, q_dot, ctsf, uu, Y, K, N;
    double de_dot, dr_dot, cp, sp, vx = 0.0, vy = 0.0, qsrc, x_dot, y_dot, z_dot, th_dot;
    const double tt = p->dom * t;
    if (isinf(tt) || isinf(th) || isinf(ph) || isinf(ps)) {
        return AUVL3_END_DOMAIN;
    }
    d = 1.0 + p->damp * sin(tt);
    ct = cos(th);
    st = sin(th);
    cf = cos(ph);
    sf = sin(ph);
    aw_ = fabs(w);
    aq_ = fabs(q);
    if (p->couple) {
        cwz = -m * v * pp + mzg * pp * pp - mxg * r * pp + p->Zvp * v * pp + p->Zrp * r * pp;
        cmq = -p->Ixx_Izz * r * pp + mzg * v * r + mxg * v * pp + p->Mvp * v * pp
              + p->Mrp * r * pp;
        ctf = ct * cf;
    } else {
        cwz = cmq = 0.0;
        ctf = ct;
    }
    w_dot = (mzg * q * q + m * u * q + p->Zuq * u * q + p->Zuw * u * w + p->Zww * w * aw_
             + p->Zqq * q * aq_ + WB * ctf + cwz) * p->inv_w + p->aw * d;
    q_dot = (-mxg * u * q - mzg * w * q + p->Muq * u * q + p->Muw * u * w + p->Mww * w * aw_
             + p->Mqq * q * aq_ - p->xGW * ctf - p->zGWB * st + cmq) * p->inv_q
            + p->aq * d + p->Mud * u * u * p->inv_q * de;
    ctsf = ct * sf;
    uu = u * u;
    Y = (-m * u * r + m * w * pp - mzg * q * r - mxg * pp * q + p->Yuv * u * v
         + p->Yvv * v * fabs(v) + p->Yur * u * r + p->Yrr * r * fabs(r) + p->Ywp * w * pp
         + p->Ypq * pp * q + WB * ctsf + p->Yud * uu * dr);
    K = (p->Kpp * pp * fabs(pp) - p->zGWB * ctsf + p->Kprop - p->Izz_Iyy * q * r
         - mzg * w * pp + mzg * u * r);
    N = (p->Nuv * u * v + p->Nvv * v * fabs(v) + p->Nur * u * r + p->Nrr * r * fabs(r)
         + p->Nwp * w * pp + p->Npq * pp * q - p->Iyy_Ixx * pp * q - mxg * u * r
         + mxg * w * pp + p->xGW * ctsf + p->Nud * uu * dr);
    o[7] = p->inv[0] * Y + p->inv[1] * K + p->inv[2] * N;
    o[9] = p->inv[3] * Y + p->inv[4] * K + p->inv[5] * N;
    o[11] = p->inv[6] * Y + p->inv[7] * K + p->inv[8] * N;
    de_dot = p->lam_e > 0 ? (ce - de) / p->lam_e : 0.0;
    if (de_dot > p->rate_limit) {
        de_dot = p->rate_limit;
    } else if (de_dot < -p->rate_limit) {
        de_dot = -p->rate_limit;
    }
    dr_dot = p->lam_r > 0 ? (cr - dr) / p->lam_r : 0.0;
    if (dr_dot > p->rate_limit) {
        dr_dot = p->rate_limit;
    } else if (dr_dot < -p->rate_limit) {
        dr_dot = -p->rate_limit;
    }
    cp = cos(ps);
    sp = sin(ps);
    if (p->current_kind != AUVL3_CUR_NONE && current_at(p, t, &vx, &vy) < 0) {
        return -1;
    }
    qsrc = q * sf + r * cf;
    if (p->couple) {
        x_dot = cp * ct * u + (cp * st * sf - sp * cf) * v + (sp * sf + cp * cf * st) * w;
        y_dot = sp * ct * u + (cp * cf + sf * st * sp) * v + (st * sp * cf - cp * sf) * w;
        z_dot = -st * u + ctsf * v + ctf * w;
        th_dot = q * cf - r * sf;
    } else {
        const double hs_ = u * ct + w * st;
        x_dot = hs_ * cp - v * sp;
        y_dot = hs_ * sp + v * cp;
        z_dot = -u * st + w * ct;
        th_dot = q;
    }
    if (p->current_kind == AUVL3_CUR_WALK || vx != 0.0 || vy != 0.0) {
        x_dot += vx;
        y_dot += vy;
    }
    if (ct == 0.0) {
        return AUVL3_END_ZERODIV;
    }
    o[0] = x_dot;
    o[1] = y_dot;
    o[2] = z_dot;
    o[3] = pp + qsrc * (st / ct);
    o[4] = th_dot;
    o[5] = qsrc / ct;
    o[6] = 0.0;
    o[8] = w_dot;
    o[10] = q_dot;
    o[12] = de_dot;
    o[13] = dr_dot;
    return 0;
}

/* Plant6.clamp_command of one pair */
static double clamp6(const auvl_spec3 *p, double c, double lim)
{
    if (!isfinite(c)) {
        return 0.0;
    }
    if (p->fin_limit) {
        return c > lim ? lim : (c < -lim ? -lim : c);
    }
    return c;
}

/* Plant6._advance without fin_end: RK4 over h in n_sub substeps, the commands held; the water
 * surface holds z at 0. Returns rhs6's error (0: none). */
static int advance6(const auvl_spec3 *p, double t, double y[14], double dc_e, double dc_r)
{
    const double ce = clamp6(p, dc_e, p->fin_max), cr = clamp6(p, dc_r, p->rudder_max);
    const double hs = p->hs, hh = 0.5 * hs, h6 = hs / 6.0;
    double a[14], b[14], c[14], d[14], tmp[14];
    int i, j, e;
    if (p->lam_e <= 0) {
        y[12] = ce;
    }
    if (p->lam_r <= 0) {
        y[13] = cr;
    }
    for (i = 0; i < p->n_sub; i++) {
        const double ti = t + (double)i * hs;
        if ((e = rhs6(p, ti, y, ce, cr, a)) != 0) {
            return e;
        }
        for (j = 0; j < 14; j++) {
            tmp[j] = y[j] + hh * a[j];
        }
        if ((e = rhs6(p, ti + hh, tmp, ce, cr, b)) != 0) {
            return e;
        }
        for (j = 0; j < 14; j++) {
            tmp[j] = y[j] + hh * b[j];
        }
        if ((e = rhs6(p, ti + hh, tmp, ce, cr, c)) != 0) {
            return e;
        }
        for (j = 0; j < 14; j++) {
            tmp[j] = y[j] + hs * c[j];
        }
        if ((e = rhs6(p, ti + hs, tmp, ce, cr, d)) != 0) {
            return e;
        }
        for (j = 0; j < 14; j++) {
            y[j] = y[j] + h6 * (a[j] + 2.0 * b[j] + 2.0 * c[j] + d[j]);
        }
        if (y[2] < 0.0) { /* the water surface: the vehicle broaches and stays at z = 0 */
            y[2] = 0.0;
        }
    }
    if (p->lam_e <= 0) {
        y[12] = ce;
    }
    if (p->lam_r <= 0) {
        y[13] = cr;
    }
    return 0;
}

/* Plant6.ground_velocity: (u, v, w) + the current rotated into the body (R^T (vx, vy, 0)) */
static int ground_velocity(const auvl_spec3 *p, double t, const double s[14], double vg[3])
{
    double vx, vy, cf, sf, ct, st, cp, sp;
    const double vz = 0.0;
    if (p->current_kind == AUVL3_CUR_NONE) {
        vg[0] = s[6];
        vg[1] = s[7];
        vg[2] = s[8];
        return 0;
    }
    if (current_at(p, t, &vx, &vy) < 0) {
        return -1;
    }
    cf = cos(s[3]);
    sf = sin(s[3]);
    ct = cos(s[4]);
    st = sin(s[4]);
    cp = cos(s[5]);
    sp = sin(s[5]);
    vg[0] = s[6] + (cp * ct * vx + sp * ct * vy - st * vz);
    vg[1] = s[7] + ((cp * st * sf - sp * cf) * vx + (cp * cf + sp * st * sf) * vy + ct * sf * vz);
    vg[2] = s[8] + ((sp * sf + cp * cf * st) * vx + (sp * st * cf - cp * sf) * vy + ct * cf * vz);
    return 0;
}

/* ---- the seabed b(x, y) (sim_plant.models.seabed2d) ---- */

/* bisect.bisect_right(a[0..n), x): the number of a[i] <= x (NaN: n, as Python's) */
static int bisect_right_(const double *a, int n, double x)
{
    int lo = 0, hi = n;
    while (lo < hi) {
        const int mid = (lo + hi) / 2;
        if (x < a[mid]) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    return lo;
}

/* bisect.bisect_left(a[0..n), x): the number of a[i] < x */
static int bisect_left_(const double *a, int n, double x)
{
    int lo = 0, hi = n;
    while (lo < hi) {
        const int mid = (lo + hi) / 2;
        if (a[mid] < x) {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    return lo;
}

/* GridDepths.__call__: bilinear in the cell, constant beyond the edges (its .array at one point
 * is the same operations: searchsorted "right" is bisect_right, np.clip is min(max())) */
static double grid_depth(const auvl_spec3 *p, double x, double y)
{
    const double *xs = p->sb3_xs, *ys = p->sb3_ys, *r0, *r1;
    const int nx = p->sb3_nx, ny = p->sb3_ny;
    int i = bisect_right_(xs, nx, x) - 1, j = bisect_right_(ys, ny, y) - 1;
    double tx, ty;
    i = i < 0 ? 0 : i; /* min(max(i, 0), n - 2) */
    i = i > nx - 2 ? nx - 2 : i;
    j = j < 0 ? 0 : j;
    j = j > ny - 2 ? ny - 2 : j;
    tx = (x - xs[i]) / (xs[i + 1] - xs[i]);
    tx = 0.0 > tx ? 0.0 : tx; /* min(max(tx, 0.0), 1.0), Python's max / min */
    tx = 1.0 < tx ? 1.0 : tx;
    ty = (y - ys[j]) / (ys[j + 1] - ys[j]);
    ty = 0.0 > ty ? 0.0 : ty;
    ty = 1.0 < ty ? 1.0 : ty;
    r0 = p->sb3_d + (int64_t)i * ny;
    r1 = r0 + ny;
    return ((1.0 - tx) * ((1.0 - ty) * r0[j] + ty * r0[j + 1])
            + tx * ((1.0 - ty) * r1[j] + ty * r1[j + 1]));
}

/* PlaneWaves.__call__ (its .array adds the components in the same order from the mean) */
static double waves_depth(const auvl_spec3 *p, double x, double y)
{
    double s = p->sb3_mean;
    int i;
    for (i = 0; i < p->sb3_n; i++) {
        s += p->sb3_amp[i] * sin(p->sb3_kx[i] * x + p->sb3_ky[i] * y + p->sb3_ph[i]);
    }
    return s;
}

/* Seabed2D.depth: b(x, y) [m] (a profile: the vertical spec's b(x); NaN: no seabed) */
static double depth3(const auvl_spec3 *p, const auvl_spec *v, double x, double y)
{
    switch (p->sb3_kind) {
    case AUVL3_SB_GRID:
        return grid_depth(p, x, y);
    case AUVL3_SB_WAVES:
        return waves_depth(p, x, y);
    default:
        return auvl_seabed_depth(v, x);
    }
}

static int has_seabed3(const auvl_spec3 *p, const auvl_spec *v)
{
    return p->sb3_kind != AUVL3_SB_PROFILE || v->seabed_kind != AUVL_SB_NONE;
}

/* ---- the range beams in 3-D (sim_plant.models.rangers3) ---- */

typedef struct {
    const auvl_spec3 *p3;
    double x, y, z, phi, theta, psi;
} pose3_t;

/* rangers3._refine3 */
static double refine3(const auvl_spec3 *p, const auvl_spec *v, double x, double y, double z,
                      double dx, double dy, double dz, double lo, double g_lo, double hi,
                      double g_hi)
{
    while (hi - lo > 1e-4) {
        const double mid = 0.5 * (lo + hi);
        const double g = z + dz * mid - depth3(p, v, x + dx * mid, y + dy * mid);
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

/* The crossings of one grid axis (rangers3._crossings): the axis values strictly between p0
 * and p0 + d r_max, as ranges (a - p0) / d, increasing: (*i0, *nc) and the direction give
 * them; *nc 0: none (or d == 0). */
static void axis_crossings(const double *a, int n, double p0, double d, double r_max, int *i0,
                           int *nc)
{
    double p_end, lo, hi;
    int first, last;
    *i0 = 0;
    *nc = 0;
    if (d == 0.0) {
        return;
    }
    p_end = p0 + d * r_max;
    lo = d > 0 ? p0 : p_end;
    hi = d > 0 ? p_end : p0;
    first = bisect_right_(a, n, lo); /* a > lo */
    last = bisect_left_(a, n, hi);   /* a < hi: before it */
    if (last > first) {
        *i0 = first;
        *nc = last - first;
    }
}

/* the k-th crossing, in increasing range, of the axis a's (i0, nc) run */
static double crossing_at(const double *a, int i0, int nc, int k, double p0, double d)
{
    const int kk = d > 0 ? i0 + k : i0 + nc - 1 - k;
    return (a[kk] - p0) / d;
}

/* a ray of the 3-D march over the plane waves: from (x, y, z) along (dx, dy, dz) */
typedef struct {
    const auvl_spec3 *p;
    double x, y, z, dx, dy, dz;
} ray3_t;

/* g(r) of a 3-D ray over the plane waves */
static double ray3_waves_g(const void *ray, double r)
{
    const ray3_t *q = (const ray3_t *)ray;
    return q->z + q->dz * r - waves_depth(q->p, q->x + q->dx * r, q->y + q->dy * r);
}

/* rangers3.cast3 over a grid or the plane waves: the march (its grid merged with the grid
 * lines crossed, np.union1d), the first bracket refined (refine3). NaN for None, -1 when the
 * scratch is too small. Over the plane waves the march skips the points where g is certainly
 * negative (march_bounded): |d b / d r| <= sum_i |a_i (kx_i dx + ky_i dy)|. */
static double cast3_field(const auvl_spec3 *p, const auvl_spec *v, int b, double x, double y,
                          double z, double b0, double dx, double dy, double dz)
{
    const double *grid = v->beam_grid[b];
    int n = v->beam_ngrid[b], i;
    double g_prev = z - b0, r_prev = 0.0;
    if (p->sb3_kind == AUVL3_SB_GRID) {
        const double r_max = v->beam_rmax[b];
        int ix0, nxc, iy0, nyc;
        axis_crossings(p->sb3_xs, p->sb3_nx, x, dx, r_max, &ix0, &nxc);
        axis_crossings(p->sb3_ys, p->sb3_ny, y, dy, r_max, &iy0, &nyc);
        if (nxc + nyc > 0) {
            int ia = 0, ib = 0, ic = 0, m = 0;
            double *out = p->march3;
            if ((int64_t)n + nxc + nyc > p->march3_cap) {
                return -1.0; /* a defect of loop3.py */
            }
            while (ia < n || ib < nxc || ic < nyc) {
                const double va = ia < n ? grid[ia] : (double)INFINITY;
                const double vb = ib < nxc ? crossing_at(p->sb3_xs, ix0, nxc, ib, x, dx)
                                           : (double)INFINITY;
                const double vc = ic < nyc ? crossing_at(p->sb3_ys, iy0, nyc, ic, y, dy)
                                           : (double)INFINITY;
                double w;
                if (ia < n && va <= vb && va <= vc) {
                    w = va;
                    ia++;
                } else if (ib < nxc && vb <= vc) {
                    w = vb;
                    ib++;
                } else {
                    w = vc;
                    ic++;
                }
                if (m == 0 || w != out[m - 1]) {
                    out[m++] = w;
                }
            }
            grid = out;
            n = m;
        }
        for (i = 1; i < n; i++) {
            const double r = grid[i];
            const double g = z + dz * r - grid_depth(p, x + dx * r, y + dy * r);
            if (g >= 0.0) {
                return refine3(p, v, x, y, z, dx, dy, dz, r_prev, g_prev, r, g);
            }
            r_prev = r;
            g_prev = g;
        }
        return NAN_;
    }
    {
        const ray3_t ray = {p, x, y, z, dx, dy, dz};
        double lip = 0.0, br[4];
        for (i = 0; i < p->sb3_n; i++) {
            lip += fabs(p->sb3_amp[i] * (p->sb3_kx[i] * dx + p->sb3_ky[i] * dy));
        }
        if (!march_bounded(grid, n, g_prev, (dz + lip) * (1.0 + 1e-12) + 1e-300, ray3_waves_g,
                           &ray, br)) {
            return NAN_;
        }
        return refine3(p, v, x, y, z, dx, dy, dz, br[0], br[1], br[2], br[3]);
    }
}

/* rangers3.cast3: the slant range [m] of beam b from the whole pose (NaN for None; < 0: a
 * scratch too small), the direction of beam_direction3 (roll, then pitch, then yaw) */
static double cast3(const auvl_spec *v, int b, const void *ctx)
{
    const pose3_t *q = (const pose3_t *)ctx;
    const auvl_spec3 *p = q->p3;
    const double x = q->x, y = q->y, z = q->z;
    const double b0 = depth3(p, v, x, y);
    const double fwd = v->beam_fwd[b], stbd = p->beam_stbd[b], cb = v->beam_cb[b];
    double sf, cf, vy, vz, st, ct, vx, dz, sp, cp, dx, dy;
    if (z >= b0) {
        return 0.0;
    }
    sf = sin(q->phi);
    cf = cos(q->phi);
    vy = cf * stbd - sf * cb;
    vz = sf * stbd + cf * cb;
    st = sin(q->theta);
    ct = cos(q->theta);
    vx = ct * fwd + st * vz;
    dz = -st * fwd + ct * vz;
    sp = sin(q->psi);
    cp = cos(q->psi);
    dx = cp * vx - sp * vy;
    dy = sp * vx + cp * vy;
    if (dz < 0.0) {
        return NAN_;
    }
    if (p->sb3_kind == AUVL3_SB_PROFILE) { /* b(x, y) = b(x): rangers.cast's march */
        return cast_ray(v, b, x, z, b0, dx, dz);
    }
    return cast3_field(p, v, b, x, y, z, b0, dx, dy, dz);
}

AUVL_API int64_t auvl_abi3(void)
{
    return (int64_t)sizeof(auvl_spec3);
}

AUVL_API int32_t auvl_run3(const auvl_spec3 *p, const auvl_spec *v, const auv_config *cfg_v,
                           auv_state *st_v, const auv_config *cfg_h, auv_state *st_h,
                           double *log, double *state3, auvl_result *res)
{
    double y[14], vg[3];
    double psi_u = NAN_, xi_st = NAN_, h_w1 = 0.0, pre_w[3] = {0.0, 0.0, 0.0};
    auv_diag lasth;
    int has_h = 0, c, has_sb;
    double b_next = NAN_; /* b(x, y) after the last step (its contact check's) */
    vcyc_t vc;
    rng_t rs;
    auvl_spec vv; /* the vertical spec of the step (SB_ALT_M: its leg's) */
    auv_ranges rng;
    auvl_lat lat;
    const auv_hpath *hp;
    int64_t k;
    const int64_t n = p ? p->n_steps : 0;
    const double h = p ? p->h : 0.0;
    if (!p || !v || !cfg_v || !st_v || !cfg_h || !st_h || !log || !state3 || !res
        || p->n_sub < 1 || cfg_h->path.user == NULL || (p->n_alt > 0 && (!p->alt_s || !p->alt_m
                                                                      || !p->alt_cfg))) {
        if (res) {
            res->end = AUVL_END_ARG;
        }
        return AUVL_END_ARG;
    }
    hp = (const auv_hpath *)cfg_h->path.user;
    memset(res, 0, sizeof *res);
    memset(&lasth, 0, sizeof lasth);
    memset(&lat, 0, sizeof lat);
    vcycle_init(&vc);
    memset(&rs, 0, sizeof rs);
    vv = *v;
    has_sb = has_seabed3(p, v);
    memset(&rng, 0, sizeof rng);
    for (c = 0; c < AUV_SB_N_BEAMS; c++) {
        rng.r[c] = NAN_;
    }
    rng.fwd_r = NAN_;
    lat.fs_roll_rad = p->fs_roll_rad;
    lat.fs_xtrack_m = p->fs_xtrack_m;
    lat.act_env = p->act_env;
    lat.act_mis = p->act_mis;
    lat.mission_hold = p->hold;
    memcpy(y, p->x0, sizeof y);
    res->end = AUVL_END_DURATION;
    for (k = 0; k < n; k++) {
        const double t = (double)k * h;
        double *row = log + k * AUVL3_N_COLS;
        const double mx = y[0], my = y[1], mpsi = y[5];
        double s_h, psi_new, xi, rud, h_status, cmd, lat2, xi_t, ye_t, ze, ve;
        auv_measurement mh, mv;
        auv_output oh;
        const auv_config *cfg_k = cfg_v;
        int sh, act, e, only_end, i;
        if (ground_velocity(p, t, y, vg) < 0) {
            res->end = AUVL_END_ARG;
            res->rows = k;
            return AUVL_END_ARG;
        }
        /* the range readings of this tick (run3: rangers3.stream3 at the true pose, through
         * the link's encoding into the collector) */
        if (v->sb_enable && v->has_rangers) {
            const pose3_t pose = {p, y[0], y[1], y[2], y[3], y[4], y[5]};
            if (ranges_step(&vv, &rs, t, cast3, &pose, &rng) < 0) {
                res->end = AUVL_END_ARG;
                res->rows = k;
                return AUVL_END_ARG;
            }
            count_fwd(res, &rng);
        }
        /* cycle3: the horizontal step (core3d.horizontal_step) */
        s_h = st_h->s;
        if (p->n_alt > 0) { /* the leg of the virtual target's s before the step */
            const int jj = bisect_right_(p->alt_s, (int)(p->n_alt - 1), s_h);
            cfg_k = p->alt_cfg[jj];
            vv.sb_alt_m = p->alt_m[jj];
            if (p->alt_k) {
                p->alt_k[k] = jj;
            }
        }
        psi_new = isfinite(mpsi) ? auv_unwrap(psi_u, mpsi) : mpsi;
        mh.t = t;
        mh.x = mx;
        mh.z = my;
        mh.theta = -psi_new;
        mh.u = vg[0];
        mh.w = vg[1];
        mh.q = -y[11];
        if (p->h_fuzzy) {
            w_norms(st_h, p->h_n_rules, pre_w);
        }
        sh = auv_step(cfg_h, st_h, &mh, &oh);
        if (sh < 0) {
            res->end = AUVL_END_ARG;
            res->rows = k;
            return AUVL_END_ARG;
        }
        if (isfinite(mx) && isfinite(my)) {
            if (sh == AUV_STATUS_OK) { /* the guidance's own path point at s_h */
                const auv_guidance *g = &oh.diag.g;
                const double cd = cos(g->v_d), sd = sin(g->v_d);
                xi = s_h + ((mx - g->x_d) * cd - (my - g->z_d) * sd);
            } else {
                xi = auv_along_track(hp, s_h, mx, my);
            }
        } else {
            xi = xi_st;
        }
        if (sh == AUV_STATUS_OK) {
            psi_u = psi_new;
            lasth = oh.diag;
            h_w1 = pre_w[1];
            has_h = 1;
        }
        xi_st = xi;
        rud = -oh.delta_c;
        h_status = (double)sh;
        /* the vertical cycle over xi, its supervisor told the horizontal plane's view */
        mv.t = t;
        mv.x = xi;
        mv.z = y[2];
        mv.theta = y[4];
        mv.u = vg[0];
        mv.w = vg[2];
        mv.q = y[10];
        lat.phi = y[3];
        lat.y_e = has_h ? lasth.g.z_e : 0.0;
        lat.mission_end = s_h >= p->end_s;
        if (vcycle(&vv, cfg_k, st_v, &vc, res, k, &mv, &rng, &lat, y[12], &cmd, &act, row) < 0) {
            res->end = AUVL_END_ARG;
            res->rows = k;
            return AUVL_END_ARG;
        }
        /* the rudder: neutral under any action but the mission's end alone */
        only_end = vc.sup.active[7];
        for (i = 0; i < AUVL_N_TRIG; i++) {
            if (i != 7 && vc.sup.active[i]) {
                only_end = 0;
            }
        }
        if (act == 3 || (act != 0 && !only_end)) {
            rud = 0.0;
        }
        if (!isfinite(rud)) {
            rud = 0.0;
        }
        /* the row: cycle3's, then with_truth3 */
        lat2 = psi_u == psi_u ? psi_u : mpsi;
        row[67] = my;
        row[68] = y[3];
        row[69] = lat2;
        row[70] = vg[1];
        row[71] = y[9];
        row[72] = y[11];
        row[45] = y[1];
        row[46] = y[3];
        row[47] = lat2 == lat2 ? lat2 + auv_wrap_pi(y[5] - lat2) : y[5];
        row[48] = vg[1];
        row[49] = y[9];
        row[50] = y[11];
        row[51] = y[13];
        row[52] = rud;
        row[53] = xi;
        if (has_h) {
            const auv_guidance *g = &lasth.g;
            row[54] = g->z_e;
            row[55] = -g->v_e;
            row[56] = -g->q_d;
            row[57] = -g->q_e;
            row[58] = s_h;
            row[59] = g->x_d;
            row[60] = g->z_d;
            row[61] = (double)hp->seg[auv_hpath_locate(hp, s_h)].label;
            row[62] = lasth.saturated ? 1.0 : 0.0;
            row[63] = h_status;
            row[64] = -lasth.delta_ca;
            row[65] = lasth.E_hat;
            row[66] = h_w1;
            xi_t = auv_along_track(hp, s_h, y[0], y[1]);
            {
                auv_guidance gt;
                auv_guidance_eval(&cfg_h->path, s_h, y[0], y[1], -y[5], vg[0], vg[1], 0.0, 0.0,
                                  0.0, 0.0, 0.0, 1.0, 1e-3, &gt);
                ye_t = gt.z_e;
            }
        } else {
            for (i = 54; i < 67; i++) {
                row[i] = NAN_;
            }
            xi_t = ye_t = NAN_;
        }
        row[73] = ye_t;
        row[74] = xi_t;
        if (v->truth_path) {
            auv_guidance gt;
            auv_guidance_eval(&cfg_v->path, row[12], xi_t, y[2], y[4], vg[0], vg[2], 0.0, 0.0,
                              0.0, 0.0, 0.0, 1.0, 1e-3, &gt);
            ze = gt.z_e;
            ve = gt.v_e;
        } else if (row[29] == row[29] && row[30] == row[30] && row[31] == row[31]) {
            const double cd = cos(row[31]), sd = sin(row[31]);
            ze = (xi_t - row[29]) * sd + (y[2] - row[30]) * cd;
            ve = auv_wrap_pi(y[4] - atan2(vg[2], vg[0]) - row[31]);
        } else {
            ze = ve = NAN_;
        }
        row[36] = mx; /* x_meas: the north position the cycle's row carries */
        row[37] = row[2];
        row[38] = row[3];
        row[39] = row[4];
        row[40] = row[5];
        row[1] = y[0];
        row[2] = y[2];
        row[3] = y[4];
        row[4] = vg[2];
        row[5] = y[10];
        row[6] = y[12];
        if (row[14] == row[14]) {
            row[13] = vg[0];
        }
        row[41] = ze;
        row[42] = ve;
        if (has_sb) { /* Seabed2D.depth(x, y): the contact check's of the last step, same state */
            row[43] = k > 0 ? b_next : depth3(p, v, y[0], y[1]);
            row[44] = row[43] - y[2];
        } else {
            row[43] = row[44] = NAN_;
        }
        /* the plant over [t, t + h] (Plant6.advance) */
        e = advance6(p, t, y, cmd, rud);
        res->rows = k + 1;
        if (e < 0) {
            res->end = AUVL_END_ARG;
            return AUVL_END_ARG;
        }
        if (e > 0) {
            res->end = e;
            res->t_end = t;
            break;
        }
        for (c = 0; c < 14; c++) {
            if (!(y[c] >= -AUVL_STATE_MAX && y[c] <= AUVL_STATE_MAX)) {
                res->end = AUVL_END_DIVERGED;
                break;
            }
        }
        if (res->end == AUVL_END_DIVERGED) {
            res->t_end = t + h;
            break;
        }
        if (has_sb) {
            b_next = depth3(p, v, y[0], y[1]);
        }
        if (has_sb && y[2] + v->clearance >= b_next) { /* seabed2d.contact2d */
            res->end = AUVL_END_COLLISION;
            res->t_end = (double)(k + 1) * h;
            break;
        }
    }
    memcpy(state3, y, sizeof y);
    memcpy(res->state, y, sizeof res->state);
    res->rejected = st_v->rejected + st_h->rejected;
    res->nonfinite = st_v->nonfinite + st_h->nonfinite;
    res->has_sb = st_v->has_sb ? 1 : 0;
    res->sb_accepted = st_v->sb.accepted;
    for (c = 0; c < AUV_SB_N_REJECT; c++) {
        res->sb_rejected[c] = st_v->sb.rejected[c];
    }
    return res->end;
}
