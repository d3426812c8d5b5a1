/* The autopilot core (autopilot/core.py): configuration, initial state and the step function,
 * statement by statement in the order of operations of the Python reference. */
#include <float.h>
#include "auv_internal.h"
#include "auv_brake.h"

AUV_STATIC_ASSERT(AUV_HIST_LEN == 7, hist_len);
AUV_STATIC_ASSERT(AUV_N_W == 3, three_estimate_rows);

int8_t auv_config_init(auv_config *cfg, const auv_params *params, const auv_path *path,
                        const auv_vehicle *vehicle, auv_real disturbance_scale)
{
    auv_real ranges[6];
    const auv_real *v;
    int8_t e;
    if (cfg == NULL || params == NULL) {
        return -AUV_E_ARG;
    }
    e = auv_params_validate(params, NULL);
    if (e != AUV_OK) {
        return e;
    }
    if (!auv_isfinite(disturbance_scale)) {
        return -AUV_E_ARG;
    }
    cfg->params = *params;
    v = cfg->params.v;
    if (path == NULL) {
        auv_path_sinusoid_default(&cfg->path);
    } else {
        if (path->derivs == NULL) {
            return -AUV_E_PATH;
        }
        cfg->path = *path;
    }
    if (vehicle == NULL) {
        auv_vehicle_default(&cfg->vehicle);
    } else {
        cfg->vehicle = *vehicle;
    }
    e = auv_vehicle_check(&cfg->vehicle);
    if (e != AUV_OK) {
        return e;
    }
    /* ranges = (R_ZE, R_VE, R_QE, R_ZE, R_QE, R_QE) for (z_e, dv, q_e, x_e, w, q) */
    ranges[0] = v[AUV_P_FZ_R_ZE];
    ranges[1] = v[AUV_P_FZ_R_VE];
    ranges[2] = v[AUV_P_FZ_R_QE];
    ranges[3] = v[AUV_P_FZ_R_ZE];
    ranges[4] = v[AUV_P_FZ_R_QE];
    ranges[5] = v[AUV_P_FZ_R_QE];
    e = auv_basis_init(&cfg->basis, (int)v[AUV_P_FZ_IN_MASK], (int)v[AUV_P_FZ_N_MF], ranges);
    if (e != AUV_OK) {
        return e;
    }
    cfg->h = AUV_R(1.0) / v[AUV_P_CTRL_RATE_HZ];
    /* math.radians: x * (pi / 180) */
    cfg->dc_max = v[AUV_P_FIN_DC_MAX_DEG] * (AUV_PI / AUV_R(180.0));
    cfg->cap_bnd_rad = v[AUV_P_GUID_CAP_BND_DEG] * (AUV_PI / AUV_R(180.0));
    cfg->disturbance_scale = disturbance_scale;
    cfg->ctrl = (int)v[AUV_P_CTRL_TYPE];
    cfg->acc_est = (int)v[AUV_P_GUID_ACC_EST];
    auv_sb_config(cfg);
    return AUV_OK;
}

