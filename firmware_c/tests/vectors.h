/* Reader of tests/vectors/step.txt for the C tests (see tools/gen_vectors.py for the format). */
#ifndef AUV_TEST_VECTORS_H
#define AUV_TEST_VECTORS_H
#include "auv_core.h"

/* exp_state: s, E_hat, delta_c, has_hist, steps, rejected, nonfinite, hist(7), flt(4), W */
#define AUV_VEC_W0 (3 + 4 + 7 + AUV_N_FLT)

typedef struct {
    char name[64];
    auv_config cfg;
    auv_state in, out;
    auv_measurement m;
    int status;          /* -1: the Python core raised */
    double delta_c;
    int has_diag;
    double diag[29];
    int n_rules;
    double exp_state[AUV_VEC_W0 + 3 * AUV_MAX_RULES]; /* the expected state in double */
} auv_vec_case;

/* Parse one line; 1 on success, 0 at end, -1 on a malformed line. */
int auv_vec_parse(const char *line, auv_vec_case *c);

/* A line of tests/vectors/seabed.txt (SB_ENABLE = 1): the step case (c.in / c.out carry has_sb
 * and sb, c.out's expected; the path is (40) with the paper's values, dist 1), the ranges, and
 * the expected seabed terms when c.has_diag. */
typedef struct {
    auv_vec_case c;
    int has_rng;
    auv_ranges rng;
    auv_sb_terms terms;
} auv_vec_sb_case;

/* Parse one line of seabed.txt; 1 on success, 0 at end, -1 on a malformed line. */
int auv_vec_parse_sb(const char *line, auv_vec_sb_case *c);
#endif
