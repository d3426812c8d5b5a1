/* The 3-D autopilot core (autopilot/core3d.py): the horizontal plane's step on the mirrored
 * measurement, the along-track distance xi it gives the vertical plane, the vertical step over
 * xi; statement by statement in the order of operations of the Python reference. */
#include "auv_internal.h"

void auv_state3_init(const auv_config *vert, const auv_config *horiz, auv_state3 *st,
                     auv_real s_h0, auv_real s_v0)
{
    if (st == NULL) {
        return;
    }
    auv_state_init(vert, &st->vert, s_v0);
    auv_state_init(horiz, &st->horiz, s_h0);
    st->psi_u = NAN;
    st->xi = NAN;
}

auv_real auv_unwrap(auv_real psi_prev, auv_real psi)
{
    if (isnan(psi_prev)) {
        return psi;
    }
    return psi_prev + auv_wrap_pi(psi - psi_prev);
}

auv_real auv_along_track(const auv_hpath *hp, auv_real s, auv_real x, auv_real y)
{
    auv_path p;
    auv_path_point pp;
    auv_real cd, sd;
    auv_path_horizontal(&p, hp);
    auv_path_frame(&p, s, &pp);
    cd = R_COS(pp.v_d);
    sd = R_SIN(pp.v_d);
    return s + ((x - pp.x_d) * cd - (y - pp.z_d) * sd);
}

/* step3 with the period dt of both planes (nominal: each plane's own h) and the seabed inputs
 * rng of the vertical plane. */
static int8_t auv_step3_any(const auv_config *vert, const auv_config *horiz,
                            const auv_hpath *hp, auv_state3 *st, const auv_meas3 *m,
                            int nominal, auv_real dt, const auv_ranges *rng, auv_output3 *out)
{
    auv_measurement mh, mv;
    auv_real psi_prev, xi_prev, psi_u, sh0, xi;
    int8_t sh, sv;
    if (vert == NULL || horiz == NULL || hp == NULL || st == NULL || m == NULL || out == NULL
        || hp->n < 1) {
        return -AUV_E_ARG;
    }
    if (!nominal && !(dt > AUV_R(0.0) && auv_isfinite(dt))) {
        return -AUV_E_ARG;
    }
    /* horizontal_step: the mirror (x, y, -psi, u, v, -r) of the unwrapped heading */
    psi_prev = st->psi_u;
    xi_prev = st->xi;
    /* a non-finite heading goes to the step as it is (rejected there), never as the last one */
    psi_u = auv_isfinite(m->psi) ? auv_unwrap(psi_prev, m->psi) : m->psi;
    mh.t = m->t;
    mh.x = m->x;
    mh.z = m->y;
    mh.theta = -psi_u;
    mh.u = m->u;
    mh.w = m->v;
    mh.q = -m->r;
    sh0 = st->horiz.s;
    sh = auv_step_dt(horiz, &st->horiz, &mh, nominal ? horiz->h : dt, &out->horiz);
    if (sh < 0) {
        return sh; /* not reached: the arguments were checked */
    }
    if (auv_isfinite(m->x) && auv_isfinite(m->y)) {
        /* at the target of this step, on the measured position */
        xi = auv_along_track(hp, sh0, m->x, m->y);
    } else {
        xi = xi_prev;
    }
    st->psi_u = sh == AUV_STATUS_OK ? psi_u : psi_prev;
    /* the vertical plane over the along-track distance */
    mv.t = m->t;
    mv.x = xi;
    mv.z = m->z;
    mv.theta = m->theta;
    mv.u = m->u;
    mv.w = m->w;
    mv.q = m->q;
    sv = auv_step_rng(vert, &st->vert, &mv, nominal ? vert->h : dt, rng, &out->vert);
    if (sv < 0) {
        return sv; /* not reached */
    }
    st->xi = xi;
    out->elevator = out->vert.delta_c;
    out->rudder = -out->horiz.delta_c;
    out->status = sv > sh ? sv : sh;
    out->status_h = sh;
    out->xi = xi;
    return (int8_t)out->status;
}

int8_t auv_step3(const auv_config *vert, const auv_config *horiz, const auv_hpath *hp,
                 auv_state3 *st, const auv_meas3 *m, auv_output3 *out)
{
    return auv_step3_any(vert, horiz, hp, st, m, 1, AUV_R(0.0), NULL, out);
}

int8_t auv_step3_dt(const auv_config *vert, const auv_config *horiz, const auv_hpath *hp,
                    auv_state3 *st, const auv_meas3 *m, auv_real dt, auv_output3 *out)
{
    return auv_step3_any(vert, horiz, hp, st, m, 0, dt, NULL, out);
}

int8_t auv_step3_rng(const auv_config *vert, const auv_config *horiz, const auv_hpath *hp,
                     auv_state3 *st, const auv_meas3 *m, auv_real dt, const auv_ranges *rng,
                     auv_output3 *out)
{
    return auv_step3_any(vert, horiz, hp, st, m, 0, dt, rng, out);
}
