/* Paths (path.py), path frame (5)(6) and LOS guidance (7)-(13) (guidance.py), statement by
 * statement in the order of operations of the Python reference. */
#include <float.h>
#include "auv_internal.h"
#include "auv_brake.h"

#define AUV_TWO_PI (AUV_R(2.0) * AUV_PI) /* _TWO_PI = 2.0 * math.pi */

/* Python's truth value of a float: nonzero or NaN (written without == for -Wfloat-equal). */
static int auv_truthy(auv_real x) { return !(x >= AUV_R(0.0) && x <= AUV_R(0.0)); }

#ifdef AUV_REAL_FLOAT
/* fmodf(x, y) for a positive normal y (here 2 pi), exactly as libm's: the remainder is
 * representable, so this is the same value for every x (NaN for an infinite or NaN x, the
 * signed zero of x for an exact multiple), by the binary long division of the significands
 * that fdlibm's __ieee754_fmodf does too; without libm's fmodf and its errno wrapper in the
 * firmware image. */
static float auv_fmodf(float x, float y)
{
    union {
        float f;
        uint32_t i;
    } ux, uy;
    uint32_t sx, mx, my;
    int ex, ey;
    ux.f = x;
    uy.f = y;
    sx = ux.i & 0x80000000u;
    ux.i ^= sx; /* |x| */
    if (ux.i >= 0x7f800000u) {
        return (x * y) / (x * y); /* x infinite or NaN: NaN, as fdlibm */
    }
    if (ux.i < uy.i) {
        return x; /* |x| < y (zeros and subnormals included) */
    }
    ex = (int)(ux.i >> 23); /* |x| >= y, both normal */
    ey = (int)(uy.i >> 23);
    mx = (ux.i & 0x007fffffu) | 0x00800000u;
    my = (uy.i & 0x007fffffu) | 0x00800000u;
    for (; ex > ey; ex--) { /* mx * 2^(ex - ey) mod my, one bit at a time */
        if (mx >= my) {
            mx -= my;
        }
        mx <<= 1;
    }
    if (mx >= my) {
        mx -= my;
    }
    if (mx == 0u) {
        ux.i = sx; /* the signed zero of x */
        return ux.f;
    }
    while (mx < 0x00800000u) { /* normalise */
        mx <<= 1;
        ex--;
    }
    if (ex > 0) {
        ux.i = ((uint32_t)ex << 23) | (mx & 0x007fffffu);
    } else {
        ux.i = mx >> (1 - ex); /* subnormal: the bits shifted out are zero */
    }
    ux.i |= sx;
    return ux.f;
}
#undef R_FMOD
#define R_FMOD auv_fmodf
#endif

auv_real auv_wrap_pi(auv_real a)
{
    const auv_real wx = AUV_TWO_PI;
    auv_real mod;
    if (-AUV_PI <= a && a < AUV_PI) {
        return a;
    }
    /* (a + pi) % 2pi - pi with CPython's float_rem: fmod, then the sign of the divisor */
    mod = R_FMOD(a + AUV_PI, wx);
    if (auv_truthy(mod)) {
        if ((wx < AUV_R(0.0)) != (mod < AUV_R(0.0))) {
            mod += wx;
        }
    } else {
        mod = R_COPYSIGN(AUV_R(0.0), wx);
    }
    return mod - AUV_PI;
}

auv_real auv_sinc(auv_real x)
{
    if (R_FABS(x) < AUV_R(1e-4)) {
        return AUV_R(1.0) - x * x / AUV_R(6.0);
    }
    return R_SIN(x) / x;
}

#ifdef AUV_REAL_FLOAT
auv_real auv_hypot(auv_real x, auv_real y) { return R_HYPOT(x, y); }
#else
/* CPython's math.hypot (vector_norm of Modules/mathmodule.c) for two coordinates: lossless
 * power-of-two scaling, exact squares (Veltkamp/Dekker split), compensated sums and a
 * differential correction of the square root. Not libm's hypot, whose last bit differs. */
static double auv_vector_norm2(double a, double b, double max)
{
    const double T27 = 134217729.0; /* 2**27 + 1 */
    double vec[2];
    double x, t, hi, lo, old, h, scale;
    double csum = 1.0, frac1 = 0.0, frac2 = 0.0, frac3 = 0.0;
    int max_e, i;
    vec[0] = a;
    vec[1] = b;
    (void)frexp(max, &max_e);
    if (max_e < -1023) {
        /* ldexp(1.0, -max_e) would overflow: make subnormals normal first */
        return DBL_MIN * auv_vector_norm2(a / DBL_MIN, b / DBL_MIN, max / DBL_MIN);
    }
    scale = ldexp(1.0, -max_e);
    for (i = 0; i < 2; i++) {
        x = vec[i] * scale;
        t = x * T27;
        hi = t - (t - x);
        lo = x - hi;
        x = hi * hi;
        old = csum;
        csum += x;
        frac1 += (old - csum) + x;
        x = 2.0 * hi * lo;
        old = csum;
        csum += x;
        frac2 += (old - csum) + x;
        frac3 += lo * lo;
    }
    h = sqrt(csum - 1.0 + (frac1 + frac2 + frac3));
    x = h;
    t = x * T27;
    hi = t - (t - x);
    lo = x - hi;
    x = -hi * hi;
    old = csum;
    csum += x;
    frac1 += (old - csum) + x;
    x = -2.0 * hi * lo;
    old = csum;
    csum += x;
    frac2 += (old - csum) + x;
    x = -lo * lo;
    old = csum;
    csum += x;
    frac3 += (old - csum) + x;
    x = csum - 1.0 + (frac1 + frac2 + frac3);
    return (h + x / (2.0 * h)) / scale;
}