void auv_state_init(const auv_config *cfg, auv_state *st, auv_real s0)
{
    int i, r;
    if (st == NULL) {
        return;
    }
    st->s = s0;
    st->E_hat = AUV_R(0.0);
    st->delta_c = AUV_R(0.0);
    /* the capture (core.initial_state): armed with GUID_BRK_A > 0 on the fuzzy laws */
    st->cap = (cfg != NULL && cfg->ctrl != 0 && cfg->params.v[AUV_P_GUID_BRK_A] > AUV_R(0.0))
                  ? AUV_R(1.0) : AUV_R(0.0);
    for (i = 0; i < AUV_HIST_LEN; i++) {
        st->hist[i] = AUV_R(0.0);
    }
    for (i = 0; i < AUV_N_FLT; i++) {
        st->flt[i] = AUV_R(0.0);
    }
    st->has_hist = 0u;
    st->steps = 0u;
    st->rejected = 0u;
    st->nonfinite = 0u;
    st->has_sb = 0u; /* CoreState.sb == (): set up by the first step with SB_ENABLE */
    auv_sb_init(&st->sb, AUV_R(0.0), AUV_R(0.0));
    for (i = 0; i < AUV_N_W; i++) {
        for (r = 0; r < AUV_MAX_RULES; r++) {
            st->W[i][r] = AUV_R(0.0);
        }
    }
    if (cfg != NULL && cfg->ctrl != 0 && (int)cfg->params.v[AUV_P_ADAP_W1_PRIOR] != 0) {
        /* prior of w1 (beyond the paper): 1 / g_q(u0) of (3) in every rule; the basis sums to
         * 1, so w1^T xi = 1 / g_q, the model's inverse fin effectiveness in (21) / (33) */
        const auv_real w1 = AUV_R(1.0) / auv_vehicle_g_q(&cfg->vehicle, cfg->vehicle.u0);
        for (r = 0; r < cfg->basis.n_rules; r++) {
            st->W[1][r] = w1;
        }
    }
    if (cfg != NULL && cfg->ctrl != 0 && (int)cfg->params.v[AUV_P_ADAP_W0_PRIOR] != 0) {
        /* prior of w0 (beyond the paper): the model's level trim fin in every rule */
        for (r = 0; r < cfg->basis.n_rules; r++) {
            st->W[0][r] = cfg->w0_prior;
        }
    }
}

/* The gain schedule's factor (core.step): frac + (1 - frac) min(1, |z_e| / ze_m), ze_m > 0 */
static auv_real auv_gs_frac(auv_real az, auv_real ze_m, auv_real frac)
{
    const auv_real t = az / ze_m;
    const auv_real f = t < AUV_R(1.0) ? t : AUV_R(1.0); /* min(1.0, t) */
    return frac + (AUV_R(1.0) - frac) * f;
}

/* Rule-by-rule generation of xi without storing it. The rules come in blocks of n_mf, one rule
 * per membership of the last input (the fastest): an odometer over the other inputs' indices
 * with prefix products p[k+1] = p[k] * m[k][d[k]], p[0] = 1.0, is the block's prefix p[n_in - 1],
 * and xi_r = p[n_in - 1] * m[n_in - 1][j] for the block's j-th rule: exactly the operations of
 * fuzzy.py's Kronecker loop, with the odometer advanced once per block (not once per rule). */
typedef struct {
    int n_odo, n_mf; /* n_odo = n_in - 1: the inputs the odometer runs over */
    int d[AUV_N_FUZZY_INPUTS];
    auv_real p[AUV_N_FUZZY_INPUTS];
} auv_rule_iter;

static void auv_rule_first(auv_rule_iter *it, const auv_basis *b,
                           const auv_real m[AUV_N_FUZZY_INPUTS][AUV_MAX_MF])
{
    int k;
    it->n_odo = b->n_in - 1;
    it->n_mf = b->n_mf;
    it->p[0] = AUV_R(1.0);
    for (k = 0; k < it->n_odo; k++) {
        it->d[k] = 0;
        it->p[k + 1] = it->p[k] * m[k][0];
    }
}

/* The next block's prefix it->p[it->n_odo]. */
static void auv_rule_next(auv_rule_iter *it, const auv_real m[AUV_N_FUZZY_INPUTS][AUV_MAX_MF])
{
    int k = it->n_odo - 1;
    if (k < 0) {
        return; /* one input: one block */
    }
    while (k > 0 && it->d[k] == it->n_mf - 1) {
        it->d[k] = 0;
        k--;
    }
    it->d[k]++; /* past the last block only d[0] overflows; never read then */
    for (; k < it->n_odo; k++) {
        it->p[k + 1] = it->p[k] * m[k][it->d[k] < it->n_mf ? it->d[k] : 0];
    }
}

static int auv_finite_meas(const auv_measurement *m)
{
    return auv_isfinite(m->t) && auv_isfinite(m->x) && auv_isfinite(m->z)
        && auv_isfinite(m->theta) && auv_isfinite(m->u) && auv_isfinite(m->w)
        && auv_isfinite(m->q);
}

/* The correction of an input filter (beyond the paper): y + h / (T + h) (x - y) for T > 0, the
 * backward Euler step of T y' + y = x over the period h from y (the last output, or the
 * prediction of a complementary filter) towards the sample x. */
