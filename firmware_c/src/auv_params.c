/* The parameter table and its validation (autopilot/params.py: ParamDef.check, Params). */
#include "auv_internal.h"

/* The table (auv_params_gen.h), stored by column so that a firmware image links only what it
 * reads: the defaults, the bounds and the integer flags (auv_params_default, auv_param_check);
 * the names (auv_param_index, auv_param_name, auv_param_def_get) are one string of
 * NUL-terminated names, each found by its 16-bit offset, a section of its own that the linker
 * drops when nothing looks a parameter up by name. The units are not stored (the library never
 * reads them; they are the AUV_PARAM_TABLE rows' documentation). */
#define AUV_COL_DEF(NAME, IS_INT, DEF, MIN, MAX, UNIT, RESET) DEF,
#define AUV_COL_MIN(NAME, IS_INT, DEF, MIN, MAX, UNIT, RESET) MIN,
#define AUV_COL_MAX(NAME, IS_INT, DEF, MIN, MAX, UNIT, RESET) MAX,
#define AUV_COL_FLAGS(NAME, IS_INT, DEF, MIN, MAX, UNIT, RESET) (uint8_t)((IS_INT) | ((RESET) << 1)),
static const auv_real auv_def[AUV_N_PARAMS] = {AUV_PARAM_TABLE(AUV_COL_DEF)};
static const auv_real auv_min[AUV_N_PARAMS] = {AUV_PARAM_TABLE(AUV_COL_MIN)};
static const auv_real auv_max[AUV_N_PARAMS] = {AUV_PARAM_TABLE(AUV_COL_MAX)};
static const uint8_t auv_flags[AUV_N_PARAMS] = {AUV_PARAM_TABLE(AUV_COL_FLAGS)}; /* 1 int, 2 reset */
#undef AUV_COL_DEF
#undef AUV_COL_MIN
#undef AUV_COL_MAX
#undef AUV_COL_FLAGS
#define AUV_FLAG_INT 1u

/* the names: a struct of char arrays (alignment 1, so no padding: one string of names) */
#define AUV_NAME_MEMBER(NAME, IS_INT, DEF, MIN, MAX, UNIT, RESET) char NAME[sizeof #NAME];
#define AUV_NAME_INIT(NAME, IS_INT, DEF, MIN, MAX, UNIT, RESET) #NAME,
#define AUV_NAME_OFF(NAME, IS_INT, DEF, MIN, MAX, UNIT, RESET) \
    (uint16_t)offsetof(struct auv_names, NAME),
struct auv_names {
    AUV_PARAM_TABLE(AUV_NAME_MEMBER)
};
static const struct auv_names auv_names = {AUV_PARAM_TABLE(AUV_NAME_INIT)};
static const uint16_t auv_name_off[AUV_N_PARAMS] = {AUV_PARAM_TABLE(AUV_NAME_OFF)};
AUV_STATIC_ASSERT(sizeof(struct auv_names) <= 65535u, names_within_uint16_offsets);
#undef AUV_NAME_MEMBER
#undef AUV_NAME_INIT
#undef AUV_NAME_OFF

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

const char *auv_param_name(int idx)
{
    if (idx < 0 || idx >= AUV_N_PARAMS) {
        return NULL;
    }
    return (const char *)&auv_names + auv_name_off[idx];
}

int8_t auv_param_def_get(int idx, auv_param_def *d)
{
    if (idx < 0 || idx >= AUV_N_PARAMS) {
        return -AUV_E_UNKNOWN_PARAM;
    }
    if (d == NULL) {
        return -AUV_E_ARG;
    }
    d->name = auv_param_name(idx);
    d->def = auv_def[idx];
    d->min = auv_min[idx];
    d->max = auv_max[idx];
    d->is_int = (uint8_t)(auv_flags[idx] & AUV_FLAG_INT);
    d->reset = (uint8_t)(auv_flags[idx] >> 1);
    return AUV_OK;
}

static char auv_upper(char c) { return (c >= 'a' && c <= 'z') ? (char)(c - 'a' + 'A') : c; }

int auv_param_index(const char *name)
{
    int i;
    if (name == NULL) {
        return -AUV_E_UNKNOWN_PARAM;
    }
    for (i = 0; i < AUV_N_PARAMS; i++) {
        const char *a = auv_param_name(i);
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
    auv_real v = value;
    int is_int;
    if (idx < 0 || idx >= AUV_N_PARAMS) {
        return -AUV_E_UNKNOWN_PARAM;
    }
    is_int = (auv_flags[idx] & AUV_FLAG_INT) != 0u;
    if (!auv_isfinite(v)) {
        return -AUV_E_NONFINITE;
    }
    if (is_int && v > R_FLOOR(v)) { /* v != floor(v) for a finite v */
        return -AUV_E_NOT_INTEGER;
    }
    if (!(auv_min[idx] <= v && v <= auv_max[idx])) {
        return -AUV_E_OUT_OF_RANGE;
    }
    if (out != NULL) {
        /* float(int(v)): integral values (and -0.0 -> 0.0) for int rows */
        *out = is_int ? (auv_real)(long)v : v;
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
        p->v[i] = auv_def[i];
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