auv_real auv_hypot(auv_real x, auv_real y)
{
    const double ax = fabs(x);
    const double ay = fabs(y);
    double max = 0.0;
    if (ax > max) {
        max = ax;
    }
    if (ay > max) {
        max = ay;
    }
    if (isinf(max)) {
        return max;
    }
    if (isnan(ax) || isnan(ay)) {
        return NAN;
    }
    if (!(max > 0.0)) {
        return max; /* max == 0.0 */
    }
    return auv_vector_norm2(ax, ay, max);
}
#endif

/* ---- paths ---- */
static void auv_sinusoid_derivs(const auv_path *p, auv_real s, auv_real d[6])
{
    const auv_real a = p->prm[0], z0 = p->prm[1], b = p->prm[2], omega = p->prm[3];
    const auv_real sn = R_SIN(omega * s);
    const auv_real cs = R_COS(omega * s);
    d[0] = a * s;
    d[1] = z0 + b * sn;
    d[2] = a;
    d[3] = b * omega * cs;
    d[4] = AUV_R(0.0);
    d[5] = -b * omega * omega * sn;
}

static void auv_straight_derivs(const auv_path *p, auv_real s, auv_real d[6])
{
    const auv_real x0 = p->prm[0], z0 = p->prm[1], gamma = p->prm[2];
    const auv_real c = R_COS(gamma);
    const auv_real sg = R_SIN(gamma);
    d[0] = x0 + c * s;
    d[1] = z0 - sg * s;
    d[2] = c;
    d[3] = -sg;
    d[4] = AUV_R(0.0);
    d[5] = AUV_R(0.0);
}

void auv_path_sinusoid(auv_path *p, auv_real a, auv_real z0, auv_real b, auv_real omega)
{
    p->derivs = auv_sinusoid_derivs;
    p->prm[0] = a;
    p->prm[1] = z0;
    p->prm[2] = b;
    p->prm[3] = omega;
    p->user = NULL;
}

void auv_path_sinusoid_default(auv_path *p)
{
    auv_path_sinusoid(p, AUV_PATH_SINUSOID_A, AUV_PATH_SINUSOID_Z0, AUV_PATH_SINUSOID_B,
                      AUV_PATH_SINUSOID_OMEGA);
}

void auv_path_straight(auv_path *p, auv_real x0, auv_real z0, auv_real gamma)
{
    p->derivs = auv_straight_derivs;
    p->prm[0] = x0;
    p->prm[1] = z0;
    p->prm[2] = gamma;
    p->prm[3] = AUV_R(0.0);
    p->user = NULL;
}

void auv_path_frame(const auv_path *path, auv_real s, auv_path_point *pp)
{
    auv_real d[6];
    auv_real dx, dz, ddx, ddz, n2, norm;
    path->derivs(path, s, d);
    dx = d[2];
    dz = d[3];
    ddx = d[4];
    ddz = d[5];
    n2 = dx * dx + dz * dz;
    norm = R_SQRT(n2);
    if (norm < AUV_PATH_EPS) {
        norm = AUV_PATH_EPS;
    }
    pp->x_d = d[0];
    pp->z_d = d[1];
    pp->v_d = -R_ATAN2(dz, dx);                              /* (5) */
    pp->kappa = -(dx * ddz - dz * ddx) / (norm * norm * norm); /* (6) */
    pp->norm_dp = norm;
}

/* brake_reference (guidance.py), statement by statement */
#define AUV_BRK_U_EPS AUV_R(1e-9) /* _BRK_U_EPS [m/s] */
void auv_guidance_brake(auv_real z_e, auv_real z_e_dot, auv_real U, auv_real U_dot, auv_real a,
                        auv_real v_max_deg, auv_real k, auv_real *v_v, auv_real *v_v_dot)
{
    const auv_real K = AUV_R(1.0) / k;
    const auv_real zj = a * k * k; /* |z_e| where the linear part meets the sqrt curve */
    const auv_real az = R_FABS(z_e);
    auv_real r, drdz, drdU = AUV_R(0.0), sm, rmax, rho, c, r_dot;
    if (U < AUV_BRK_U_EPS) {
        U = AUV_BRK_U_EPS;
    }
    /* |r| and its slopes on |z_e|, then the sign of z_e */
    if (az <= zj) {
        r = K * az;
        drdz = K;
    } else {
        r = R_SQRT(AUV_R(2.0) * a * (az - AUV_R(0.5) * zj));
        drdz = a / r;
    }
    sm = R_SIN(v_max_deg * (AUV_PI / AUV_R(180.0)));
    rmax = U * sm;
    if (r > rmax) {
        r = rmax;
        drdz = AUV_R(0.0);
        drdU = sm;
    }
    if (z_e < AUV_R(0.0)) {
        r = -r;
        drdU = -drdU;
    }
    rho = r / U;
    /* cos(v_v); sqrt of a negative (|rho| > 1: v_max >= 90 deg, outside the table) is NaN */
    c = R_SQRT(AUV_R(1.0) - rho * rho);
    *v_v = R_ATAN2(rho, c); /* asin(rho) */
    r_dot = drdz * z_e_dot + drdU * U_dot;
    *v_v_dot = c > AUV_R(0.0) ? (r_dot - rho * U_dot) / (U * c) : AUV_R(0.0);
}

