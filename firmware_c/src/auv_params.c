/* The parameter table and its validation (autopilot/params.py: ParamDef.check, Params). */
#include "auv_internal.h"

#define AUV_ROW(NAME, IS_INT, DEF, MIN, MAX, UNIT, RESET) {#NAME, DEF, MIN, MAX, UNIT, IS_INT, RESET},
static const auv_param_def auv_table[AUV_N_PARAMS] = {AUV_PARAM_TABLE(AUV_ROW)};
#undef AUV_ROW

/* The table, the enum and the fixed sizes agree (checked at compile time). */
#define AUV_ONE(NAME, IS_INT, DEF, MIN, MAX, UNIT, RESET) +1
AUV_STATIC_ASSERT((0 AUV_PARAM_TABLE(AUV_ONE)) == AUV_N_PARAMS, table_size);
#undef AUV_ONE
AUV_STATIC_ASSERT(AUV_P__COUNT == AUV_N_PARAMS, enum_size);
/* At most Python's MAX_RULES (shared.toml, also checked by auv_shared_gen.h); at least the
 * default configuration (3 MF ** 3 inputs). */
AUV_STATIC_ASSERT(AUV_MAX_RULES <= AUV_MAX_RULES_TABLE && AUV_MAX_RULES >= 27,
                  max_rules_within_python_max_rules);
AUV_STATIC_ASSERT(AUV_MAX_MF >= 1 && AUV_MAX_MF <= AUV_MAX_RULES, max_mf);

const auv_param_def *auv_param_def_get(int idx)
{
    if (idx < 0 || idx >= AUV_N_PARAMS) {
        return NULL;
    }
    return &auv_table[idx];
}

static char auv_upper(char c) { return (c >= 'a' && c <= 'z') ? (char)(c - 'a' + 'A') : c; }

int auv_param_index(const char *name)
{
    int i;
    if (name == NULL) {
        return -AUV_E_UNKNOWN_PARAM;
    }
    for (i = 0; i < AUV_N_PARAMS; i++) {
        const char *a = auv_table[i].name;
        const char *b = name;
        while (*a != '\0' && *a == auv_upper(*b)) {
            a++;
            b++;
        }
        if (*a == '\0' && *b == '\0') {
            return i;
        }
    }
    return -AUV_E_UNKNOWN_PARAM;
}

int8_t auv_param_check(int idx, auv_real value, auv_real *out)
{
    const auv_param_def *d = auv_param_def_get(idx);
    auv_real v = value;
    if (d == NULL) {
        return -AUV_E_UNKNOWN_PARAM;
    }
    if (!auv_isfinite(v)) {
        return -AUV_E_NONFINITE;
    }
    if (d->is_int && v > R_FLOOR(v)) { /* v != floor(v) for a finite v */
        return -AUV_E_NOT_INTEGER;
    }
    if (!(d->min <= v && v <= d->max)) {
        return -AUV_E_OUT_OF_RANGE;
    }
    if (out != NULL) {
        /* float(int(v)): integral values (and -0.0 -> 0.0) for int rows */
        *out = d->is_int ? (auv_real)(long)v : v;
    }
    return AUV_OK;
}

void auv_params_default(auv_params *p)
{
    int i;
    if (p == NULL) {
        return;
    }
    for (i = 0; i < AUV_N_PARAMS; i++) {
        p->v[i] = auv_table[i].def;
    }
}

static int auv_popcount6(int mask)
{
    int n = 0;
    int i;
    for (i = 0; i < AUV_N_FUZZY_INPUTS; i++) {
        n += (mask >> i) & 1;
    }
    return n;
}

long auv_params_n_rules(const auv_params *p)
{
    int n_in = auv_popcount6((int)p->v[AUV_P_FZ_IN_MASK]);
    long n_mf = (long)p->v[AUV_P_FZ_N_MF];
    long rules = 1;
    int i;
    for (i = 0; i < n_in; i++) {
        rules *= n_mf;
    }
    return rules;
}

/* _check_structure */
static int8_t auv_check_structure(const auv_params *p)
{
    if (auv_params_n_rules(p) > AUV_MAX_RULES) {
        return -AUV_E_TOO_MANY_RULES;
    }
    return AUV_OK;
}

int8_t auv_params_set(auv_params *p, int idx, auv_real value)
{
    auv_params tmp;
    auv_real v;
    int8_t e;
    if (p == NULL) {
        return -AUV_E_ARG;
    }
    e = auv_param_check(idx, value, &v);
    if (e != AUV_OK) {
        return e;
    }
    tmp = *p;
    tmp.v[idx] = v;
    e = auv_check_structure(&tmp);
    if (e != AUV_OK) {
        return e;
    }
    p->v[idx] = v;
    return AUV_OK;
}

int8_t auv_params_validate(const auv_params *p, int *bad_idx)
{
    int i;
    int8_t e;
    if (bad_idx != NULL) {
        *bad_idx = -1;
    }
    if (p == NULL) {
        return -AUV_E_ARG;
    }
    for (i = 0; i < AUV_N_PARAMS; i++) {
        e = auv_param_check(i, p->v[i], NULL);
        if (e != AUV_OK) {
            if (bad_idx != NULL) {
                *bad_idx = i;
            }
            return e;
        }
    }
    return auv_check_structure(p);
}
