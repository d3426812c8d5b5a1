/* cmocka unit tests of the C core, plus the committed step vectors (AUV_VECTORS=dir).
 * Double build: vectors within 1e-15 + 1e-12 |expected|; float build: the status of every
 * finite-input vector and sane outputs (the float build is judged in closed loop in pytest). */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "auv_core.h"
#include "auv_internal.h" /* auv_nearbyintf of the float build */
#include "servo_codec.h"
#include "servo_units.h"
#include "vectors.h"

#define R(x) AUV_R(x)
#ifdef AUV_REAL_FLOAT
#define COS_R cosf
#define SIN_R sinf
#else
#define COS_R cos
#define SIN_R sin
#endif

static void test_params_defaults_valid(void **unused)
{
    auv_params p;
    int bad = 99;
    (void)unused;
    auv_params_default(&p);
    assert_int_equal(auv_params_validate(&p, &bad), AUV_OK);
    assert_int_equal(bad, -1);
    assert_int_equal(auv_params_n_rules(&p), 27);
    assert_int_equal(auv_param_index("ctrl_type"), AUV_P_CTRL_TYPE);
    assert_int_equal(auv_param_index("Rob_Leak"), AUV_P_ROB_LEAK);
    assert_int_equal(auv_param_index("NOPE"), -AUV_E_UNKNOWN_PARAM);
    assert_int_equal(auv_param_index("CTRL_TYPEX"), -AUV_E_UNKNOWN_PARAM);
    {
        auv_param_def d;
        int i;
        assert_int_equal(auv_param_def_get(-1, &d), -AUV_E_UNKNOWN_PARAM);
        assert_int_equal(auv_param_def_get(AUV_N_PARAMS, &d), -AUV_E_UNKNOWN_PARAM);
        assert_int_equal(auv_param_def_get(0, NULL), -AUV_E_ARG);
        assert_null(auv_param_name(-1));
        assert_null(auv_param_name(AUV_N_PARAMS));
        assert_int_equal(auv_param_def_get(AUV_P_FZ_N_MF, &d), AUV_OK);
        assert_string_equal(d.name, "FZ_N_MF");
        assert_int_equal(d.is_int, 1);
        assert_int_equal(d.reset, 1);
        assert_int_equal(auv_param_def_get(AUV_P_SB_CURV_TAU_M, &d), AUV_OK);
        assert_string_equal(d.name, "SB_CURV_TAU_M");
        assert_true(d.def >= R(0.7) && d.def <= R(0.7) && d.min <= R(0.0) && d.max >= R(20.0));
        assert_int_equal(d.is_int, 0);
        for (i = 0; i < AUV_N_PARAMS; i++) { /* every name finds its own row */
            assert_int_equal(auv_param_def_get(i, &d), AUV_OK);
            assert_ptr_equal(d.name, auv_param_name(i));
            assert_int_equal(auv_param_index(d.name), i);
            assert_true(d.min <= d.def && d.def <= d.max);
        }
    }
}