void auv_guidance_eval(const auv_path *path, auv_real s, auv_real x, auv_real z,
                       auv_real theta, auv_real u, auv_real w, auv_real q, auv_real u_dot,
                       auv_real w_dot, auv_real k1, auv_real k2, auv_real k_los,
                       auv_real u_min, auv_guidance *g)
{
    auv_guidance_eval_brk(path, s, x, z, theta, u, w, q, u_dot, w_dot, k1, k2, k_los, u_min,
                          AUV_R(0.0), AUV_R(30.0), AUV_R(13.5), AUV_R(0.0), g);
}

void auv_guidance_eval_brk(const auv_path *path, auv_real s, auv_real x, auv_real z,
                           auv_real theta, auv_real u, auv_real w, auv_real q, auv_real u_dot,
                           auv_real w_dot, auv_real k1, auv_real k2, auv_real k_los,
                           auv_real u_min, auv_real brk_a, auv_real brk_vmax_deg,
                           auv_real brk_k, auv_real cap, auv_guidance *g)
{
    auv_path_point pp;
    auv_real U, alpha, v, dx, dz, cd, sd, x_e, z_e, v_e, s_dot, kU, v_v, sp, z_e_dot, U_dot,
        alpha_dot, v_v_dot, dv, sinc_term, q_d;
    auv_path_frame(path, s, &pp);
    U = auv_hypot(u, w);
    if (U < u_min) {
        U = u_min;
    }
    alpha = R_ATAN2(w, u);
    v = theta - alpha; /* elevation angle */
    dx = x - pp.x_d;
    dz = z - pp.z_d;
    cd = R_COS(pp.v_d);
    sd = R_SIN(pp.v_d);
    x_e = dx * cd - dz * sd;                                   /* (7) */
    z_e = dx * sd + dz * cd;                                   /* (7) */
    v_e = auv_wrap_pi(v - pp.v_d);                             /* (7) */
    s_dot = (k1 * x_e + U * R_COS(v_e)) / pp.norm_dp;          /* (10) */
    sp = s_dot * pp.norm_dp;
    z_e_dot = pp.kappa * x_e * sp - U * R_SIN(v_e);            /* (8) */
    U_dot = (u * u_dot + w * w_dot) / U;
    alpha_dot = (u * w_dot - w * u_dot) / (U * U);
    if (brk_a > AUV_R(0.0) && cap >= AUV_R(1.0)) { /* (13'), the braking-curve reference */
        auv_guidance_brake(z_e, z_e_dot, U, U_dot, brk_a, brk_vmax_deg, brk_k, &v_v, &v_v_dot);
    } else {
        kU = k_los * U;
        v_v = R_ATAN2(z_e, kU); /* (13) */
        v_v_dot = k_los * (U * z_e_dot - z_e * U_dot) / (kU * kU + z_e * z_e);
        if (brk_a > AUV_R(0.0) && cap > AUV_R(0.0)) {
            /* the capture's blend: cap x (13') + (1 - cap) x (13) */
            auv_real vb, vbd;
            auv_guidance_brake(z_e, z_e_dot, U, U_dot, brk_a, brk_vmax_deg, brk_k, &vb, &vbd);
            v_v = v_v + cap * (vb - v_v);
            v_v_dot = v_v_dot + cap * (vbd - v_v_dot);
        }
    }
    dv = v_e - v_v;
    sinc_term = z_e * U * R_COS(AUV_R(0.5) * (v_e + v_v)) * auv_sinc(AUV_R(0.5) * dv);
    q_d = v_v_dot + sinc_term - k2 * dv + alpha_dot + pp.kappa * sp; /* (11) */
    g->x_d = pp.x_d;
    g->z_d = pp.z_d;
    g->v_d = pp.v_d;
    g->kappa = pp.kappa;
    g->norm_dp = pp.norm_dp;
    g->U = U;
    g->alpha = alpha;
    g->x_e = x_e;
    g->z_e = z_e;
    g->v_e = v_e;
    g->s_dot = s_dot;
    g->v_v = v_v;
    g->z_e_dot = z_e_dot;
    g->v_v_dot = v_v_dot;
    g->alpha_dot = alpha_dot;
    g->sinc_term = sinc_term;
    g->q_d = q_d;
    g->q_e = q - q_d; /* (12) */
}
