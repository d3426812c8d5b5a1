/* The 3-D paths (autopilot/path3d.py): the horizontal curve of straights and arcs
 * (HorizontalPath: locate, derivs, _point) and the depth profile (DepthProfile), statement by
 * statement in the order of operations of the Python reference. No heap: the segments live in
 * the caller's auv_hpath. */
#include "auv_internal.h"

/* _point: (x, y, x', y', x'', y'') of segment sg at the arc length sig from its start. */
static void auv_seg_point(const auv_segment *sg, auv_real sig, auv_real d[6])
{
    auv_real c, s, k, chi, r;
    if (sg->kind == 0) {
        c = R_COS(sg->chi0);
        s = R_SIN(sg->chi0);
        d[0] = sg->x0 + c * sig;
        d[1] = sg->y0 + s * sig;
        d[2] = c;
        d[3] = s;
        d[4] = AUV_R(0.0);
        d[5] = AUV_R(0.0);
        return;
    }
    k = sg->turn / sg->radius;
    chi = sg->chi0 + k * sig;
    c = R_COS(chi);
    s = R_SIN(chi);
    r = sg->turn * sg->radius;
    d[0] = sg->cx + r * s;
    d[1] = sg->cy - r * c;
    d[2] = c;
    d[3] = s;
    d[4] = -k * s;
    d[5] = k * c;
}

int auv_hpath_locate(const auv_hpath *hp, auv_real s)
{
    /* bisect.bisect_right(starts, s) - 1, clamped at 0 (a NaN s compares false: the last) */
    int lo = 0, hi, mid;
    if (hp == NULL || hp->n < 1) {
        return 0;
    }
    hi = (int)hp->n;
    while (lo < hi) {
        mid = (lo + hi) / 2;
        if (s < hp->starts[mid]) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    return lo > 0 ? lo - 1 : 0;
}

/* HorizontalPath.derivs: the segment holding s, straight along the end tangents beyond the
 * ends. */
static void auv_hpath_derivs(const auv_path *p, auv_real s, auv_real d[6])
{
    const auv_hpath *hp = (const auv_hpath *)p->user;
    const auv_segment *sg;
    auv_real sig, at, dd;
    int i;
    i = auv_hpath_locate(hp, s);
    sg = &hp->seg[i];
    sig = s - sg->s0;
    if (sig < AUV_R(0.0) || (i == (int)hp->n - 1 && sig > sg->length)) {
        /* beyond an end: the tangent line at that end */
        at = sig < AUV_R(0.0) ? AUV_R(0.0) : sg->length;
        auv_seg_point(sg, at, d);
        dd = sig - at;
        d[0] = d[0] + d[2] * dd;
        d[1] = d[1] + d[3] * dd;
        d[4] = AUV_R(0.0);
        d[5] = AUV_R(0.0);
        return;
    }
    auv_seg_point(sg, sig, d);
}

void auv_hpath_eval(const auv_hpath *hp, auv_real s, auv_real d[6])
{
    auv_path p;
    auv_path_horizontal(&p, hp);
    auv_hpath_derivs(&p, s, d);
}

int8_t auv_hpath_init(auv_hpath *hp, const auv_segment *segs, int n)
{
    int i;
    if (hp == NULL || segs == NULL || n < 1 || n > AUV_P3_MAX_SEG) {
        return -AUV_E_ARG;
    }
    for (i = 0; i < n; i++) {
        const auv_segment *sg = &segs[i];
        if (!(auv_isfinite(sg->s0) && auv_isfinite(sg->length) && auv_isfinite(sg->x0)
              && auv_isfinite(sg->y0) && auv_isfinite(sg->chi0) && auv_isfinite(sg->cx)
              && auv_isfinite(sg->cy) && auv_isfinite(sg->radius) && auv_isfinite(sg->turn))) {
            return -AUV_E_ARG;
        }
        if (!(sg->length > AUV_R(0.0)) || (sg->kind != 0 && sg->kind != 1)) {
            return -AUV_E_ARG;
        }
        if (sg->kind == 1 && (!(sg->radius > AUV_R(0.0)) || !auv_isfinite(sg->turn / sg->radius)
                              || !(R_FABS(sg->turn) > AUV_R(0.0)))) {
            return -AUV_E_ARG;
        }
        if (i > 0 && !(sg->s0 > segs[i - 1].s0)) {
            return -AUV_E_ARG;
        }
    }
    for (i = 0; i < n; i++) {
        hp->seg[i] = segs[i];
        hp->starts[i] = segs[i].s0;
    }
    hp->n = (int32_t)n;
    return AUV_OK;
}

void auv_path_horizontal(auv_path *p, const auv_hpath *hp)
{
    p->derivs = auv_hpath_derivs;
    p->prm[0] = AUV_R(0.0);
    p->prm[1] = AUV_R(0.0);
    p->prm[2] = AUV_R(0.0);
    p->prm[3] = AUV_R(0.0);
    p->user = hp;
}

/* DepthProfile.derivs: (s, z0 + slope s, 1, slope, 0, 0); prm = (z0, slope). */
static void auv_profile_derivs(const auv_path *p, auv_real s, auv_real d[6])
{
    const auv_real z0 = p->prm[0], slope = p->prm[1];
    d[0] = s;
    d[1] = z0 + slope * s;
    d[2] = AUV_R(1.0);
    d[3] = slope;
    d[4] = AUV_R(0.0);
    d[5] = AUV_R(0.0);
}

void auv_path_profile(auv_path *p, auv_real z0, auv_real slope)
{
    p->derivs = auv_profile_derivs;
    p->prm[0] = z0;
    p->prm[1] = slope;
    p->prm[2] = AUV_R(0.0);
    p->prm[3] = AUV_R(0.0);
    p->user = NULL;
}