static auv_real auv_filter(auv_real y, auv_real x, auv_real T, auv_real h)
{
    return y + (h / (T + h)) * (x - y);
}

/* One element of the adaptive update (22) / (34): W + h (rate xi), leakage, projection; h is
 * the period of the step (cfg->h or the measured dt). */
static AUV_NOINLINE auv_real auv_w_update(auv_real w_old, auv_real h, auv_real rate, auv_real xi,
                             auv_real hs, int leak, auv_real proj)
{
    auv_real wn = w_old + h * (rate * xi);
    if (leak) {
        wn = wn - hs * w_old;
    }
    if (proj > AUV_R(0.0)) {
        /* np.clip(w, -proj, proj) (NaN stays NaN) */
        if (wn < -proj) {
            wn = -proj;
        } else if (wn > proj) {
            wn = proj;
        }
    }
    return wn;
}

/* Whether every updated estimate (auv_w_update with these rates) of the n_rules is finite
 * (Python: np.isfinite(W_new).all()), element by element. */
static int auv_w_all_finite(const auv_basis *b, const auv_state *st,
                            const auv_real mf[AUV_N_FUZZY_INPUTS][AUV_MAX_MF],
                            const auv_real rate[AUV_N_W], auv_real h, auv_real hs, int leak,
                            auv_real proj)
{
    auv_rule_iter it;
    const auv_real *ml = mf[b->n_in - 1];
    const int nm = b->n_mf;
    int r, j, i;
    auv_rule_first(&it, b, mf);
    for (r = 0; r < b->n_rules; r += nm) {
        const auv_real pb = it.p[it.n_odo];
        for (j = 0; j < nm; j++) {
            const auv_real xr = pb * ml[j];
            for (i = 0; i < AUV_N_W; i++) {
                if (!auv_isfinite(auv_w_update(st->W[i][r + j], h, rate[i], xr, hs, leak,
                                               proj))) {
                    return 0;
                }
            }
        }
        auv_rule_next(&it, mf);
    }
    return 1;
}

/* Far below the largest real: the bound of auv_w_finite. */
#ifdef AUV_REAL_FLOAT
#define AUV_W_SAFE (FLT_MAX / 16.0f)
#else
#define AUV_W_SAFE (DBL_MAX / 16.0)
#endif

/* auv_w_all_finite, without the pass over the rules when a bound proves the answer (1).
 * norm[i] is the computed |w_i| (sqrt of the computed sum of squares of row i, pass 1).
 * Proof that 1 here means every update is finite, so the result is auv_w_all_finite's:
 * - every membership checked in [0, 1] (a NaN fails the test): each xi_r is a product of such
 *   numbers from 1.0, and a rounded product of two numbers in [0, 1] is in [0, 1] (rounding is
 *   monotone and 0, 1 are representable), so 0 <= xi_r <= 1;
 * - |w| <= max(1, 2 norm[i]) <= 2 norm[i] + 1 for every element w of row i: a sum of
 *   non-negative rounded terms is at least each term (monotone rounding), a rounded w^2 >= 1 is
 *   at least w^2 (1 - u), the rounded square root loses (1 - u) again, and (1 - u)^(-3/2) < 2
 *   (u the unit roundoff); norm[i] not finite fails the bound below;
 * - so with R = |rate[i]| and H = |hs| every exact intermediate of w + h (rate xi) [- hs w] is
 *   at most W + h R + H W = W (1 + H) + h R with W = 2 norm[i] + 1, of which the computed bound
 *   below is within a factor (1 + u)^4 (non-negative terms); the computed intermediates are
 *   within (1 + u)^4 of their exact values; so each is below 2 * 2 * AUV_W_SAFE < the largest
 *   real: no overflow, every operand finite, hence no inf and no NaN (no inf - inf, no 0 inf);
 *   the projection clips a finite number to a finite one. A NaN or inf in rate, hs, h or the
 *   norms makes the bound NaN or inf and fails the test (then the exact check decides). */
