#include "vectors.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct { const char *p; int err; } tk_t;

static const char *tok(tk_t *t, char *buf, size_t n)
{
    size_t k = 0;
    while (*t->p == ' ') t->p++;
    if (*t->p == '\0' || *t->p == '\n') { t->err = 1; buf[0] = '\0'; return buf; }
    while (*t->p != ' ' && *t->p != '\0' && *t->p != '\n' && k + 1 < n) buf[k++] = *t->p++;
    buf[k] = '\0';
    return buf;
}
static double f(tk_t *t) { char b[64]; return strtod(tok(t, b, sizeof b), NULL); }
static long n(tk_t *t) { char b[64]; return strtol(tok(t, b, sizeof b), NULL, 10); }

static int state(tk_t *t, auv_state *st, double *flat, int *nr)
{
    int i, r;
    double v;
    st->s = (auv_real)(flat[0] = f(t));
    st->E_hat = (auv_real)(flat[1] = f(t));
    st->delta_c = (auv_real)(flat[2] = f(t));
    st->cap = (auv_real)0; /* not in the vectors: every case flies without the capture */
    st->has_hist = (uint32_t)n(t);
    st->steps = (uint32_t)n(t);
    st->rejected = (uint32_t)n(t);
    st->nonfinite = (uint32_t)n(t);
    flat[3] = st->has_hist; flat[4] = st->steps; flat[5] = st->rejected; flat[6] = st->nonfinite;
    for (i = 0; i < 7; i++) st->hist[i] = (auv_real)(flat[7 + i] = f(t));
    for (i = 0; i < AUV_N_FLT; i++) st->flt[i] = (auv_real)(flat[14 + i] = f(t));
    *nr = (int)n(t);
    if (*nr < 1 || *nr > AUV_MAX_RULES) return -1;
    for (i = 0; i < 3; i++) {
        for (r = 0; r < AUV_MAX_RULES; r++) st->W[i][r] = (auv_real)0;
        for (r = 0; r < *nr; r++) {
            v = f(t);
            st->W[i][r] = (auv_real)v;
            flat[AUV_VEC_W0 + i * *nr + r] = v;
        }
    }
    return 0;
}

/* The case's parameters (count, then name value pairs) over the defaults; -1 on an unknown
 * name. A value the setter refuses is written raw: structural pairs may need it first (e.g.
 * N_MF before the mask), and the validation at auv_config_init decides. */
static int params_of(tk_t *t, auv_params *p)
{
    char b[64];
    int npar = (int)n(t), i;
    auv_params_default(p);
    for (i = 0; i < npar; i++) {
        int idx = auv_param_index(tok(t, b, sizeof b));
        double v = f(t);
        if (idx < 0) return -1;
        if (auv_params_set(p, idx, (auv_real)v) != AUV_OK) p->v[idx] = (auv_real)v;
    }
    return 0;
}

int auv_vec_parse(const char *line, auv_vec_case *c)
{
    tk_t t;
    char b[64];
    auv_params p;
    auv_path path;
    double prm[4], dist;
    int i, nr;
    t.p = line;
    t.err = 0;
    if (line[0] == '\0' || line[0] == '\n') return 0;
    memset(c, 0, sizeof *c);
    tok(&t, c->name, sizeof c->name);
    if (params_of(&t, &p) != 0) return -1;
    tok(&t, b, sizeof b);
    for (i = 0; i < 4; i++) prm[i] = f(&t);
    if (strcmp(b, "sin") == 0) {
        auv_path_sinusoid(&path, (auv_real)prm[0], (auv_real)prm[1], (auv_real)prm[2], (auv_real)prm[3]);
    } else {
        auv_path_straight(&path, (auv_real)prm[0], (auv_real)prm[1], (auv_real)prm[2]);
    }
    dist = f(&t);
    if (auv_config_init(&c->cfg, &p, &path, NULL, (auv_real)dist) != AUV_OK) return -1;
    if (state(&t, &c->in, c->exp_state, &nr) != 0) return -1;
    c->m.t = (auv_real)f(&t); c->m.x = (auv_real)f(&t); c->m.z = (auv_real)f(&t);
    c->m.theta = (auv_real)f(&t); c->m.u = (auv_real)f(&t); c->m.w = (auv_real)f(&t);
    c->m.q = (auv_real)f(&t);
    tok(&t, b, sizeof b);
    c->status = strcmp(b, "raise") == 0 ? -1 : atoi(b);
    c->delta_c = f(&t);
    if (state(&t, &c->out, c->exp_state, &nr) != 0) return -1;
    c->n_rules = nr;
    c->has_diag = (int)n(&t);
    if (c->has_diag) {
        for (i = 0; i < 29; i++) c->diag[i] = f(&t);
    }
    return t.err ? -1 : 1;
}

