/* libFuzzer target (make fuzz): arbitrary bytes -> parameters, state and a measurement
 * sequence. Invariants: no crash / sanitizer report, the command always finite, a committed
 * state (estimates, filter outputs) always finite, statuses in range. */
#include <stdint.h>
#include <stddef.h>
#include <string.h>
#include <math.h>
#include <stdlib.h>
#include "auv_core.h"

static double take(const uint8_t **p, size_t *n)
{
    double v = 0.0;
    if (*n >= sizeof v) {
        memcpy(&v, *p, sizeof v);
        *p += sizeof v;
        *n -= sizeof v;
    }
    return v;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static auv_config cfg;
    static auv_state st;
    auv_params p;
    auv_output out;
    int i;
    if (size < 2) return 0;
    auv_params_default(&p);
    p.v[AUV_P_CTRL_TYPE] = (auv_real)(data[0] % 3);
    if (data[1] & 1) p.v[AUV_P_ROB_SGN_BL] = AUV_R(0.05);
    if (data[1] & 2) p.v[AUV_P_ROB_PROJ_W] = AUV_R(1.0);
    if (data[1] & 4) p.v[AUV_P_ROB_LEAK] = AUV_R(0.5);
    if (data[1] & 8) p.v[AUV_P_GUID_ACC_EST] = AUV_R(1.0);
    /* the terms beyond the paper: anti-windup, input filters, gain schedule, prior of w1 */
    if (data[1] & 16) p.v[AUV_P_ROB_AW] = AUV_R(1.0);
    if (data[1] & 32) p.v[AUV_P_ROB_AW] = AUV_R(2.0);
    if (data[1] & 64) {
        p.v[AUV_P_FLT_Z_S] = AUV_R(0.3);
        p.v[AUV_P_FLT_TH_S] = AUV_R(0.1);
        p.v[AUV_P_FLT_W_S] = AUV_R(0.3);
        p.v[AUV_P_FLT_Q_S] = AUV_R(0.05);
    }
    if (data[1] & 128) {
        p.v[AUV_P_GS_ZE_M] = AUV_R(1.0);
        p.v[AUV_P_GS_K_FRAC] = AUV_R(0.3);
        p.v[AUV_P_ADAP_W1_PRIOR] = AUV_R(1.0);
    }
    data += 2;
    size -= 2;
    if (auv_config_init(&cfg, &p, NULL, NULL, AUV_R(1.0)) != AUV_OK) abort();
    auv_state_init(&cfg, &st, AUV_R(0.0));
    while (size >= 7 * sizeof(double)) {
        auv_measurement m;
        auv_real *f = &m.t;
        int s;
        for (i = 0; i < 7; i++) f[i] = (auv_real)take(&data, &size);
        s = auv_step(&cfg, &st, &m, &out);
        if (s < 0 || s > 2) abort();
        if (!isfinite(out.delta_c)) abort();
        if (!isfinite(st.s) || !isfinite(st.E_hat)) abort();
        for (i = 0; i < AUV_N_FLT; i++) {
            if (st.has_hist && !isfinite(st.flt[i])) abort();
        }
        for (i = 0; i < cfg.basis.n_rules; i++) {
            if (!isfinite(st.W[0][i]) || !isfinite(st.W[1][i]) || !isfinite(st.W[2][i])) abort();
        }
    }
    return 0;
}