static void test_param_check(void **unused)
{
    auv_real out = R(0.0);
    auv_params p, q;
    (void)unused;
    assert_int_equal(auv_param_check(AUV_P_GUID_K1, (auv_real)NAN, &out), -AUV_E_NONFINITE);
    assert_int_equal(auv_param_check(AUV_P_GUID_K1, (auv_real)INFINITY, &out), -AUV_E_NONFINITE);
    assert_int_equal(auv_param_check(AUV_P_GUID_K1, R(0.0), &out), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(auv_param_check(AUV_P_GUID_K1, R(100.0), &out), AUV_OK);
    assert_int_equal(auv_param_check(AUV_P_CTRL_TYPE, R(1.5), &out), -AUV_E_NOT_INTEGER);
    assert_int_equal(auv_param_check(AUV_P_CTRL_TYPE, R(3.0), &out), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(auv_param_check(AUV_P_CTRL_TYPE, -R(0.0), &out), AUV_OK);
    assert_false(signbit(out)); /* float(int(-0.0)) == 0.0 */
    assert_int_equal(auv_param_check(-1, R(1.0), &out), -AUV_E_UNKNOWN_PARAM);
    auv_params_default(&p);
    q = p;
    /* 7 ** 3 = 343 rules > 256: refused, p unchanged */
    assert_int_equal(auv_params_set(&p, AUV_P_FZ_N_MF, R(7.0)), -AUV_E_TOO_MANY_RULES);
    assert_memory_equal(&p, &q, sizeof p);
    assert_int_equal(auv_params_set(&p, AUV_P_FZ_N_MF, R(6.0)), AUV_OK); /* 216 */
    assert_int_equal(auv_params_set(&p, AUV_P_FZ_IN_MASK, R(15.0)), -AUV_E_TOO_MANY_RULES);
    assert_int_equal(auv_params_set(&p, AUV_P_FZ_N_MF, R(4.0)), AUV_OK);
    assert_int_equal(auv_params_set(&p, AUV_P_FZ_IN_MASK, R(15.0)), AUV_OK); /* 256 */
}

static void test_primitives(void **unused)
{
    (void)unused;
    assert_true(auv_wrap_pi(R(0.5)) > R(0.49) && auv_wrap_pi(R(0.5)) < R(0.51));
    assert_true(fabs((double)(auv_wrap_pi(R(7.0)) - (R(7.0) - R(2.0) * AUV_R(3.141592653589793)))) < 1e-6);
    assert_true(auv_wrap_pi(AUV_R(3.141592653589793)) < R(0.0)); /* [-pi, pi) */
    assert_true(isnan(auv_wrap_pi((auv_real)NAN)));
    assert_true(isnan(auv_wrap_pi((auv_real)INFINITY)));
    assert_true(auv_sinc(R(0.0)) >= R(1.0) && auv_sinc(R(0.0)) <= R(1.0));
    assert_true(fabs((double)auv_sinc(R(1.0)) - sin(1.0)) < 1e-6);
    assert_true(fabs((double)auv_hypot(R(3.0), R(4.0)) - 5.0) < 1e-6);
    assert_true(isinf(auv_hypot((auv_real)INFINITY, (auv_real)NAN)));
    assert_true(isnan(auv_hypot((auv_real)NAN, R(1.0))));
}

static void test_basis_sums_to_one(void **unused)
{
    auv_basis b;
    const auv_real ranges[6] = {R(5.0), R(0.5), R(0.5), R(5.0), R(0.5), R(0.5)};
    auv_real xi[AUV_MAX_RULES];
    const auv_real big[] = {R(0.0), R(1e30), -R(1e30), (auv_real)INFINITY, -(auv_real)INFINITY, R(3.3)};
    size_t i;
    int r;
    (void)unused;
    assert_int_equal(auv_basis_init(&b, 7, 3, ranges), AUV_OK);
    assert_int_equal(b.n_rules, 27);
    assert_int_equal(auv_basis_init(&b, 0, 3, ranges), -AUV_E_BASIS);
    assert_int_equal(auv_basis_init(&b, 63, 3, ranges), -AUV_E_TOO_MANY_RULES);
    assert_int_equal(auv_basis_init(&b, 15, 4, ranges), AUV_OK);
    for (i = 0; i < sizeof big / sizeof big[0]; i++) {
        auv_real sig[6];
        double tot = 0.0;
        int k;
        for (k = 0; k < 6; k++) sig[k] = big[i];
        auv_basis_eval(&b, sig, xi);
        for (r = 0; r < b.n_rules; r++) {
            assert_true(xi[r] >= R(0.0) && xi[r] <= R(1.0));
            tot += (double)xi[r];
        }
        assert_true(fabs(tot - 1.0) < 1e-5);
    }
}

/* The paper's law as specified: the defaults with the table's `paper` preset (generated list) */
static void paper_params(auv_params *p)
{
    auv_params_default(p);
#define SET_PAPER(NAME, VALUE) assert_int_equal(auv_params_set(p, AUV_P_##NAME, VALUE), AUV_OK);
    AUV_PRESET_PAPER(SET_PAPER)
#undef SET_PAPER
}

static void default_cfg(auv_config *cfg, int ctrl)
{
    auv_params p;
    paper_params(&p);
    assert_int_equal(auv_params_set(&p, AUV_P_CTRL_TYPE, (auv_real)ctrl), AUV_OK);
    assert_int_equal(auv_config_init(cfg, &p, NULL, NULL, R(1.0)), AUV_OK);
}

static void test_step_rejects_nonfinite(void **unused)
{
    static auv_config cfg;
    static auv_state st;
    auv_output out;
    auv_measurement m = {R(0.0), -R(4.0), R(15.0), R(0.0), R(1.25), R(0.0), R(0.0)};
    int ctrl, k;
    (void)unused;
    for (ctrl = 0; ctrl < 3; ctrl++) {
        default_cfg(&cfg, ctrl);
        auv_state_init(&cfg, &st, R(0.0));
        assert_int_equal(auv_step(&cfg, &st, &m, &out), AUV_STATUS_OK);
        assert_true(isfinite(out.delta_c));
        for (k = 0; k < 7; k++) {
            auv_measurement bad = m;
            auv_state before = st;
            (&bad.t)[k] = (auv_real)NAN;
            assert_int_equal(auv_step(&cfg, &st, &bad, &out), AUV_STATUS_REJECTED_INPUT);
            assert_true(out.delta_c >= before.delta_c && out.delta_c <= before.delta_c);
            assert_int_equal(st.rejected, before.rejected + 1);
            st.rejected = before.rejected;
            assert_memory_equal(&st, &before, sizeof st);
        }
        assert_int_equal(auv_step(NULL, &st, &m, &out), -AUV_E_ARG);
        assert_int_equal(auv_step(&cfg, NULL, &m, &out), -AUV_E_ARG);
        assert_int_equal(auv_step(&cfg, &st, NULL, &out), -AUV_E_ARG);
        assert_int_equal(auv_step(&cfg, &st, &m, NULL), -AUV_E_ARG);
    }
}

static void test_step_saturates_and_refuses_overflow(void **unused)
{
    static auv_config cfg;
    static auv_state st;
    auv_output out;
    auv_measurement m = {R(0.0), -R(4.0), R(15.0), R(0.0), R(1.25), R(0.0), R(0.0)};
    int k;
    (void)unused;
    default_cfg(&cfg, 2);
    auv_state_init(&cfg, &st, R(0.0));
    for (k = 0; k < 50; k++) {
        m.t = (auv_real)k * cfg.h;
        assert_int_equal(auv_step(&cfg, &st, &m, &out), AUV_STATUS_OK);
        assert_true(fabs((double)out.delta_c) <= (double)cfg.dc_max);
    }
    assert_true(out.diag.saturated == 0 || out.diag.saturated == 1);
    /* an estimate at the edge of the range: the update overflows and is refused */
    {
        auv_state before;
        /* q_e * A overflows: the w1 rate is infinite */
        before = st;
        m.q = (auv_real)(AUV_REAL_IS_FLOAT ? 1e20 : 1e160);
        assert_int_equal(auv_step(&cfg, &st, &m, &out), AUV_STATUS_NONFINITE_UPDATE);
        assert_int_equal(st.nonfinite, before.nonfinite + 1);
        assert_true(out.delta_c >= before.delta_c && out.delta_c <= before.delta_c);
        st.nonfinite = before.nonfinite;
        assert_memory_equal(&st, &before, sizeof st);
    }
}

static void test_backstepping_zero_speed(void **unused)
{
    /* u = 0 gives g_q = 0: the Python core raises ZeroDivisionError, the C core refuses */
    static auv_config cfg;
    static auv_state st;
    auv_output out;
    auv_measurement m = {R(0.0), -R(4.0), R(15.0), R(0.0), R(0.0), R(0.0), R(0.0)};
    (void)unused;
    default_cfg(&cfg, 0);
    auv_state_init(&cfg, &st, R(0.0));
    assert_int_equal(auv_step(&cfg, &st, &m, &out), AUV_STATUS_NONFINITE_UPDATE);
    assert_true(out.delta_c >= R(0.0) && out.delta_c <= R(0.0));
}

/* One trajectory of measurements for the dt tests: the vehicle below the path, pitching. */
static void dt_meas(int k, auv_real t, auv_measurement *m)
{
    m->t = t;
    m->x = -R(4.0) + R(1.25) * t;
    m->z = R(15.0) + R(0.01) * (auv_real)k;
    m->theta = R(0.05) * (auv_real)(k % 7) - R(0.1);
    m->u = R(1.25) + R(0.001) * (auv_real)(k % 3);
    m->w = R(0.02) * (auv_real)(k % 5) - R(0.04);
    m->q = R(0.01) * (auv_real)(k % 4) - R(0.015);
}

/* The same bits in every diagnostic (field by field: the struct has padding). */
static void assert_same_diag(const auv_diag *a, const auv_diag *b)
{
    assert_memory_equal(&a->g, &b->g, sizeof a->g);
    assert_memory_equal(&a->A, &b->A, sizeof a->A);
    assert_memory_equal(&a->delta_0, &b->delta_0, sizeof a->delta_0);
    assert_memory_equal(&a->delta_1A, &b->delta_1A, sizeof a->delta_1A);
    assert_memory_equal(&a->E_sgn, &b->E_sgn, sizeof a->E_sgn);
    assert_memory_equal(&a->comp, &b->comp, sizeof a->comp);
    assert_memory_equal(&a->delta_ca, &b->delta_ca, sizeof a->delta_ca);
    assert_int_equal(a->saturated, b->saturated);
    assert_memory_equal(&a->E_hat, &b->E_hat, sizeof a->E_hat);
    assert_memory_equal(a->w_norm, b->w_norm, sizeof a->w_norm);
}

static void test_step_dt_equals_h_is_auv_step(void **unused)
{
    /* auv_step_dt(dt = cfg->h) is auv_step, bit for bit, for the three controllers */
    static auv_config cfg;
    static auv_state a, b;
    auv_output oa, ob;
    auv_measurement m;
    int ctrl, k;
    (void)unused;
    for (ctrl = 0; ctrl < 3; ctrl++) {
        default_cfg(&cfg, ctrl);
        auv_state_init(&cfg, &a, R(0.0));
        auv_state_init(&cfg, &b, R(0.0));
        for (k = 0; k < 200; k++) {
            dt_meas(k, (auv_real)k * cfg.h, &m);
            assert_int_equal(auv_step(&cfg, &a, &m, &oa), AUV_STATUS_OK);
            assert_int_equal(auv_step_dt(&cfg, &b, &m, cfg.h, &ob), AUV_STATUS_OK);
            assert_memory_equal(&oa.delta_c, &ob.delta_c, sizeof oa.delta_c);
            assert_same_diag(&oa.diag, &ob.diag);
        }
        assert_memory_equal(&a, &b, sizeof a);
    }
}

static void test_step_dt_is_a_config_of_that_period(void **unused)
{
    /* a step of dt = 2 h is the step of a configuration whose period is 2 h (CTRL_RATE_HZ / 2),
     * bit for bit: dt is used wherever h is; and the states differ from steps of h */
    static auv_config cfg, cfg2;
    static auv_state a, b, c;
    auv_output oa, ob, oc;
    auv_measurement m;
    auv_params p;
    int ctrl, k, differ;
    (void)unused;
    for (ctrl = 0; ctrl < 3; ctrl++) {
        default_cfg(&cfg, ctrl);
        p = cfg.params;
        assert_int_equal(auv_params_set(&p, AUV_P_CTRL_RATE_HZ, p.v[AUV_P_CTRL_RATE_HZ] / R(2.0)),
                         AUV_OK);
        assert_int_equal(auv_config_init(&cfg2, &p, NULL, NULL, R(1.0)), AUV_OK);
        assert_true(cfg2.h >= R(2.0) * cfg.h && cfg2.h <= R(2.0) * cfg.h);
        auv_state_init(&cfg, &a, R(0.0));
        auv_state_init(&cfg2, &b, R(0.0));
        auv_state_init(&cfg, &c, R(0.0));
        differ = 0;
        for (k = 0; k < 200; k++) {
            dt_meas(k, (auv_real)k * cfg2.h, &m);
            assert_int_equal(auv_step_dt(&cfg, &a, &m, R(2.0) * cfg.h, &oa), AUV_STATUS_OK);
            assert_int_equal(auv_step(&cfg2, &b, &m, &ob), AUV_STATUS_OK);
            assert_int_equal(auv_step(&cfg, &c, &m, &oc), AUV_STATUS_OK);
            assert_memory_equal(&oa.delta_c, &ob.delta_c, sizeof oa.delta_c);
            assert_same_diag(&oa.diag, &ob.diag);
            differ = differ || memcmp(&a.s, &c.s, sizeof a.s) != 0;
        }
        assert_memory_equal(&a, &b, sizeof a);
        assert_true(differ); /* dt is really used */
    }
}

static void test_step_dt_refuses_bad_periods(void **unused)
{
    static auv_config cfg;
    static auv_state st, before;
    auv_output out;
    auv_measurement m;
    const auv_real bad[] = {R(0.0), -R(0.0), -R(0.005), (auv_real)NAN, (auv_real)INFINITY,
                            -(auv_real)INFINITY};
    size_t i;
    (void)unused;
    default_cfg(&cfg, 2);
    auv_state_init(&cfg, &st, R(0.0));
    dt_meas(0, R(0.0), &m);
    assert_int_equal(auv_step(&cfg, &st, &m, &out), AUV_STATUS_OK);
    for (i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        before = st;
        out.status = 99;
        assert_int_equal(auv_step_dt(&cfg, &st, &m, bad[i], &out), -AUV_E_ARG);
        assert_memory_equal(&st, &before, sizeof st);
        assert_int_equal(out.status, 99); /* nothing touched */
    }
    assert_int_equal(auv_step_dt(&cfg, &st, &m, R(0.5) * cfg.h, &out), AUV_STATUS_OK);
}

/* ---- the terms beyond the paper: input filters, gain schedule, anti-windup, prior of w1 ---- */
static void cfg_with(auv_config *cfg, int ctrl, const int *idx, const auv_real *val, int n)
{
    auv_params p;
    int i;
    paper_params(&p);
    assert_int_equal(auv_params_set(&p, AUV_P_CTRL_TYPE, (auv_real)ctrl), AUV_OK);
    for (i = 0; i < n; i++) {
        assert_int_equal(auv_params_set(&p, idx[i], val[i]), AUV_OK);
    }
    assert_int_equal(auv_config_init(cfg, &p, NULL, NULL, R(1.0)), AUV_OK);
}

static void test_filters_first_sample_and_recurrence(void **unused)
{
    /* first accepted step: flt = the raw (z, theta, w, q) and the step is the unfiltered one;
     * then, over dt too, q: y + h / (T + h) (x - y) (here T = 0: the raw sample); theta: the
     * same from the prediction y + h q; w: low-pass; z: from the prediction
     * y + h (w cos(theta) - u sin(theta)); and the law sees the filtered values: the same step
     * as an unfiltered configuration given them */
    static auv_config cf, c0;
    static auv_state a, b;
    auv_output oa, ob;
    auv_measurement m, mf;
    const int idx[] = {AUV_P_FLT_Z_S, AUV_P_FLT_TH_S, AUV_P_FLT_W_S, AUV_P_FLT_Q_S,
                       AUV_P_FLT_X_S};
    auv_real T[] = {R(0.3), R(0.1), R(0.2), R(0.0), R(0.4)};
    auv_real y[AUV_N_FLT], x[AUV_N_FLT], a_f;
    int ctrl, k, i, variant;
    (void)unused;
    for (variant = 0; variant < 6; variant++) {
        ctrl = variant % 3;
        if (variant >= 3) { /* the other way round: q filtered, theta and z raw */
            T[0] = R(0.0); T[1] = R(0.0); T[2] = R(0.5); T[3] = R(0.05); T[4] = R(0.0);
        }
        cfg_with(&cf, ctrl, idx, T, 5);
        default_cfg(&c0, ctrl);
        auv_state_init(&cf, &a, R(0.0));
        auv_state_init(&c0, &b, R(0.0));
        assert_int_equal(a.has_hist, 0u);
        dt_meas(0, R(0.0), &m);
        assert_int_equal(auv_step(&cf, &a, &m, &oa), AUV_STATUS_OK);
        assert_int_equal(auv_step(&c0, &b, &m, &ob), AUV_STATUS_OK);
        assert_memory_equal(&oa.delta_c, &ob.delta_c, sizeof oa.delta_c);
        assert_same_diag(&oa.diag, &ob.diag);
        assert_memory_equal(&a.flt[0], &m.z, sizeof m.z);
        assert_memory_equal(&a.flt[1], &m.theta, sizeof m.theta);
        assert_memory_equal(&a.flt[2], &m.w, sizeof m.w);
        assert_memory_equal(&a.flt[3], &m.q, sizeof m.q);
        assert_memory_equal(&a.flt[4], &m.x, sizeof m.x);
        for (k = 1; k < 40; k++) {
            const auv_real dt = (k % 3 == 0) ? R(1.5) * cf.h : cf.h;
            dt_meas(k, (auv_real)k * cf.h, &m);
            for (i = 0; i < AUV_N_FLT; i++) y[i] = a.flt[i];
            x[0] = m.z; x[1] = m.theta; x[2] = m.w; x[3] = m.q; x[4] = m.x;
            /* the unfiltered configuration, same state, given the filter outputs */
            b = a;
            mf = m;
            /* q, theta, w, z in this order (theta uses the filtered q; z the filtered w, theta) */
            if (T[3] > R(0.0)) mf.q = y[3] + (dt / (T[3] + dt)) * (x[3] - y[3]);
            if (T[1] > R(0.0)) {
                a_f = y[1] + dt * mf.q;
                mf.theta = a_f + (dt / (T[1] + dt)) * (x[1] - a_f);
            }
            if (T[2] > R(0.0)) mf.w = y[2] + (dt / (T[2] + dt)) * (x[2] - y[2]);
            if (T[0] > R(0.0)) {
                a_f = y[0] + dt * (m.w * COS_R(mf.theta) - m.u * SIN_R(mf.theta));
                mf.z = a_f + (dt / (T[0] + dt)) * (x[0] - a_f);
            }
            if (T[4] > R(0.0)) {
                a_f = y[4] + dt * (m.u * COS_R(mf.theta) + m.w * SIN_R(mf.theta));
                mf.x = a_f + (dt / (T[4] + dt)) * (x[4] - a_f);
            }
            assert_int_equal(auv_step_dt(&cf, &a, &m, dt, &oa), AUV_STATUS_OK);
            assert_int_equal(auv_step_dt(&c0, &b, &mf, dt, &ob), AUV_STATUS_OK);
            assert_memory_equal(&a.flt[0], &mf.z, sizeof mf.z);
            assert_memory_equal(&a.flt[1], &mf.theta, sizeof mf.theta);
            assert_memory_equal(&a.flt[2], &mf.w, sizeof mf.w);
            assert_memory_equal(&a.flt[3], &mf.q, sizeof mf.q);
            assert_memory_equal(&a.flt[4], &mf.x, sizeof mf.x);
            if (T[3] <= R(0.0)) assert_memory_equal(&a.flt[3], &m.q, sizeof m.q); /* raw */
            if (T[0] <= R(0.0)) assert_memory_equal(&a.flt[0], &m.z, sizeof m.z);
            assert_memory_equal(&oa.delta_c, &ob.delta_c, sizeof oa.delta_c);
            assert_same_diag(&oa.diag, &ob.diag);
            assert_memory_equal(a.hist, b.hist, sizeof a.hist); /* the filtered w, q */
            assert_memory_equal(a.W, b.W, sizeof a.W);
            /* really filtered */
            assert_true(k < 2 || memcmp(T[0] > R(0.0) ? &a.flt[0] : &a.flt[3],
                                        T[0] > R(0.0) ? &m.z : &m.q, sizeof m.z) != 0);
        }
    }
}

static void test_gain_schedule(void **unused)
{
    /* |z_e| >= GS_ZE_M: kf = 1, the unscheduled step; z_e = 0 exactly (on the path at s = 0):
     * kf = GS_K_FRAC, q_d + (1 - kf) k2 (v_e - v_v), q_e = q - q_d, A with kf k3 (18); the
     * backstepping law (9) is not scheduled */
    static auv_config cs, c0;
    static auv_state a, b;
    auv_output oa, ob;
    const int idx[] = {AUV_P_GS_ZE_M, AUV_P_GS_K_FRAC};
    const auv_real val[] = {R(1.0), R(0.3)};
    auv_measurement far = {R(0.0), -R(4.0), R(15.0), R(0.0), R(1.25), R(0.01), R(0.02)};
    auv_measurement on = {R(0.0), R(0.0), R(20.0), R(0.1), R(1.25), R(0.01), R(0.02)};
    auv_real kf, q_d, q_e, A;
    int ctrl;
    (void)unused;
    for (ctrl = 0; ctrl < 3; ctrl++) {
        cfg_with(&cs, ctrl, idx, val, 2);
        default_cfg(&c0, ctrl);
        auv_state_init(&cs, &a, R(0.0));
        auv_state_init(&c0, &b, R(0.0));
        assert_int_equal(auv_step(&cs, &a, &far, &oa), AUV_STATUS_OK);
        assert_int_equal(auv_step(&c0, &b, &far, &ob), AUV_STATUS_OK);
        assert_true(fabs((double)oa.diag.g.z_e) >= 1.0);
        assert_memory_equal(&oa.delta_c, &ob.delta_c, sizeof oa.delta_c);
        assert_same_diag(&oa.diag, &ob.diag);
        assert_memory_equal(&a, &b, sizeof a);

        auv_state_init(&cs, &a, R(0.0));
        auv_state_init(&c0, &b, R(0.0));
        assert_int_equal(auv_step(&cs, &a, &on, &oa), AUV_STATUS_OK);
        assert_int_equal(auv_step(&c0, &b, &on, &ob), AUV_STATUS_OK);
        assert_true(oa.diag.g.z_e >= R(0.0) && oa.diag.g.z_e <= R(0.0));
        if (ctrl == 0) {
            assert_memory_equal(&oa.delta_c, &ob.delta_c, sizeof oa.delta_c);
            assert_same_diag(&oa.diag, &ob.diag);
            continue;
        }
        kf = val[1] + (R(1.0) - val[1]) * R(0.0);
        q_d = ob.diag.g.q_d + (R(1.0) - kf) * c0.params.v[AUV_P_GUID_K2]
              * (ob.diag.g.v_e - ob.diag.g.v_v);
        q_e = on.q - q_d;
        A = -(kf * c0.params.v[AUV_P_CTRL_K3]) * q_e - ob.diag.g.v_e + ob.diag.g.v_v;
        assert_memory_equal(&oa.diag.g.q_d, &q_d, sizeof q_d);
        assert_memory_equal(&oa.diag.g.q_e, &q_e, sizeof q_e);
        assert_memory_equal(&oa.diag.A, &A, sizeof A);
        assert_true(fabs((double)(q_d - ob.diag.g.q_d)) > 0.0);
        assert_memory_equal(&a.hist[4], &q_d, sizeof q_d); /* hist keeps the scheduled q_d */
    }
}

static void test_anti_windup(void **unused)
{
    /* the saturated controller from Case I clips from the second step: with ROB_AW = 1 w0, w1
     * and E_hat stay (w2 moves), with 2 all of W; off, they all move */
    static auv_config c[3];
    static auv_state st[3], before;
    auv_output out;
    auv_measurement m = {R(0.0), -R(4.0), R(15.0), R(0.0), R(1.25), R(0.0), R(0.0)};
    const int idx[] = {AUV_P_ROB_AW};
    int aw, k, clipped = 0;
    (void)unused;
    for (aw = 0; aw < 3; aw++) {
        const auv_real v = (auv_real)aw;
        cfg_with(&c[aw], 2, idx, &v, 1);
        auv_state_init(&c[aw], &st[aw], R(0.0));
    }
    for (k = 0; k < 30; k++) {
        m.t = (auv_real)k * c[0].h;
        m.q = R(0.001) * (auv_real)k;
        for (aw = 0; aw < 3; aw++) {
            before = st[aw];
            assert_int_equal(auv_step(&c[aw], &st[aw], &m, &out), AUV_STATUS_OK);
            if (!out.diag.saturated) {
                assert_true(aw == 0 || memcmp(st[aw].W, before.W, sizeof before.W) != 0);
                continue;
            }
            clipped += aw == 2;
            if (aw == 0) {
                assert_true(memcmp(st[aw].W[0], before.W[0], sizeof before.W[0]) != 0);
                assert_true(memcmp(st[aw].W[1], before.W[1], sizeof before.W[1]) != 0);
                assert_true(st[aw].E_hat > before.E_hat);
            } else {
                assert_memory_equal(st[aw].W[0], before.W[0], sizeof before.W[0]);
                assert_memory_equal(st[aw].W[1], before.W[1], sizeof before.W[1]);
                assert_memory_equal(&st[aw].E_hat, &before.E_hat, sizeof before.E_hat);
            }
            if (aw == 2) {
                assert_memory_equal(st[aw].W[2], before.W[2], sizeof before.W[2]);
            } else {
                assert_true(memcmp(st[aw].W[2], before.W[2], sizeof before.W[2]) != 0);
            }
        }
    }
    assert_true(clipped > 20);
    /* w1 at the most negative real and q_e A huge but finite: the w1 update overflows and the
     * step is refused; frozen while (30) clips, it is finite and accepted (finiteness is
     * checked with the effective rates, as Python checks W_new) */
    for (aw = 0; aw < 2; aw++) {
        int r;
        auv_state_init(&c[aw], &st[aw], R(0.0));
        for (r = 0; r < c[aw].basis.n_rules; r++) {
            st[aw].W[1][r] = (auv_real)(AUV_REAL_IS_FLOAT ? -3.4028234663852886e38
                                                          : -1.7976931348623157e308);
        }
        m.q = (auv_real)(AUV_REAL_IS_FLOAT ? 1e16 : 1e150);
        before = st[aw];
        k = auv_step(&c[aw], &st[aw], &m, &out);
        if (aw == 0) {
            assert_int_equal(k, AUV_STATUS_NONFINITE_UPDATE);
        } else {
            assert_int_equal(k, AUV_STATUS_OK);
            assert_int_equal(out.diag.saturated, 1);
            assert_memory_equal(st[aw].W[1], before.W[1], sizeof before.W[1]);
        }
    }
}

static void test_prior_of_w1_in_init(void **unused)
{
    /* ADAP_W1_PRIOR = 1: every w1 weight of the n_rules is 1 / g_q(u0) of the config's vehicle,
     * the rest zero; not for backstepping; 0 or a NULL config: all zero */
    static auv_config cfg;
    static auv_state st;
    auv_params p;
    auv_vehicle veh;
    const int idx[] = {AUV_P_ADAP_W1_PRIOR};
    const auv_real one = R(1.0);
    auv_real want;
    int ctrl, i, r, prior;
    (void)unused;
    for (prior = 0; prior < 2; prior++) {
        for (ctrl = 0; ctrl < 3; ctrl++) {
            const auv_real v = (auv_real)prior;
            cfg_with(&cfg, ctrl, idx, &v, 1);
            memset(&st, 0x55, sizeof st);
            auv_state_init(&cfg, &st, R(2.5));
            want = AUV_R(1.0) / auv_vehicle_g_q(&cfg.vehicle, cfg.vehicle.u0);
            assert_true(want < R(0.0));
            for (i = 0; i < AUV_N_W; i++) {
                for (r = 0; r < AUV_MAX_RULES; r++) {
                    if (i == 1 && r < cfg.basis.n_rules && prior && ctrl != 0) {
                        assert_memory_equal(&st.W[i][r], &want, sizeof want);
                    } else {
                        assert_true(st.W[i][r] >= R(0.0) && st.W[i][r] <= R(0.0));
                    }
                }
            }
            assert_int_equal(st.has_hist, 0u);
            for (i = 0; i < AUV_N_FLT; i++) assert_true(st.flt[i] >= R(0.0) && st.flt[i] <= R(0.0));
            assert_true(st.s >= R(2.5) && st.s <= R(2.5));
        }
    }
    /* the config's vehicle, not Table I */
    auv_params_default(&p);
    assert_int_equal(auv_params_set(&p, AUV_P_CTRL_TYPE, R(2.0)), AUV_OK);
    assert_int_equal(auv_params_set(&p, AUV_P_ADAP_W1_PRIOR, one), AUV_OK);
    auv_vehicle_default(&veh);
    veh.u0 = R(1.5);
    assert_int_equal(auv_config_init(&cfg, &p, NULL, &veh, R(1.0)), AUV_OK);
    auv_state_init(&cfg, &st, R(0.0));
    want = AUV_R(1.0) / auv_vehicle_g_q(&veh, R(1.5));
    assert_memory_equal(&st.W[1][0], &want, sizeof want);
    memset(&st, 0x55, sizeof st);
    auv_state_init(NULL, &st, R(0.0));
    for (r = 0; r < AUV_MAX_RULES; r++) assert_true(st.W[1][r] >= R(0.0) && st.W[1][r] <= R(0.0));
}

static void test_error_codes_unique(void **unused)
{
    /* the generated codes: positive, distinct, <= AUV_E__MAX, and -code fits an int8_t */
    const int codes[] = {AUV_E_UNKNOWN_PARAM, AUV_E_NONFINITE, AUV_E_NOT_INTEGER,
                         AUV_E_OUT_OF_RANGE, AUV_E_TOO_MANY_RULES, AUV_E_VEHICLE, AUV_E_PATH,
                         AUV_E_ARG, AUV_E_BASIS, AUV_E_CAN_EXTENDED_ID, AUV_E_CAN_UNKNOWN_ID,
                         AUV_E_CAN_WRONG_LENGTH, AUV_E_CAN_BAD_CRC, AUV_E_CAN_RESERVED_BITS,
                         AUV_E_CAN_REPEATED_COUNTER, AUV_E_CAN_STALE_COUNTER};
    size_t i, j;
    (void)unused;
    for (i = 0; i < sizeof codes / sizeof codes[0]; i++) {
        assert_true(codes[i] > 0 && codes[i] <= AUV_E__MAX && -codes[i] >= INT8_MIN);
        for (j = 0; j < i; j++) {
            assert_int_not_equal(codes[i], codes[j]);
        }
    }
    assert_int_equal(AUV_STATUS_OK, 0);
    assert_true(AUV_STATUS_REJECTED_INPUT > 0 && AUV_STATUS_NONFINITE_UPDATE > 0);
}

static void test_abi_layout(void **unused)
{
    /* the layout table: every struct row first, members inside it, in increasing order */
    size_t n = 0, i, size = 0, end = 0;
    const auv_abi_entry *t = auv_abi_layout(&n);
    const char *type = "";
    int structs = 0;
    (void)unused;
    assert_non_null(t);
    assert_true(n > 100);
    for (i = 0; i < n; i++) {
        if (t[i].field[0] == '\0') {
            type = t[i].type;
            size = t[i].size;
            end = 0;
            structs++;
            continue;
        }
        assert_string_equal(t[i].type, type);
        assert_true(t[i].offset >= end);
        assert_true(t[i].offset + t[i].size <= size);
        end = t[i].offset + t[i].size;
    }
    assert_true(structs >= 18);
    assert_int_equal(t[0].size, sizeof(auv_params));
}

/* ---- bottom following (SB_ENABLE = 1, auv_step_rng) ---------------------------------- */
static void sb_cfg(auv_config *cfg)
{
    const int idx[] = {AUV_P_SB_ENABLE};
    const auv_real val[] = {R(1.0)};
    cfg_with(cfg, 2, idx, val, 1);
}

static void sb_meas(int k, auv_measurement *m)
{
    const auv_real t = (auv_real)k * R(0.005);
    m->t = t;
    m->x = R(1.5) * t;
    m->z = R(20.0);
    m->theta = R(0.0);
    m->u = R(1.5);
    m->w = R(0.0);
    m->q = R(0.0);
}

static void sb_one(auv_ranges *rng, int beam, auv_real r, auv_real age)
{
    int j;
    rng->mode = AUV_BF_TRACK;
    for (j = 0; j < AUV_SB_N_BEAMS; j++) {
        rng->r[j] = (auv_real)NAN;
        rng->age[j] = R(0.0);
    }
    rng->fwd_r = (auv_real)NAN; /* no forward sonar */
    rng->fwd_age = R(0.0);
    if (beam >= 0) {
        rng->r[beam] = r;
        rng->age[beam] = age;
    }
}

static void test_seabed_off_is_auv_step_dt(void **unused)
{
    /* SB_ENABLE = 0: auv_step_rng with ranges is auv_step_dt, and st->sb is not touched */
    static auv_config cfg;
    static auv_state a, b;
    auv_output oa, ob;
    auv_measurement m;
    auv_ranges rng;
    int k;
    (void)unused;
    default_cfg(&cfg, 2);
    auv_state_init(&cfg, &a, R(0.0));
    b = a;
    sb_one(&rng, 0, R(5.0), R(0.0));
    for (k = 0; k < 50; k++) {
        sb_meas(k, &m);
        assert_int_equal(auv_step_dt(&cfg, &a, &m, cfg.h, &oa), AUV_STATUS_OK);
        assert_int_equal(auv_step_rng(&cfg, &b, &m, cfg.h, &rng, &ob), AUV_STATUS_OK);
        assert_memory_equal(&a, &b, sizeof a);
        assert_memory_equal(&oa.delta_c, &ob.delta_c, sizeof oa.delta_c);
        assert_int_equal(ob.diag.has_sb, 0);
    }
    assert_int_equal(b.has_sb, 0u);
    assert_int_equal(auv_step_rng(&cfg, &b, &m, R(0.0), &rng, &ob), -AUV_E_ARG);
    assert_int_equal(auv_step_rng(&cfg, &b, &m, (auv_real)NAN, NULL, &ob), -AUV_E_ARG);
}

static void test_seabed_reject_reasons(void **unused)
{
    /* a grid over a flat bottom 5 m below, then one altimeter reading each: the reason it is
     * counted under (the first that applies), or accepted; the command always finite */
    static auv_config cfg;
    static auv_state st, before;
    auv_output out;
    auv_measurement m;
    auv_ranges rng;
    const struct { auv_real r, age; int reason; } cases[] = {
        {(auv_real)NAN, R(0.0), -2},                      /* no reading */
        {R(0.0), R(0.0), AUV_SB_REJECT_NO_RETURN},
        {-(auv_real)INFINITY, R(0.0), AUV_SB_REJECT_NO_RETURN},
        {R(5.0), (auv_real)NAN, AUV_SB_REJECT_STALE},
        {R(5.0), (auv_real)INFINITY, AUV_SB_REJECT_STALE},
        {R(5.0), -R(0.01), AUV_SB_REJECT_STALE},
        {R(5.0), -R(0.0011), AUV_SB_REJECT_STALE},
        {R(5.0), -R(0.0009), -1},                         /* 1 ms resolution: now */
        {R(5.0), R(0.6), AUV_SB_REJECT_STALE},
        {(auv_real)INFINITY, R(0.0), AUV_SB_REJECT_RANGE},
        {R(1e30), R(0.0), AUV_SB_REJECT_RANGE},
        {R(0.1), R(0.0), AUV_SB_REJECT_RANGE},
        {R(12.0), R(0.0), AUV_SB_REJECT_GATE},
        {R(5.1), -R(0.0), -1},                            /* accepted */
    };
    size_t i;
    int k, j;
    (void)unused;
    sb_cfg(&cfg);
    auv_state_init(&cfg, &st, R(0.0));
    assert_int_equal(st.has_sb, 0u);
    for (k = 0; k < 40; k++) {
        sb_meas(k, &m);
        sb_one(&rng, k % 4 == 0 ? 0 : -1, R(5.0), R(0.0));
        assert_int_equal(auv_step_rng(&cfg, &st, &m, cfg.h, &rng, &out), AUV_STATUS_OK);
        if (k == 0) {
            /* the first step: the virtual target at x, the path level at z */
            assert_true(out.diag.g.x_d >= m.x && out.diag.g.x_d <= m.x);
            assert_int_equal(st.has_sb, 1u);
        }
        assert_int_equal(out.diag.has_sb, 1);
    }
    assert_int_equal(st.sb.accepted, 10u);
    assert_true(fabs((double)out.diag.sb.alt_hat - 5.0) < 1e-4);
    assert_true(isfinite(out.diag.sb.t_valid));
    sb_meas(40, &m);
    for (i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        before = st;
        sb_one(&rng, 0, cases[i].r, cases[i].age);
        assert_int_equal(auv_step_rng(&cfg, &st, &m, cfg.h, &rng, &out), AUV_STATUS_OK);
        assert_true(isfinite(out.delta_c));
        for (j = 0; j < AUV_SB_N_REJECT; j++) {
            assert_int_equal(st.sb.rejected[j],
                             before.sb.rejected[j] + (j == cases[i].reason ? 1u : 0u));
            assert_int_equal(out.diag.sb.rejected[j], st.sb.rejected[j]);
        }
        assert_int_equal(st.sb.accepted, before.sb.accepted + (cases[i].reason == -1 ? 1u : 0u));
        st = before;
    }
    /* grazing: pitched 86 deg the altimeter and the fore, starboard, port beams (GEOMETRY) */
    before = st;
    m.theta = R(1.5);
    sb_one(&rng, -1, R(0.0), R(0.0));
    for (j = 0; j < AUV_SB_N_BEAMS; j++) {
        rng.r[j] = R(5.0);
    }
    assert_int_equal(auv_step_rng(&cfg, &st, &m, cfg.h, &rng, &out), AUV_STATUS_OK);
    /* the field preset filters theta: not yet that far pitched, so check the sum only */
    assert_int_equal(st.sb.accepted + st.sb.rejected[AUV_SB_REJECT_GEOMETRY]
                     + st.sb.rejected[AUV_SB_REJECT_GATE],
                     before.sb.accepted + before.sb.rejected[AUV_SB_REJECT_GEOMETRY]
                     + before.sb.rejected[AUV_SB_REJECT_GATE] + 5u);
}

static void test_seabed_refused_step_restores_the_grid(void **unused)
{
    /* a step refused after its readings went into the grid (a NaN virtual target) leaves st as
     * it was but the nonfinite counter; NULL ranges: no reading, the last mode */
    static auv_config cfg;
    static auv_state st, before;
    auv_output out;
    auv_measurement m;
    auv_ranges rng;
    int k, j;
    (void)unused;
    sb_cfg(&cfg);
    auv_state_init(&cfg, &st, R(0.0));
    for (k = 0; k < 20; k++) {
        sb_meas(k, &m);
        sb_one(&rng, k % 2 == 0 ? k % 5 : -1, R(5.0), R(0.0));
        assert_int_equal(auv_step_rng(&cfg, &st, &m, cfg.h, &rng, &out), AUV_STATUS_OK);
    }
    sb_meas(20, &m);
    sb_one(&rng, -1, R(0.0), R(0.0));
    for (j = 0; j < AUV_SB_N_BEAMS; j++) {
        rng.r[j] = R(5.3);
    }
    rng.r[2] = R(20.0); /* gated: pend_n, pend_b, rejected change */
    rng.mode = AUV_BF_HOLD; /* z_hold and mode change */
    st.s = (auv_real)NAN;
    before = st;
    assert_int_equal(auv_step_rng(&cfg, &st, &m, cfg.h, &rng, &out), AUV_STATUS_NONFINITE_UPDATE);
    assert_int_equal(st.nonfinite, before.nonfinite + 1u);
    st.nonfinite = before.nonfinite;
    assert_memory_equal(&st, &before, sizeof st);
    /* the same step accepted changes them */
    st.s = R(0.15);
    before = st;
    assert_int_equal(auv_step_rng(&cfg, &st, &m, cfg.h, &rng, &out), AUV_STATUS_OK);
    assert_int_equal(st.sb.accepted, before.sb.accepted + 4u);
    assert_int_equal(st.sb.rejected[AUV_SB_REJECT_GATE], before.sb.rejected[AUV_SB_REJECT_GATE] + 1u);
    assert_int_equal(st.sb.pend_n[2], 1u);
    assert_int_equal(st.sb.mode, AUV_BF_HOLD);
    /* NULL ranges: the mode held, nothing read */
    before = st;
    sb_meas(21, &m);
    assert_int_equal(auv_step_rng(&cfg, &st, &m, cfg.h, NULL, &out), AUV_STATUS_OK);
    assert_int_equal(st.sb.mode, AUV_BF_HOLD);
    assert_int_equal(st.sb.accepted, before.sb.accepted);
    assert_memory_equal(st.sb.cell_b, before.sb.cell_b, sizeof st.sb.cell_b);
    /* an unknown mode climbs like CLIMB: the path's slope falls (z down) */
    sb_one(&rng, -1, R(0.0), R(0.0));
    rng.mode = 99;
    for (k = 22; k < 200; k++) {
        sb_meas(k, &m);
        assert_int_equal(auv_step_rng(&cfg, &st, &m, cfg.h, &rng, &out), AUV_STATUS_OK);
    }
    assert_true(st.sb.z1 < R(0.0) && out.diag.sb.z2 <= R(0.0));
}

#ifdef AUV_REAL_FLOAT
/* guidance.wrap_pi with libm's fmodf: the reference of the library's own exact fmodf */
static float ref_wrap_pi(float a)
{
    const float pi = AUV_R(3.141592653589793), wx = R(2.0) * pi;
    float mod;
    if (-pi <= a && a < pi) return a;
    mod = fmodf(a + pi, wx);
    if (!(mod >= R(0.0) && mod <= R(0.0))) {
        if ((wx < R(0.0)) != (mod < R(0.0))) mod += wx;
    } else {
        mod = copysignf(R(0.0), wx);
    }
    return mod - pi;
}

static int same_fbits(float a, float b) { return memcmp(&a, &b, sizeof a) == 0; }

static float f_of_bits(uint32_t u)
{
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}
#endif

static void test_float_exact_replacements(void **unused)
{
    /* the float build's own fmodf (in auv_wrap_pi) and nearbyintf (servo_units) are libm's,
     * value for value: a sweep over all bit patterns (NaN, inf, subnormals, huge values), the
     * 64 floats from each multiple of pi up to 2048 pi (and from it + 1/2: the ties), every
     * k / 1024 in [-8192, 8192) */
#ifdef AUV_REAL_FLOAT
    uint32_t u;
    long n = 0;
    int k;
    (void)unused;
    for (u = 0u; u < 0xFFFFFFFFu - 613u; u += 613u) { /* 7 million patterns of the 2^32 */
        const float a = f_of_bits(u);
        const float w = auv_wrap_pi(a), r = ref_wrap_pi(a);
        if (!same_fbits(w, r) && !(isnan(w) && isnan(r)))
            fail_msg("wrap_pi(%a): %a, with fmodf %a", (double)a, (double)w, (double)r);
        if (!same_fbits(auv_nearbyintf(a), nearbyintf(a)) && !(isnan(a)))
            fail_msg("nearbyintf(%a): %a vs %a", (double)a, (double)auv_nearbyintf(a), (double)nearbyintf(a));
        n++;
    }
    for (k = -2048; k <= 2048; k++) { /* every float next to k pi and to k pi + 1/2 */
        float a = (float)k * AUV_R(3.141592653589793);
        int j;
        for (j = 0; j < 64; j++) {
            const float b = a, c = a + R(0.5);
            if (!same_fbits(auv_wrap_pi(b), ref_wrap_pi(b))) fail_msg("wrap_pi(%a)", (double)b);
            if (!same_fbits(auv_nearbyintf(c), nearbyintf(c))) fail_msg("nearbyintf(%a)", (double)c);
            a = nextafterf(a, INFINITY);
            n++;
        }
    }
    for (u = 0u; u < (1u << 24); u++) { /* k / 1024 for every k in [-2^23, 2^23) */
        const float a = (float)u * R(0.0009765625) - R(8192.0); /* k / 1024 in [-8192, 8192) */
        if (!same_fbits(auv_wrap_pi(a), ref_wrap_pi(a))) fail_msg("wrap_pi(%a)", (double)a);
        if (!same_fbits(auv_nearbyintf(a), nearbyintf(a))) fail_msg("nearbyintf(%a)", (double)a);
        n++;
    }
    print_message("%ld floats: wrap_pi (own fmodf) and nearbyintf as libm's\n", n);
#else
    (void)unused;
    skip(); /* the double build uses libm's fmod and nearbyint */
#endif
}

static void test_local_path(void **unused)
{
    auv_path p;
    auv_path_point pp;
    (void)unused;
    auv_path_local(&p, R(2.0), R(20.0), R(0.1), R(0.04));
    auv_path_frame(&p, R(4.0), &pp);
    /* x_d = s, z_d = 20 + 0.1 * 2 + 0.5 * 0.04 * 4 = 20.28, slope 0.18 */
    assert_true(fabs((double)pp.x_d - 4.0) < 1e-6 && fabs((double)pp.z_d - 20.28) < 1e-5);
    assert_true(fabs((double)pp.v_d + atan(0.18)) < 1e-6);
    assert_true(fabs((double)pp.kappa + 0.04 / pow(1.0 + 0.18 * 0.18, 1.5)) < 1e-6);
}

/* ---- fin-servo codec against tests/vectors/can_frames.txt ---------------------------- */
static const char *kv(const char *line, const char *key)
{
    char pat[40];
    const char *p;
    snprintf(pat, sizeof pat, " %s=", key);
    p = strstr(line, pat);
    return p == NULL ? NULL : p + strlen(pat);
}

static size_t hex_bytes(const char *p, uint8_t *out, size_t max)
{
    size_t n = 0;
    unsigned v;
    while (p != NULL && n < max && sscanf(p, "%2x", &v) == 1) {
        out[n++] = (uint8_t)v;
        p += 2;
    }
    return n;
}

static long kv_long(const char *line, const char *key)
{
    const char *p = kv(line, key);
    assert_non_null(p);
    return strtol(p, NULL, 10);
}

/* servo_units of a physical value agrees with the raw value cantools encoded: exactly in the
 * double build, within one LSB in the float build */
static void assert_raw_close(long conv, long dec)
{
    if (AUV_REAL_IS_FLOAT) {
        assert_true(labs(conv - dec) <= 1);
    } else {
        assert_int_equal(conv, dec);
    }
}

static void check_angle(const char *line, const char *key, int16_t dec)
{
    int16_t raw = 0;
    const char *p = kv(line, key);
    assert_non_null(p);
    assert_int_equal(servo_units_angle_to_raw((auv_real)strtod(p, NULL), &raw), AUV_OK);
    assert_raw_close(raw, dec);
}

static void test_servo_codec_vectors(void **unused)
{
    static const struct {
        const char *reason;
        int code;
    } reasons[] = {{"extended_id", AUV_E_CAN_EXTENDED_ID}, {"unknown_id", AUV_E_CAN_UNKNOWN_ID},
                   {"wrong_length", AUV_E_CAN_WRONG_LENGTH}, {"bad_crc", AUV_E_CAN_BAD_CRC},
                   {"reserved_bits", AUV_E_CAN_RESERVED_BITS},
                   {"out_of_range", AUV_E_OUT_OF_RANGE}};
    const char *dir = getenv("AUV_VECTORS");
    char path[512], line[512];
    FILE *fp;
    int n_enc = 0, n_rej = 0;
    (void)unused;
    if (dir == NULL) {
        skip();
    }
    snprintf(path, sizeof path, "%s/can_frames.txt", dir);
    fp = fopen(path, "r");
    assert_non_null(fp);
    while (fgets(line, sizeof line, fp) != NULL) {
        uint8_t data[16], again[8];
        size_t len = hex_bytes(kv(line, "data"), data, sizeof data);
        if (strncmp(line, "encode FIN_CMD ", 15) == 0) {
            servo_cmd_t c;
            assert_int_equal(len, 8);
            assert_int_equal(servo_decode_cmd(SERVO_CMD_ID, 0, data, len, &c), AUV_OK);
            assert_int_equal(servo_encode_cmd(&c, again), AUV_OK);
            assert_memory_equal(again, data, 8);
            check_angle(line, "angle_deg", c.angle_cdeg);
            assert_int_equal(c.counter, kv_long(line, "counter"));
            assert_int_equal((long)c.step, kv_long(line, "step"));
            n_enc++;
        } else if (strncmp(line, "encode FIN_STATUS ", 18) == 0) {
            servo_status_t st;
            assert_int_equal(servo_decode_status(SERVO_STATUS_ID, 0, data, len, &st), AUV_OK);
            assert_int_equal(servo_encode_status(&st, again), AUV_OK);
            assert_memory_equal(again, data, 8);
            check_angle(line, "meas_deg", st.meas_cdeg);
            check_angle(line, "tracked_deg", st.tracked_cdeg);
            assert_int_equal(st.state, kv_long(line, "state"));
            n_enc++;
        } else if (strncmp(line, "encode FIN_HEARTBEAT ", 21) == 0) {
            servo_heartbeat_t hb;
            uint8_t cur = 0, volt = 0;
            assert_int_equal(servo_decode_heartbeat(SERVO_HEARTBEAT_ID, 0, data, len, &hb), AUV_OK);
            assert_int_equal(servo_encode_heartbeat(&hb, again), AUV_OK);
            assert_memory_equal(again, data, 8);
            assert_int_equal(servo_units_current_to_raw(
                                 (auv_real)strtod(kv(line, "current_a"), NULL), &cur), AUV_OK);
            assert_int_equal(servo_units_voltage_to_raw(
                                 (auv_real)strtod(kv(line, "voltage_v"), NULL), &volt), AUV_OK);
            assert_raw_close(cur, hb.current_raw);
            assert_raw_close(volt, hb.voltage_raw);
            assert_int_equal(hb.temperature_c, kv_long(line, "temperature_c"));
            n_enc++;
        } else if (strncmp(line, "reject ", 7) == 0) {
            unsigned id = 0;
            const char *reason = kv(line, "reason");
            int want = 0, got;
            size_t i;
            servo_cmd_t c;
            servo_status_t st;
            servo_heartbeat_t hb;
            assert_int_equal(sscanf(line + 7, "%x", &id), 1);
            for (i = 0; i < sizeof reasons / sizeof reasons[0]; i++) {
                if (strncmp(reason, reasons[i].reason, strlen(reasons[i].reason)) == 0) {
                    want = -reasons[i].code;
                }
            }
            assert_true(want < 0);
            if (id == SERVO_STATUS_ID) {
                got = servo_decode_status(id, (int)kv_long(line, "ext"), data, len, &st);
            } else if (id == SERVO_HEARTBEAT_ID) {
                got = servo_decode_heartbeat(id, (int)kv_long(line, "ext"), data, len, &hb);
            } else {
                got = servo_decode_cmd(id, (int)kv_long(line, "ext"), data, len, &c);
            }
            assert_int_equal(got, want);
            n_rej++;
        }
    }
    fclose(fp);
    print_message("%d frames re-encoded byte for byte, %d rejections (%s build)\n", n_enc, n_rej,
                  AUV_REAL_IS_FLOAT ? "float" : "double");
    assert_true(n_enc >= 25 && n_rej >= 10);
}

static void test_servo_units_refusals(void **unused)
{
    int16_t a = 7;
    uint8_t u = 7;
    (void)unused;
    assert_int_equal(servo_units_angle_to_raw((auv_real)NAN, &a), -AUV_E_NONFINITE);
    assert_int_equal(servo_units_angle_to_raw(R(180.5), &a), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(servo_units_rad_to_raw(R(3.2), &a), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(servo_units_current_to_raw(-R(0.01), &u), -AUV_E_OUT_OF_RANGE);
    assert_int_equal(servo_units_voltage_to_raw((auv_real)INFINITY, &u), -AUV_E_NONFINITE);
    assert_int_equal(a, 7); /* untouched on error */
    assert_int_equal(u, 7);
    assert_int_equal(servo_units_angle_to_raw(R(0.0), NULL), -AUV_E_ARG);
    assert_int_equal(servo_units_angle_to_raw(-R(180.0), &a), AUV_OK);
    assert_int_equal(a, -SERVO_ANGLE_RAW_MAX);
    /* ties to even, on the quotient as rounded in the build's real type (as cantools: v / 0.01) */
    assert_int_equal(servo_units_angle_to_raw(R(0.025), &a), AUV_OK); /* 2.5 -> 2 */
    assert_int_equal(a, 2);
    assert_int_equal(servo_units_angle_to_raw(R(0.145), &a), AUV_OK); /* double 14.4999.. */
    assert_int_equal(a, 14);                                           /* float 14.5 -> 14 */
    assert_int_equal(servo_units_angle_to_raw(R(0.045), &a), AUV_OK); /* double 4.5 -> 4 */
    assert_int_equal(a, AUV_REAL_IS_FLOAT ? 5 : 4);                   /* float 4.5000005 */
}

static int close_enough(double a, double b)
{
    if (isnan(a) && isnan(b)) return 1;
    if (a >= b && a <= b) return 1;
    return fabs(a - b) <= 1e-15 + 1e-12 * fabs(b);
}

static void test_vectors(void **unused)
{
    const char *dir = getenv("AUV_VECTORS");
    char path[512];
    static char line[1 << 16];
    static auv_vec_case c;
    static auv_state st;
    FILE *fp;
    int n = 0, rc;
    double worst = 0.0;
    (void)unused;
    if (dir == NULL) {
        print_message("AUV_VECTORS not set: vectors skipped\n");
        skip();
    }
    snprintf(path, sizeof path, "%s/step.txt", dir);
    fp = fopen(path, "r");
    assert_non_null(fp);
    while (fgets(line, sizeof line, fp) != NULL) {
        auv_output out;
        int i, r, nr;
        rc = auv_vec_parse(line, &c);
        if (rc == 0) continue;
        assert_int_equal(rc, 1);
        st = c.in;
        auv_step(&c.cfg, &st, &c.m, &out);
        n++;
        if (c.status < 0) {
            assert_int_equal(out.status, AUV_STATUS_NONFINITE_UPDATE);
            continue;
        }
        if (AUV_REAL_IS_FLOAT) {
            /* float: only check the refusals and the finiteness of an accepted step */
            if (c.status == 1) assert_int_equal(out.status, 1);
            if (out.status == 0) assert_true(isfinite(out.delta_c) && isfinite(st.s));
            assert_true(isfinite(out.delta_c));
            continue;
        }
        if (out.status != c.status) fail_msg("%s: status %d, expected %d", c.name, out.status, c.status);
        if (!close_enough((double)out.delta_c, c.delta_c))
            fail_msg("%s: delta_c %a expected %a", c.name, (double)out.delta_c, c.delta_c);
        nr = c.n_rules;
        {
            double got[3 + 7 + AUV_N_FLT];
            got[0] = (double)st.s; got[1] = (double)st.E_hat; got[2] = (double)st.delta_c;
            for (i = 0; i < 7; i++) got[3 + i] = (double)st.hist[i];
            for (i = 0; i < AUV_N_FLT; i++) got[10 + i] = (double)st.flt[i];
            for (i = 0; i < 3; i++) if (!close_enough(got[i], c.exp_state[i])) fail_msg("%s: state[%d] %a vs %a", c.name, i, got[i], c.exp_state[i]);
            for (i = 0; i < 7; i++) if (!close_enough(got[3 + i], c.exp_state[7 + i])) fail_msg("%s: hist[%d]", c.name, i);
            for (i = 0; i < AUV_N_FLT; i++) if (!close_enough(got[10 + i], c.exp_state[14 + i])) fail_msg("%s: flt[%d] %a vs %a", c.name, i, got[10 + i], c.exp_state[14 + i]);
        }
        assert_int_equal(st.has_hist, c.out.has_hist);
        assert_int_equal(st.steps, c.out.steps);
        assert_int_equal(st.rejected, c.out.rejected);
        assert_int_equal(st.nonfinite, c.out.nonfinite);
        for (i = 0; i < 3; i++) {
            for (r = 0; r < nr; r++) {
                double e = c.exp_state[AUV_VEC_W0 + i * nr + r];
                if (!close_enough((double)st.W[i][r], e)) fail_msg("%s: W[%d][%d] %a vs %a", c.name, i, r, (double)st.W[i][r], e);
            }
        }
        if (c.has_diag && out.status == 0) {
            const auv_real *g = &out.diag.g.x_d;
            double d[29];
            for (i = 0; i < 18; i++) d[i] = (double)g[i];
            d[18] = out.diag.A; d[19] = out.diag.delta_0; d[20] = out.diag.delta_1A;
            d[21] = out.diag.E_sgn; d[22] = out.diag.comp; d[23] = out.diag.delta_ca;
            d[24] = out.diag.saturated; d[25] = out.diag.E_hat;
            for (i = 0; i < 3; i++) d[26 + i] = out.diag.w_norm[i];
            for (i = 0; i < 29; i++) {
                if (!close_enough(d[i], c.diag[i])) fail_msg("%s: diag[%d] %a vs %a", c.name, i, d[i], c.diag[i]);
                if (fabs(c.diag[i]) > 0.0 && isfinite(c.diag[i])) {
                    double rel = fabs(d[i] - c.diag[i]) / fabs(c.diag[i]);
                    if (rel > worst) worst = rel;
                }
            }
        }
    }
    fclose(fp);
    print_message("%d step vectors (%s build), worst relative diag error %.3e\n", n,
                  AUV_REAL_IS_FLOAT ? "float" : "double", worst);
    assert_true(n > 100);
}

/* a double the same to the last bit (NaN payloads and -0.0 included) */
static int same_bits(double a, double b) { return memcmp(&a, &b, sizeof a) == 0; }

static void test_seabed_vectors(void **unused)
{
    /* tests/vectors/seabed.txt (SB_ENABLE = 1): double build bit for bit (the state, the grid,
     * the command, the law's terms, the seabed terms; the logged norms of W within 1e-12);
     * float build: the status and a finite command */
    const char *dir = getenv("AUV_VECTORS");
    char path[512];
    static char line[1 << 16];
    static auv_vec_sb_case sc;
    static auv_state st;
    FILE *fp;
    int n = 0, rc, i, r, ok_steps = 0;
    (void)unused;
    if (dir == NULL) {
        print_message("AUV_VECTORS not set: seabed vectors skipped\n");
        skip();
    }
    snprintf(path, sizeof path, "%s/seabed.txt", dir);
    fp = fopen(path, "r");
    assert_non_null(fp);
    while (fgets(line, sizeof line, fp) != NULL) {
        const auv_vec_case *c = &sc.c;
        auv_output out;
        rc = auv_vec_parse_sb(line, &sc);
        if (rc == 0) continue;
        assert_int_equal(rc, 1);
        st = c->in;
        auv_step_rng(&c->cfg, &st, &c->m, c->cfg.h, sc.has_rng ? &sc.rng : NULL, &out);
        n++;
        if (AUV_REAL_IS_FLOAT && c->status != AUV_STATUS_REJECTED_INPUT
            && !(isfinite(c->m.t) && isfinite(c->m.x) && isfinite(c->m.z) && isfinite(c->m.theta)
                 && isfinite(c->m.u) && isfinite(c->m.w) && isfinite(c->m.q))) {
            /* a measurement beyond the float range (x = 1.7e308): float refuses it as input */
            assert_int_equal(out.status, AUV_STATUS_REJECTED_INPUT);
            continue;
        }
        if (out.status != c->status) fail_msg("%s: status %d, expected %d", c->name, out.status, c->status);
        assert_true(isfinite(out.delta_c));
        if (out.status == AUV_STATUS_OK) ok_steps++;
        if (AUV_REAL_IS_FLOAT) continue;
        if (!same_bits((double)out.delta_c, c->delta_c))
            fail_msg("%s: delta_c %a expected %a", c->name, (double)out.delta_c, c->delta_c);
        if (!same_bits(st.s, (double)c->out.s) || !same_bits(st.E_hat, (double)c->out.E_hat) || !same_bits(st.delta_c, (double)c->out.delta_c))
            fail_msg("%s: s / E_hat / delta_c", c->name);
        for (i = 0; i < AUV_HIST_LEN; i++) if (!same_bits(st.hist[i], (double)c->out.hist[i])) fail_msg("%s: hist[%d]", c->name, i);
        for (i = 0; i < AUV_N_FLT; i++) if (!same_bits(st.flt[i], (double)c->out.flt[i])) fail_msg("%s: flt[%d]", c->name, i);
        assert_int_equal(st.has_hist, c->out.has_hist);
        assert_int_equal(st.steps, c->out.steps);
        assert_int_equal(st.rejected, c->out.rejected);
        assert_int_equal(st.nonfinite, c->out.nonfinite);
        for (i = 0; i < 3; i++)
            for (r = 0; r < c->n_rules; r++)
                if (!same_bits(st.W[i][r], (double)c->out.W[i][r])) fail_msg("%s: W[%d][%d] %a vs %a", c->name, i, r, (double)st.W[i][r], (double)c->out.W[i][r]);
        assert_int_equal(st.has_sb, c->out.has_sb);
        if (c->out.has_sb && memcmp(&st.sb, &c->out.sb, sizeof st.sb) != 0) {
            for (i = 0; i < AUV_SB_N_CELLS; i++)
                if (!same_bits(st.sb.cell_b[i], (double)c->out.sb.cell_b[i]) || !same_bits(st.sb.cell_n[i], (double)c->out.sb.cell_n[i])
                    || !same_bits(st.sb.cell_i[i], (double)c->out.sb.cell_i[i]))
                    fail_msg("%s: sb cell %d: %a %a %a vs %a %a %a", c->name, i, (double)st.sb.cell_i[i], (double)st.sb.cell_b[i],
                             (double)st.sb.cell_n[i], (double)c->out.sb.cell_i[i], (double)c->out.sb.cell_b[i], (double)c->out.sb.cell_n[i]);
            fail_msg("%s: sb (z0 %a vs %a, z1 %a vs %a, accepted %u vs %u)", c->name, (double)st.sb.z0, (double)c->out.sb.z0,
                     (double)st.sb.z1, (double)c->out.sb.z1, (unsigned)st.sb.accepted, (unsigned)c->out.sb.accepted);
        }
        if (c->has_diag) {
            const auv_real *g = &out.diag.g.x_d;
            double d[26];
            assert_int_equal(out.diag.has_sb, 1);
            for (i = 0; i < 18; i++) d[i] = g[i];
            d[18] = out.diag.A; d[19] = out.diag.delta_0; d[20] = out.diag.delta_1A;
            d[21] = out.diag.E_sgn; d[22] = out.diag.comp; d[23] = out.diag.delta_ca;
            d[24] = out.diag.saturated; d[25] = out.diag.E_hat;
            for (i = 0; i < 26; i++)
                if (!same_bits(d[i], c->diag[i])) fail_msg("%s: diag[%d] %a vs %a", c->name, i, d[i], c->diag[i]);
            for (i = 0; i < 3; i++)
                if (!close_enough((double)out.diag.w_norm[i], c->diag[26 + i])) fail_msg("%s: w_norm[%d]", c->name, i);
            if (memcmp(&out.diag.sb, &sc.terms, sizeof sc.terms) != 0)
                fail_msg("%s: seabed terms (b_under %a vs %a, b_ahead %a vs %a, rise %a vs %a, z2 %a vs %a)", c->name,
                         (double)out.diag.sb.b_under, (double)sc.terms.b_under, (double)out.diag.sb.b_ahead, (double)sc.terms.b_ahead,
                         (double)out.diag.sb.rise, (double)sc.terms.rise, (double)out.diag.sb.z2, (double)sc.terms.z2);
        }
    }
    fclose(fp);
    print_message("%d seabed step vectors (%s build), %d accepted steps\n", n,
                  AUV_REAL_IS_FLOAT ? "float" : "double", ok_steps);
    assert_true(n > 50 && ok_steps > 40);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_params_defaults_valid),
        cmocka_unit_test(test_param_check),
        cmocka_unit_test(test_primitives),
        cmocka_unit_test(test_basis_sums_to_one),
        cmocka_unit_test(test_step_rejects_nonfinite),
        cmocka_unit_test(test_step_saturates_and_refuses_overflow),
        cmocka_unit_test(test_backstepping_zero_speed),
        cmocka_unit_test(test_step_dt_equals_h_is_auv_step),
        cmocka_unit_test(test_step_dt_is_a_config_of_that_period),
        cmocka_unit_test(test_step_dt_refuses_bad_periods),
        cmocka_unit_test(test_filters_first_sample_and_recurrence),
        cmocka_unit_test(test_gain_schedule),
        cmocka_unit_test(test_anti_windup),
        cmocka_unit_test(test_prior_of_w1_in_init),
        cmocka_unit_test(test_error_codes_unique),
        cmocka_unit_test(test_abi_layout),
        cmocka_unit_test(test_seabed_off_is_auv_step_dt),
        cmocka_unit_test(test_seabed_reject_reasons),
        cmocka_unit_test(test_seabed_refused_step_restores_the_grid),
        cmocka_unit_test(test_local_path),
        cmocka_unit_test(test_float_exact_replacements),
        cmocka_unit_test(test_servo_codec_vectors),
        cmocka_unit_test(test_servo_units_refusals),
        cmocka_unit_test(test_vectors),
        cmocka_unit_test(test_seabed_vectors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
