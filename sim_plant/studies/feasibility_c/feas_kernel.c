/* The heave zero dynamics of sim_plant/studies/feasibility.py, integrated in C (issue 26).
 *
 * The same operations, in the same order, as trim_profile's numpy loop (_w_dot, f_w, dw_ds and
 * the RK4 in s), one frozen value of d(t) at a time (numpy's rows are independent). Compiled
 * with -ffp-contract=off and without -ffast-math, so that +, -, *, /, sqrt and fabs round as
 * numpy's do; cos and atan2 are libm's (see feasibility.py for where numpy's differ).
 *
 * Units: w [m/s], s [unit s], ds [unit s], dist_w [m/s^2].
 */
#include <math.h>

#define FEAS_ABI 1

/* The vehicle's coefficients of (3), in this order (feasibility._COEF_NAMES). */
enum { C_U, C_M, C_ZG, C_ZUQ, C_ZUW, C_ZWW, C_ZQQ, C_WB, C_ZWDOT, C_N };

int feas_abi(void) { return FEAS_ABI; }

/* f_w of (3) [m/s^2], as feasibility.f_w: left-to-right sums of left-to-right products. */
static double f_w(const double *c, double w, double q, double theta, double dist)
{
    const double m = c[C_M], u = c[C_U];
    double num = m * c[C_ZG] * q * q + m * u * q + c[C_ZUQ] * u * q + c[C_ZUW] * u * w
                 + c[C_ZWW] * w * fabs(w) + c[C_ZQQ] * q * fabs(q) + c[C_WB] * cos(theta);
    return num / (m - c[C_ZWDOT]) + dist;
}

/* dw/ds on the path: feasibility._w_dot's w_dot (3 Newton steps) times |p_d'| / V. */
static double dw_ds(const double *c, double w, double v_d, double kappa, double norm,
                    double dist)
{
    const double u = c[C_U], m = c[C_M];
    const double V2 = u * u + w * w;
    const double V = sqrt(V2);
    const double theta = v_d + atan2(w, u);
    const double q0 = kappa * V;
    const double k_q = u / V2;
    double wd = 0.0;
    for (int it = 0; it < 3; ++it) {
        const double q = q0 + k_q * wd;
        const double g = f_w(c, w, q, theta, dist) - wd;
        const double dg = (2.0 * m * c[C_ZG] * q + (m + c[C_ZUQ]) * u
                           + 2.0 * c[C_ZQQ] * fabs(q)) * k_q / (m - c[C_ZWDOT]) - 1.0;
        wd = wd - g / dg;
    }
    return wd * norm / sqrt(u * u + w * w);
}

/* RK4 in s over `loops` periods of n_s steps from w = 0, for each of the n_d values of
 * dist_w; the w at the start of each step of period `capture` goes into ws[j * n_s + i].
 * full, half: (v_d, kappa, |p_d'|) at s_i and s_i + ds / 2, n_s x 3 row-major.
 * w_end[j]: w after the last step. Returns 0, or -1 on bad sizes. */
int feas_rk4(const double *coef, int n_d, const double *dist_w, int n_s, int loops,
             int capture, double ds, const double *full, const double *half, double *ws,
             double *w_end)
{
    if (n_d < 1 || n_s < 1 || loops < 0)
        return -1;
    const double h2 = 0.5 * ds, h6 = ds / 6.0;
    for (int j = 0; j < n_d; ++j) {
        const double dist = dist_w[j];
        double w = 0.0;
        for (int p = 0; p < loops; ++p) {
            for (int i = 0; i < n_s; ++i) {
                if (p == capture)
                    ws[j * n_s + i] = w;
                const double *g0 = full + 3 * i, *gh = half + 3 * i;
                const double *g1 = full + 3 * ((i + 1) % n_s);
                const double k1 = dw_ds(coef, w, g0[0], g0[1], g0[2], dist);
                const double k2 = dw_ds(coef, w + h2 * k1, gh[0], gh[1], gh[2], dist);
                const double k3 = dw_ds(coef, w + h2 * k2, gh[0], gh[1], gh[2], dist);
                const double k4 = dw_ds(coef, w + ds * k3, g1[0], g1[1], g1[2], dist);
                w = w + h6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            }
        }
        w_end[j] = w;
    }
    return 0;
}