static void sb_state(tk_t *t, auv_state *st)
{
    int i;
    st->has_sb = (uint32_t)n(t);
    if (!st->has_sb) return;
    for (i = 0; i < AUV_SB_N_CELLS; i++) st->sb.cell_i[i] = (auv_real)f(t);
    for (i = 0; i < AUV_SB_N_CELLS; i++) st->sb.cell_b[i] = (auv_real)f(t);
    for (i = 0; i < AUV_SB_N_CELLS; i++) st->sb.cell_n[i] = (auv_real)f(t);
    st->sb.z0 = (auv_real)f(t);
    st->sb.z1 = (auv_real)f(t);
    st->sb.z_hold = (auv_real)f(t);
    st->sb.t_valid = (auv_real)f(t);
    st->sb.z2 = (auv_real)f(t);
    st->sb.zt = (auv_real)f(t);
    st->sb.zt_s = (auv_real)f(t);
    for (i = 0; i < AUV_SB_N_BEAMS; i++) st->sb.pend_b[i] = (auv_real)f(t);
    st->sb.mode = (int32_t)n(t);
    st->sb.accepted = (uint32_t)n(t);
    for (i = 0; i < AUV_SB_N_REJECT; i++) st->sb.rejected[i] = (uint32_t)n(t);
    for (i = 0; i < AUV_SB_N_BEAMS; i++) st->sb.pend_n[i] = (uint32_t)n(t);
    /* the vectors carry no forward-sonar obstacle (none of their steps has a forward reading) */
    st->sb.fwd_x = (auv_real)NAN;
    st->sb.fwd_b = (auv_real)NAN;
    st->sb.fwd_px = (auv_real)0.0;
    st->sb.fwd_pb = (auv_real)0.0;
    st->sb.fwd_pn = 0u;
    st->sb.fwd_nr = 0u;
}

int auv_vec_parse_sb(const char *line, auv_vec_sb_case *sc)
{
    tk_t t;
    auv_params p;
    auv_vec_case *c = &sc->c;
    int i, nr;
    t.p = line;
    t.err = 0;
    if (line[0] == '\0' || line[0] == '\n') return 0;
    memset(sc, 0, sizeof *sc);
    tok(&t, c->name, sizeof c->name);
    if (params_of(&t, &p) != 0) return -1;
    if (auv_config_init(&c->cfg, &p, NULL, NULL, (auv_real)1.0) != AUV_OK) return -1;
    if (state(&t, &c->in, c->exp_state, &nr) != 0) return -1;
    sb_state(&t, &c->in);
    c->m.t = (auv_real)f(&t); c->m.x = (auv_real)f(&t); c->m.z = (auv_real)f(&t);
    c->m.theta = (auv_real)f(&t); c->m.u = (auv_real)f(&t); c->m.w = (auv_real)f(&t);
    c->m.q = (auv_real)f(&t);
    sc->has_rng = (int)n(&t);
    if (sc->has_rng) {
        sc->rng.mode = (int32_t)n(&t);
        for (i = 0; i < AUV_SB_N_BEAMS; i++) sc->rng.r[i] = (auv_real)f(&t);
        for (i = 0; i < AUV_SB_N_BEAMS; i++) sc->rng.age[i] = (auv_real)f(&t);
    }
    sc->rng.fwd_r = (auv_real)NAN; /* no forward reading in the vectors */
    sc->rng.fwd_age = (auv_real)0.0;
    c->status = (int)n(&t);
    c->delta_c = f(&t);
    if (state(&t, &c->out, c->exp_state, &nr) != 0) return -1;
    sb_state(&t, &c->out);
    c->n_rules = nr;
    c->has_diag = (int)n(&t);
    if (c->has_diag) {
        for (i = 0; i < 29; i++) c->diag[i] = f(&t);
        sc->terms.b_under = (auv_real)f(&t);
        sc->terms.alt_hat = (auv_real)f(&t);
        sc->terms.alt_min = (auv_real)f(&t);
        sc->terms.b_ahead = (auv_real)f(&t);
        sc->terms.rise = (auv_real)f(&t);
        sc->terms.z_t = (auv_real)f(&t);
        sc->terms.z2 = (auv_real)f(&t);
        sc->terms.z2_cmd = (auv_real)f(&t);
        sc->terms.t_valid = (auv_real)f(&t);
        sc->terms.accepted = (uint32_t)n(&t);
        for (i = 0; i < AUV_SB_N_REJECT; i++) sc->terms.rejected[i] = (uint32_t)n(&t);
        sc->terms.z_env = (auv_real)NAN; /* no forward obstacle in the vectors */
    }
    return t.err ? -1 : 1;
}
