/* The fuzzy basis xi of Lemma 1 (autopilot/fuzzy.py): per-input softmax of Gaussian
 * memberships with the maximum subtracted, inputs clipped 1000 sigma beyond the outer centres,
 * Kronecker product with the first input slowest, products accumulated as ((1.0*a)*b)*c. */
#include "auv_internal.h"

AUV_STATIC_ASSERT(AUV_N_FUZZY_INPUTS == 6, six_candidate_inputs);

int8_t auv_basis_init(auv_basis *b, int mask, int n_mf, const auv_real ranges[6])
{
    int i, j, k = 0;
    long rules = 1;
    if (b == NULL || ranges == NULL) {
        return -AUV_E_ARG;
    }
    if (!(1 <= mask && mask < (1 << AUV_N_FUZZY_INPUTS)) || n_mf < 1 || n_mf > AUV_MAX_MF) {
        return -AUV_E_BASIS;
    }
    for (i = 0; i < AUV_N_FUZZY_INPUTS; i++) {
        if (!(ranges[i] > AUV_R(0.0)) || !auv_isfinite(ranges[i])) {
            return -AUV_E_BASIS;
        }
    }
    for (i = 0; i < AUV_N_FUZZY_INPUTS; i++) {
        if (((mask >> i) & 1) != 0) {
            rules *= n_mf;
        }
    }
    if (rules > AUV_MAX_RULES) {
        return -AUV_E_TOO_MANY_RULES;
    }
    b->n_mf = n_mf;
    b->n_rules = (int)rules;
    /* every slot zero first (the unused inputs and membership functions stay so) */
    for (i = 0; i < AUV_N_FUZZY_INPUTS; i++) {
        b->input[i] = 0;
        b->sigma[i] = b->lo[i] = b->hi[i] = AUV_R(0.0);
        for (j = 0; j < AUV_MAX_MF; j++) {
            b->centre[i][j] = AUV_R(0.0);
        }
    }
    for (i = 0; i < AUV_N_FUZZY_INPUTS; i++) {
        const auv_real r = ranges[i];
        auv_real sig;
        if (((mask >> i) & 1) == 0) {
            continue;
        }
        b->input[k] = i;
        /* centres(): evenly spread over [-r, r], sigma = spacing (r for one MF) */
        if (n_mf == 1) {
            sig = r; /* the one centre at 0 */
        } else {
            sig = AUV_R(2.0) * r / (auv_real)(n_mf - 1);
            for (j = 0; j < n_mf; j++) {
                b->centre[k][j] = -r + (auv_real)j * sig;
            }
        }
        b->sigma[k] = sig;
        b->lo[k] = b->centre[k][0] - AUV_CLIP_SIGMAS * sig;
        b->hi[k] = b->centre[k][n_mf - 1] + AUV_CLIP_SIGMAS * sig;
        k++;
    }
    b->n_in = k;
    return AUV_OK;
}

void auv_basis_memberships(const auv_basis *b, int k, auv_real x, auv_real m[AUV_MAX_MF])
{
    const int n = b->n_mf;
    const auv_real sig = b->sigma[k];
    auv_real a[AUV_MAX_MF];
    auv_real amax, tot;
    int j;
    if (x < b->lo[k]) {
        x = b->lo[k];
    } else if (x > b->hi[k]) {
        x = b->hi[k];
    }
    for (j = 0; j < n; j++) {
        const auv_real d = (x - b->centre[k][j]) / sig;
        a[j] = AUV_R(-0.5) * (d * d);
    }
    amax = a[0]; /* Python max(): the first element unless a later one is greater */
    for (j = 1; j < n; j++) {
        if (a[j] > amax) {
            amax = a[j];
        }
    }
    tot = AUV_R(0.0);
    for (j = 0; j < n; j++) {
        m[j] = R_EXP(a[j] - amax);
        tot += m[j];
    }
    for (j = 0; j < n; j++) {
        m[j] = m[j] / tot;
    }
}

void auv_basis_eval(const auv_basis *b, const auv_real signals[6], auv_real xi[AUV_MAX_RULES])
{
    auv_real m[AUV_MAX_MF];
    int len = 1;
    int k, a, j;
    xi[0] = AUV_R(1.0);
    for (k = 0; k < b->n_in; k++) {
        auv_basis_memberships(b, k, signals[b->input[k]], m);
        /* xi = [a * b for a in xi for b in m], in place from the end */
        for (a = len - 1; a >= 0; a--) {
            const auv_real xa = xi[a];
            for (j = b->n_mf - 1; j >= 0; j--) {
                xi[a * b->n_mf + j] = xa * m[j];
            }
        }
        len *= b->n_mf;
    }
}
