/* Vehicle model (3) and disturbance (39): autopilot/vehicle.py, same operation order. */
#include "auv_internal.h"

/* Table I as data (one copy), not as a store per coefficient */
#define AUV_VFIELD(F, VAL) .F = VAL,
static const auv_vehicle auv_vehicle_table = {AUV_VEHICLE_DEFAULT(AUV_VFIELD)};
#undef AUV_VFIELD

void auv_vehicle_default(auv_vehicle *v)
{
    if (v == NULL) {
        return;
    }
    *v = auv_vehicle_table;
}

int8_t auv_vehicle_check(const auv_vehicle *v)
{
    /* offsetof every field, in the order of shared.toml [vehicle] (all auv_real, < 256) */
#define AUV_VOFFSET(F) (uint8_t)offsetof(auv_vehicle, F),
    static const uint8_t off[AUV_N_VEHICLE_FIELDS] = {AUV_VEHICLE_FIELDS(AUV_VOFFSET)};
#undef AUV_VOFFSET
    size_t i;
    if (v == NULL) {
        return -AUV_E_ARG;
    }
    for (i = 0; i < AUV_N_VEHICLE_FIELDS; i++) {
        const auv_real *f = (const auv_real *)(const void *)((const unsigned char *)v + off[i]);
        if (!auv_isfinite(*f)) {
            return -AUV_E_VEHICLE;
        }
    }
    if (v->m - v->Z_wdot <= AUV_R(0.0) || v->I_yy - v->M_qdot <= AUV_R(0.0)) {
        return -AUV_E_VEHICLE;
    }
    if (v->fin_max_rad <= AUV_R(0.0) || v->lambda_s < AUV_R(0.0) || v->u0 <= AUV_R(0.0)) {
        return -AUV_E_VEHICLE;
    }
    if (auv_vehicle_g_q(v, v->u0) >= AUV_R(0.0)) {
        return -AUV_E_VEHICLE;
    }
    return AUV_OK;
}
AUV_STATIC_ASSERT(sizeof(auv_vehicle) == AUV_N_VEHICLE_FIELDS * sizeof(auv_real),
                  vehicle_all_reals);
AUV_STATIC_ASSERT(sizeof(auv_vehicle) <= 256, vehicle_offsets_fit_a_byte);

auv_real auv_vehicle_d(const auv_vehicle *v, auv_real t)
{
    return AUV_R(1.0) + v->d_amp * R_SIN(v->d_omega * t);
}

auv_real auv_vehicle_f_w(const auv_vehicle *v, auv_real u, auv_real w, auv_real q,
                         auv_real theta, auv_real dist)
{
    const auv_real m = v->m;
    const auv_real num = m * v->z_G * q * q
        + m * u * q
        + v->Z_uq * u * q
        + v->Z_uw * u * w
        + v->Z_ww * w * R_FABS(w)
        + v->Z_qq * q * R_FABS(q)
        + (v->W - v->B) * R_COS(theta);
    return num / (m - v->Z_wdot) + dist;
}

auv_real auv_vehicle_f_q(const auv_vehicle *v, auv_real u, auv_real w, auv_real q,
                         auv_real theta, auv_real dist)
{
    const auv_real m = v->m;
    const auv_real num = -m * v->x_G * u * q
        - m * v->z_G * w * q
        + v->M_uq * u * q
        + v->M_uw * u * w
        + v->M_ww * w * R_FABS(w)
        + v->M_qq * q * R_FABS(q)
        - v->x_G * v->W * R_COS(theta)
        - v->z_G * v->W * R_SIN(theta);
    return num / (v->I_yy - v->M_qdot) + dist;
}

auv_real auv_vehicle_g_q(const auv_vehicle *v, auv_real u)
{
    return v->M_uudelta * u * u / (v->I_yy - v->M_qdot);
}

void auv_vehicle_disturbance(const auv_vehicle *v, auv_real t, auv_real scale,
                             auv_real *dist_w, auv_real *dist_q)
{
    const auv_real d = scale * auv_vehicle_d(v, t);
    *dist_w = v->a_w * d;
    *dist_q = v->a_q * d;
}