static int auv_w_finite(const auv_basis *b, const auv_state *st,
                        const auv_real mf[AUV_N_FUZZY_INPUTS][AUV_MAX_MF],
                        const auv_real rate[AUV_N_W], auv_real h, auv_real hs, int leak,
                        auv_real proj, const auv_real norm[AUV_N_W])
{
    const auv_real H = AUV_R(1.0) + R_FABS(hs);
    int k, j, i, fast = 1;
    for (k = 0; k < b->n_in; k++) {
        for (j = 0; j < b->n_mf; j++) {
            if (!(mf[k][j] >= AUV_R(0.0) && mf[k][j] <= AUV_R(1.0))) {
                fast = 0;
            }
        }
    }
    for (i = 0; i < AUV_N_W; i++) {
        const auv_real bound = (AUV_R(2.0) * norm[i] + AUV_R(1.0)) * H + h * R_FABS(rate[i]);
        if (!(bound <= AUV_W_SAFE)) {
            fast = 0;
        }
    }
    return fast ? 1 : auv_w_all_finite(b, st, mf, rate, h, hs, leak, proj);
}

int8_t auv_step(const auv_config *cfg, auv_state *st, const auv_measurement *m,
                auv_output *out)
{
    if (cfg == NULL) {
        return -AUV_E_ARG;
    }
    return auv_step_dt(cfg, st, m, cfg->h, out);
}

int8_t auv_step_dt(const auv_config *cfg, auv_state *st, const auv_measurement *m, auv_real dt,
                   auv_output *out)
{
    return auv_step_rng(cfg, st, m, dt, NULL, out);
}

/* The step with the period h = dt (every h of the nominal step is this argument) and the seabed
 * inputs rng (SB_ENABLE). */
int8_t auv_step_rng(const auv_config *cfg, auv_state *st, const auv_measurement *m,
                    auv_real dt, const auv_ranges *rng, auv_output *out)
{
    const auv_real *p;
    const auv_vehicle *veh;
    auv_real h, u, x_f, z_f, th_f, w, q, T, T_x, u_dot, w_dot, dist_w = AUV_R(0.0), dist_q = AUV_R(0.0);
    auv_real q_e, k3, gs, cap, A, E_hat, comp, f_q, delta_0, delta_1A, E_sgn, delta_ca, delta_c;
    auv_real E_new, s_new, s_cur, ds;
    auv_guidance g;
    int ctrl, saturated, has_hist, ok, ok_f, ok_s, fuzzy, sb_on, sb_first = 0;
    auv_diag *dg;
    auv_path lpath;
    const auv_path *path;
    auv_sb_undo undo;

    if (cfg == NULL || st == NULL || m == NULL || out == NULL || !(dt > AUV_R(0.0))
        || !auv_isfinite(dt)) {
        return -AUV_E_ARG;
    }
    if (!auv_finite_meas(m)) {
        st->rejected++;
        out->delta_c = st->delta_c;
        out->status = AUV_STATUS_REJECTED_INPUT;
        return AUV_STATUS_REJECTED_INPUT;
    }
    p = cfg->params.v;
    h = dt; /* the period of this step: cfg->h (auv_step) or the measured one */
    veh = &cfg->vehicle;
    ctrl = cfg->ctrl;
    has_hist = st->has_hist != 0u;
    u = m->u;
    /* Input filters (beyond the paper), in this order, each off (the raw sample) at T = 0; the
     * first accepted sample initialises them (has_hist covers flt too):
     *   q:     low-pass;
     *   theta: complementary, predicted by the kinematics (1), theta_dot = q (filtered);
     *   w:     low-pass;
     *   z:     complementary, predicted by (1), z_dot = w cos(theta) - u sin(theta) (filtered
     *          theta; raw w and u: the low-passed w would lag the prediction);
     *   x:     complementary, predicted by (1), x_dot = u cos(theta) + w sin(theta) (the same).
     * The law (guidance (5)-(13), the model terms of (9), the fuzzy inputs) sees the filtered
     * x, z, theta, w, q; u stays raw. */
    x_f = m->x;
    z_f = m->z;
    th_f = m->theta;
    w = m->w;
    q = m->q;
    if (has_hist) {
        T = p[AUV_P_FLT_Q_S];
        if (T > AUV_R(0.0)) {
            q = auv_filter(st->flt[3], q, T, h);
        }
        T = p[AUV_P_FLT_TH_S];
        if (T > AUV_R(0.0)) {
            th_f = auv_filter(st->flt[1] + h * q, th_f, T, h);
        }
        T = p[AUV_P_FLT_W_S];
        if (T > AUV_R(0.0)) {
            w = auv_filter(st->flt[2], w, T, h);
        }
        T = p[AUV_P_FLT_Z_S];
        T_x = p[AUV_P_FLT_X_S];
        if (T > AUV_R(0.0) || T_x > AUV_R(0.0)) {
            const auv_real ct = R_COS(th_f), sn = R_SIN(th_f);
            if (T > AUV_R(0.0)) {
                z_f = auv_filter(st->flt[0] + h * (m->w * ct - u * sn), z_f, T, h);
            }
            if (T_x > AUV_R(0.0)) { /* as z: x_dot = u cos(theta) + w sin(theta) of (1) */
                x_f = auv_filter(st->flt[4] + h * (u * ct + m->w * sn), x_f, T_x, h);
            }
        }
    }
    /* a non-finite filter output is never committed (every later step would use it) */
    ok_f = auv_isfinite(x_f) && auv_isfinite(z_f) && auv_isfinite(th_f) && auv_isfinite(w)
           && auv_isfinite(q);
    dg = &out->diag;

    /* the online path of bottom following (SB_ENABLE; auv_seabed.c): the readings into the
     * grid, then this step's path; what it changes in st->sb is saved for a refused step */
    s_cur = st->s;
    sb_on = (int)p[AUV_P_SB_ENABLE] != 0;
    path = &cfg->path;
    dg->has_sb = sb_on;
    if (sb_on) {
        auv_sb_state *sb = &st->sb;
        sb_first = st->has_sb == 0u;
        if (sb_first) {
            s_cur = x_f;
            auv_sb_init(sb, z_f, s_cur);
        } else {
            auv_sb_save(&undo, sb);
        }
        if (rng != NULL) {
            auv_sb_update(cfg, sb, rng, m->t, x_f, z_f, th_f, u, w, q, sb_first ? NULL : &undo);
        }
        /* the flight-path angle: filtered theta, filtered w, raw u (core.step) */
        auv_sb_target(cfg, sb, rng != NULL ? rng->mode : sb->mode, s_cur, x_f, z_f,
                      th_f - R_ATAN2(w, u), &dg->sb, &lpath);
        path = &lpath;
    }

    if (ctrl == 0) {
        /* model-based: accelerations from the model (u constant) */
        auv_vehicle_disturbance(veh, m->t, cfg->disturbance_scale, &dist_w, &dist_q);
        u_dot = AUV_R(0.0);
        w_dot = auv_vehicle_f_w(veh, u, w, q, th_f, dist_w);
    } else if (cfg->acc_est == 0 && has_hist) {
        u_dot = (u - st->hist[0]) / h;
        w_dot = (w - st->hist[1]) / h;
    } else {
        u_dot = AUV_R(0.0);
        w_dot = AUV_R(0.0);
    }

    auv_guidance_eval_brk(path, s_cur, x_f, z_f, th_f, u, w, q, u_dot, w_dot,
                          p[AUV_P_GUID_K1], p[AUV_P_GUID_K2], p[AUV_P_GUID_K_LOS],
                          p[AUV_P_GUID_U_MIN], p[AUV_P_GUID_BRK_A], p[AUV_P_GUID_BRK_VMAX],
                          p[AUV_P_GUID_BRK_K_S], st->cap, &g);
    k3 = p[AUV_P_CTRL_K3];
    gs = p[AUV_P_GS_ZE_M];
    fuzzy = ctrl != 0;
    cap = st->cap;
    if (cap > AUV_R(0.0) && fuzzy) {
        /* the capture (beyond the paper; issue 27): the gains blend from the capture's (k2,
         * k3 scheduled by GS_CAP_ZE_M, GS_CAP_FRAC) to the tracking law's (GS_ZE_M, GS_K_FRAC) */
        const auv_real az = R_FABS(g.z_e);
        const auv_real gc = p[AUV_P_GS_CAP_ZE_M];
        auv_real k2t = p[AUV_P_GUID_K2], k3t = k3, k2c = p[AUV_P_GUID_CAP_K2];
        auv_real k3c = p[AUV_P_CTRL_CAP_K3], k2e;
        if (gs > AUV_R(0.0)) {
            const auv_real kf = auv_gs_frac(az, gs, p[AUV_P_GS_K_FRAC]);
            k2t = kf * k2t;
            k3t = kf * k3t;
        }
        if (gc > AUV_R(0.0)) {
            const auv_real kf = auv_gs_frac(az, gc, p[AUV_P_GS_CAP_FRAC]);
            k2c = kf * k2c;
            k3c = kf * k3c;
        }
        k2e = k2t + cap * (k2c - k2t);
        k3 = k3t + cap * (k3c - k3t);
        g.q_d = g.q_d + (p[AUV_P_GUID_K2] - k2e) * (g.v_e - g.v_v);
        g.q_e = q - g.q_d;
    } else if (gs > AUV_R(0.0) && fuzzy) {
        /* gain schedule (beyond the paper): k2 of (11) and k3 of (18) fall linearly to
         * GS_K_FRAC of their values within |z_e| < GS_ZE_M; q_d, q_e (12) follow */
        const auv_real kf = auv_gs_frac(R_FABS(g.z_e), gs, p[AUV_P_GS_K_FRAC]);
        g.q_d = g.q_d + (AUV_R(1.0) - kf) * p[AUV_P_GUID_K2] * (g.v_e - g.v_v);
        g.q_e = q - g.q_d;
        k3 = kf * k3;
    }
    q_e = g.q_e;
    A = -k3 * q_e - g.v_e + g.v_v; /* (18) */
    /* the virtual target, explicit Euler of (10) over the period, and the online path's
     * generator with it (Python does this after the law; nothing below depends on it) */
    if (cap > AUV_R(0.0) || (p[AUV_P_GUID_BRK_A] > AUV_R(0.0) && fuzzy)) {
        /* the capture's state (core.step): re-armed beyond GUID_CAP_REARM_M, run down to 0
         * over GUID_CAP_BLEND_S inside the band (GUID_CAP_BND_M, GUID_CAP_BND_DEG) */
        const auv_real az = R_FABS(g.z_e);
        if (az > p[AUV_P_GUID_CAP_REARM_M]) {
            cap = AUV_R(1.0);
        } else if (cap > AUV_R(0.0) && az < p[AUV_P_GUID_CAP_BND_M]
                   && R_FABS(g.v_e) < cfg->cap_bnd_rad) {
            cap = cap - h / p[AUV_P_GUID_CAP_BLEND_S];
            if (cap < AUV_R(0.0)) {
                cap = AUV_R(0.0);
            }
        }
    }
    ds = h * g.s_dot;
    s_new = s_cur + ds;
    if (sb_on) {
        auv_sb_advance(cfg, &st->sb, dg->sb.z2_cmd, ds);
    }
    ok_s = auv_isfinite(s_new)
           && (!sb_on || (auv_isfinite(st->sb.z0) && auv_isfinite(st->sb.z1)
                          && auv_isfinite(st->sb.z2) && auv_isfinite(st->sb.zt)));
    E_hat = st->E_hat;
    comp = AUV_R(0.0);
    saturated = 0;
    f_q = AUV_R(0.0);

    if (!fuzzy) {
        /* (9): delta_c = (lambda q_ddot - lambda f_q_dot - f_q + q_d_dot)/g_q + A/g_q */
        const auv_real g_q = auv_vehicle_g_q(veh, u);
        const auv_real lam = p[AUV_P_FIN_LAMBDA_S];
        auv_real q_ddot = AUV_R(0.0), f_q_dot = AUV_R(0.0), q_d_dot = AUV_R(0.0);
        f_q = auv_vehicle_f_q(veh, u, w, q, th_f, dist_q);
        if (has_hist) {
            f_q_dot = (f_q - st->hist[5]) / h;
            q_d_dot = (g.q_d - st->hist[4]) / h;
            if (st->hist[6] >= AUV_R(2.0)) {
                q_ddot = (q - AUV_R(2.0) * st->hist[2] + st->hist[3]) / (h * h);
            }
        }
        delta_0 = (lam * q_ddot - lam * f_q_dot - f_q + q_d_dot) / g_q;
        delta_1A = A / g_q;
        E_sgn = AUV_R(0.0);
        delta_ca = delta_0 + delta_1A;
        delta_c = delta_ca;
        E_new = E_hat;
        ok = ok_f && auv_isfinite(delta_c) && ok_s && auv_isfinite(E_new);
        dg->w_norm[0] = dg->w_norm[1] = dg->w_norm[2] = AUV_R(0.0);
    } else {
        const auv_basis *b = &cfg->basis;
        auv_real sig[6];
        auv_real mf[AUV_N_FUZZY_INPUTS][AUV_MAX_MF];
        auv_real y[AUV_N_W] = {AUV_R(0.0), AUV_R(0.0), AUV_R(0.0)};
        auv_real nn[AUV_N_W] = {AUV_R(0.0), AUV_R(0.0), AUV_R(0.0)};
        auv_real rate[AUV_N_W], sg, hs, proj_w, phi, sigma;
        auv_rule_iter it;
        int k, r, i, j, leak, aw, frozen, ok_w;
        const int nr = b->n_rules, nm = b->n_mf;
        const auv_real *ml = mf[b->n_in - 1]; /* the last input's memberships (auv_rule_iter) */

        sig[0] = g.z_e;
        sig[1] = g.v_e - g.v_v;
        sig[2] = q_e;
        sig[3] = g.x_e;
        sig[4] = w;
        sig[5] = q;
        for (k = 0; k < b->n_in; k++) {
            auv_basis_memberships(b, k, sig[b->input[k]], mf[k]);
        }

        /* rates of the adaptive laws (22) / (34); they do not depend on y */
        rate[0] = q_e / p[AUV_P_ADAP_ETA0];
        rate[1] = q_e * A / p[AUV_P_ADAP_ETA1];
        rate[2] = ctrl == 2 ? -q_e / p[AUV_P_ADAP_ETA3] : AUV_R(0.0);
        sigma = p[AUV_P_ROB_LEAK];
        leak = sigma > AUV_R(0.0);
        hs = h * sigma;
        proj_w = p[AUV_P_ROB_PROJ_W];

        /* pass 1: y = W xi and the norms of W; row by row, each sum in rule order */
        auv_rule_first(&it, b, (const auv_real(*)[AUV_MAX_MF])mf);
        for (r = 0; r < nr; r += nm) {
            const auv_real pb = it.p[it.n_odo];
            for (j = 0; j < nm; j++) {
                const auv_real xr = pb * ml[j];
                for (i = 0; i < AUV_N_W; i++) {
                    const auv_real wi = st->W[i][r + j];
                    y[i] += wi * xr;
                    nn[i] += wi * wi;
                }
            }
            auv_rule_next(&it, (const auv_real(*)[AUV_MAX_MF])mf);
        }
        for (i = 0; i < AUV_N_W; i++) {
            dg->w_norm[i] = R_SQRT(nn[i]);
        }

        delta_0 = y[0];
        delta_1A = y[1] * A;
        phi = p[AUV_P_ROB_SGN_BL];
        if (phi > AUV_R(0.0)) {
            const auv_real t = q_e / phi;
            const auv_real mn = t < AUV_R(1.0) ? t : AUV_R(1.0);  /* min(1.0, t) */
            sg = mn > AUV_R(-1.0) ? mn : AUV_R(-1.0);              /* max(-1.0, .) */
        } else {
            sg = (auv_real)((q_e > AUV_R(0.0)) - (q_e < AUV_R(0.0)));
        }
        E_sgn = E_hat * sg;
        if (ctrl == 2) {
            const auv_real dmax = cfg->dc_max;
            comp = -y[2];
            delta_ca = delta_0 + delta_1A + E_sgn + comp; /* argument of sat in (33) */
            if (delta_ca > dmax) {                        /* (30) */
                delta_c = dmax;
                saturated = 1;
            } else if (delta_ca < -dmax) {
                delta_c = -dmax;
                saturated = 1;
            } else {
                delta_c = delta_ca;
            }
        } else {
            delta_ca = delta_0 + delta_1A + E_sgn; /* (21) */
            delta_c = delta_ca;
        }
        /* anti-windup (beyond the paper): conditional integration while (30) clips: ROB_AW >= 1
         * stops w0, w1 and E_hat, ROB_AW = 2 also w2 of (34). Every estimate updated at the
         * rates in effect must be finite (auv_w_finite: a bound, else element by element). A
         * non-finite w1 rate (q_e A overflowed) is refused whatever the anti-windup or the
         * projection would make of it, as in Python. */
        ok = auv_isfinite(rate[1]);
        aw = (int)p[AUV_P_ROB_AW];
        frozen = saturated && aw != 0;
        if (frozen) {
            rate[0] = rate[1] = AUV_R(0.0);
            if (aw >= 2) {
                rate[2] = AUV_R(0.0);
            }
        }
        ok_w = auv_w_finite(b, st, (const auv_real(*)[AUV_MAX_MF])mf, rate, h, hs, leak, proj_w,
                            dg->w_norm);
        /* (22) / (34), Euler; E_hat + 0.0 while frozen */
        E_new = E_hat + (frozen ? AUV_R(0.0) : h * R_FABS(q_e) / p[AUV_P_ADAP_ETA2]);
        if (leak) {
            E_new = E_new - h * sigma * E_hat;
        }
        if (p[AUV_P_ROB_PROJ_E] > AUV_R(0.0)) {
            const auv_real pe = p[AUV_P_ROB_PROJ_E];
            const auv_real mx = AUV_R(0.0) > E_new ? AUV_R(0.0) : E_new; /* max(E_new, 0.0) */
            E_new = pe < mx ? pe : mx;                                    /* min(., pe) */
        }
        ok = ok && ok_w && ok_f && auv_isfinite(delta_c) && ok_s && auv_isfinite(E_new);
        if (ok) {
            /* pass 2: commit the estimates (the operations of the check) */
            auv_rule_first(&it, b, (const auv_real(*)[AUV_MAX_MF])mf);
            for (r = 0; r < nr; r += nm) {
                const auv_real pb = it.p[it.n_odo];
                for (j = 0; j < nm; j++) {
                    const auv_real xr = pb * ml[j];
                    for (i = 0; i < AUV_N_W; i++) {
                        st->W[i][r + j] = auv_w_update(st->W[i][r + j], h, rate[i], xr, hs,
                                                       leak, proj_w);
                    }
                }
                auv_rule_next(&it, (const auv_real(*)[AUV_MAX_MF])mf);
            }
        }
    }

    dg->g = g;
    dg->A = A;
    dg->delta_0 = delta_0;
    dg->delta_1A = delta_1A;
    dg->E_sgn = E_sgn;
    dg->comp = comp;
    dg->delta_ca = delta_ca;
    dg->saturated = saturated;
    dg->E_hat = E_hat;
    if (!ok) {
        if (sb_on && !sb_first) {
            auv_sb_restore(&undo, &st->sb); /* as it was (first step: has_sb stays 0) */
        }
        st->nonfinite++;
        out->delta_c = st->delta_c;
        out->status = AUV_STATUS_NONFINITE_UPDATE;
        return AUV_STATUS_NONFINITE_UPDATE;
    }
    /* hist = (u, w, q, q of the step before, q_d, f_q, number of past steps, at most 2), with
     * the filtered w, q; flt = the filter outputs */
    st->hist[3] = has_hist ? st->hist[2] : q;
    st->hist[0] = u;
    st->hist[1] = w;
    st->hist[2] = q;
    st->hist[4] = g.q_d;
    st->hist[5] = f_q;
    st->hist[6] = has_hist ? AUV_R(2.0) : AUV_R(1.0);
    st->flt[0] = z_f;
    st->flt[4] = x_f;
    st->flt[1] = th_f;
    st->flt[2] = w;
    st->flt[3] = q;
    st->has_hist = 1u;
    if (sb_on) {
        st->has_sb = 1u;
    }
    st->s = s_new;
    st->E_hat = E_new;
    st->delta_c = delta_c;
    st->cap = cap;
    st->steps++;
    out->delta_c = delta_c;
    out->status = AUV_STATUS_OK;
    return AUV_STATUS_OK;
}
