/* The seabed estimator and the online path of bottom following (autopilot/seabed.py),
 * statement by statement in the order of operations of the Python reference: the grid of
 * bottom points from the down-looking ranges with its outlier gate, the LocalPath and the
 * slope- and curvature-limited path generator. Called by auv_step_rng (auv_core.c). */
#include <string.h>

#include "auv_internal.h"

/* The ring slot i - N floor(i / N) is exact in floating point for a power-of-two N (the
 * division and the product only scale by 2^k): then it is the same value as Python's
 * int(i - N * floor(i / N)) (exact integer product) for every finite i, and in [0, N). */
AUV_STATIC_ASSERT((AUV_SB_N_CELLS & (AUV_SB_N_CELLS - 1)) == 0, sb_n_cells_power_of_two);
AUV_STATIC_ASSERT(AUV_SB_N_BEAMS == 5, five_beams);
AUV_STATIC_ASSERT(AUV_SB_REJECT_COUNT == AUV_SB_N_REJECT, one_counter_per_reason);

/* AUV_SB_DZ_MIN (a beam pointing less than 5.7 deg below the horizontal is grazing),
 * AUV_SB_AGE_TOL_S (an age down to -1 ms is the link's time resolution: now) and
 * AUV_SB_CLIMB_AIM_M (the climbing modes aim this far above the path) come from shared.toml. */
#define AUV_SB_N AUV_R(64.0)
AUV_STATIC_ASSERT(AUV_SB_N_CELLS == 64, sb_n_real);

/* a == b without == (-Wfloat-equal): false when either is NaN, as in Python */
static int auv_req(auv_real a, auv_real b) { return a <= b && a >= b; }

static int auv_slot(auv_real i)
{
    return (int)(i - AUV_SB_N * R_FLOOR(i / AUV_SB_N));
}

static void auv_local_derivs(const auv_path *p, auv_real s, auv_real d[6])
{
    const auv_real z0 = p->prm[1], z1 = p->prm[2], z2 = p->prm[3];
    const auv_real dd = s - p->prm[0];
    d[0] = s;
    d[1] = z0 + z1 * dd + AUV_R(0.5) * z2 * dd * dd;
    d[2] = AUV_R(1.0);
    d[3] = z1 + z2 * dd;
    d[4] = AUV_R(0.0);
    d[5] = z2;
}

void auv_path_local(auv_path *p, auv_real s0, auv_real z0, auv_real z1, auv_real z2)
{
    p->derivs = auv_local_derivs;
    p->prm[0] = s0;
    p->prm[1] = z0;
    p->prm[2] = z1;
    p->prm[3] = z2;
    p->user = NULL;
}

/* f_w of (3) at u0 and q = 0 on a straight path of flight-path angle gamma, heave speed w
 * (autopilot.trim.trim's heave residual; one call site: flash) */
static AUV_NOINLINE auv_real sb_heave(const auv_vehicle *v, auv_real gamma, auv_real w,
                                      auv_real dw)
{
    return auv_vehicle_f_w(v, v->u0, w, AUV_R(0.0), gamma + R_ATAN2(w, v->u0), dw);
}

/* autopilot.trim: is the straight path of flight-path angle gamma [rad] (climbing positive)
 * flyable at u0 under d x (39): its trim fin within fin_max and pitch within pitch_max (the
 * heave speed by the same 60 halvings of [-3, 3] m/s as Python; no root: not flyable) */
static AUV_NOINLINE int sb_trim(const auv_vehicle *v, auv_real gamma, auv_real d,
                                auv_real *fin_out, auv_real *th_out)
{
    const auv_real u = v->u0, dw = v->a_w * d;
    auv_real lo = AUV_R(-3.0), hi = AUV_R(3.0), w, th;
    auv_real flo = sb_heave(v, gamma, lo, dw);
    int k;
    if (!((flo < AUV_R(0.0)) != (sb_heave(v, gamma, hi, dw) < AUV_R(0.0)))) {
        return 0;
    }
    for (k = 0; k < 60; k++) {
        const auv_real mid = AUV_R(0.5) * (lo + hi);
        const auv_real fm = sb_heave(v, gamma, mid, dw);
        if ((fm < AUV_R(0.0)) == (flo < AUV_R(0.0))) {
            lo = mid;
            flo = fm;
        } else {
            hi = mid;
        }
    }
    w = AUV_R(0.5) * (lo + hi);
    th = gamma + R_ATAN2(w, u);
    *fin_out = -auv_vehicle_f_q(v, u, w, AUV_R(0.0), th, v->a_q * d) / auv_vehicle_g_q(v, u);
    *th_out = th;
    return 1;
}

static int sb_flyable(const auv_vehicle *v, auv_real gamma, auv_real d, auv_real fin_max,
                      auv_real pitch_max)
{
    auv_real fin, th;
    if (!sb_trim(v, gamma, d, &fin, &th)) {
        return 0;
    }
    return R_FABS(fin) <= fin_max && R_FABS(th) <= pitch_max; /* NaN: not flyable */
}

/* autopilot.trim._steepest: 48 halvings of [0, cap] */
static AUV_NOINLINE auv_real sb_steepest(const auv_vehicle *v, auv_real sign, auv_real cap,
                                         auv_real d, auv_real fin_max, auv_real pitch_max)
{
    auv_real lo = AUV_R(0.0), hi = cap;
    int k;
    if (sb_flyable(v, sign * cap, d, fin_max, pitch_max)) {
        return cap;
    }
    for (k = 0; k < 48; k++) {
        const auv_real mid = AUV_R(0.5) * (lo + hi);
        if (sb_flyable(v, sign * mid, d, fin_max, pitch_max)) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

void auv_sb_config(auv_config *cfg)
{
    const auv_real *v = cfg->params.v;
    /* math.radians: x * (pi / 180) */
    const auv_real rad = AUV_PI / AUV_R(180.0);
    const auv_real b = v[AUV_P_SB_DVL_TILT_DEG] * rad;
    const auv_real sb = R_SIN(b), cb = R_COS(b);
    const auv_real fin_max = (v[AUV_P_FIN_DC_MAX_DEG] - v[AUV_P_SB_FIN_MRG_DEG]) * rad;
    const auv_real pitch_max = v[AUV_P_SB_PITCH_MX_DEG] * rad;
    const auv_real floor_ = R_SIN(AUV_R(0.5) * rad) / R_COS(AUV_R(0.5) * rad);
    const auv_real d = cfg->disturbance_scale;
    auv_real gc, gd, climb, desc, margin;
    int j;
    /* beam_dirs: the altimeter straight down, the DVL beams fore, starboard, aft, port */
    for (j = 0; j < AUV_SB_N_BEAMS; j++) {
        cfg->sb_dir[j][0] = AUV_R(0.0);
        cfg->sb_dir[j][1] = cb;
    }
    cfg->sb_dir[0][1] = AUV_R(1.0);
    cfg->sb_dir[1][0] = sb;
    cfg->sb_dir[3][0] = -sb;
    /* the forward sonar's lower beam edge (params.derive: sb_fwd_dir) */
    cfg->sb_fwd_dir[0] = R_COS(v[AUV_P_SB_FWD_HALF_DEG] * rad);
    cfg->sb_fwd_dir[1] = R_SIN(v[AUV_P_SB_FWD_HALF_DEG] * rad);
    /* autopilot.trim.slope_limits: the climb and descent limits from the vehicle model */
    gc = sb_steepest(&cfg->vehicle, AUV_R(1.0), v[AUV_P_SB_SLOPE_DEG] * rad, d, fin_max,
                     pitch_max);
    gd = sb_steepest(&cfg->vehicle, AUV_R(-1.0), v[AUV_P_SB_DESC_DEG] * rad, d, fin_max,
                     pitch_max);
    climb = R_SIN(gc) / R_COS(gc);
    desc = R_SIN(gd) / R_COS(gd);
    margin = R_SQRT(AUV_R(2.0) * v[AUV_P_SB_CURV] * v[AUV_P_SB_ALT_M]
                    * (AUV_R(1.0) - v[AUV_P_SB_CLOSE_FRAC]));
    if (margin < desc) {
        desc = margin;
    }
    cfg->sb_slope = climb > floor_ ? climb : floor_;
    cfg->sb_desc = desc > floor_ ? desc : floor_;
    /* autopilot.trim.level_fin: the level trim fin, clamped to +-dc_max; 0 without a trim */
    {
        auv_real fin, th;
        const auv_real fm = cfg->dc_max;
        if (!sb_trim(&cfg->vehicle, AUV_R(0.0), d, &fin, &th) || !auv_isfinite(fin)) {
            fin = AUV_R(0.0);
        } else if (fin > fm) {
            fin = fm;
        } else if (fin < -fm) {
            fin = -fm;
        }
        cfg->w0_prior = fin;
    }
}

void auv_sb_init(auv_sb_state *sb, auv_real z, auv_real s)
{
    int i;
    for (i = 0; i < AUV_SB_N_CELLS; i++) {
        sb->cell_i[i] = AUV_R(0.0);
        sb->cell_b[i] = AUV_R(0.0);
        sb->cell_n[i] = AUV_R(0.0);
    }
    sb->z0 = z;
    sb->z1 = AUV_R(0.0);
    sb->z_hold = z;
    sb->t_valid = AUV_R(0.0);
    sb->z2 = AUV_R(0.0);
    sb->zt = z;
    sb->zt_s = s;
    sb->mode = AUV_BF_TRACK;
    sb->accepted = 0u;
    for (i = 0; i < AUV_SB_N_REJECT; i++) {
        sb->rejected[i] = 0u;
    }
    for (i = 0; i < AUV_SB_N_BEAMS; i++) {
        sb->pend_b[i] = AUV_R(0.0);
        sb->pend_n[i] = 0u;
    }
    sb->fwd_x = (auv_real)NAN;
    sb->fwd_b = (auv_real)NAN;
    sb->fwd_px = AUV_R(0.0);
    sb->fwd_pb = AUV_R(0.0);
    sb->fwd_pn = 0u;
    sb->fwd_nr = 0u;
}

/* everything of auv_sb_state after the grid: z0 ... pend_n */
#define AUV_SB_TAIL offsetof(auv_sb_state, z0)
AUV_STATIC_ASSERT(sizeof(((auv_sb_undo *)0)->tail) == sizeof(auv_sb_state) - AUV_SB_TAIL,
                  undo_holds_the_tail);

void auv_sb_save(auv_sb_undo *u, const auv_sb_state *sb)
{
    memcpy(u->tail, (const unsigned char *)sb + AUV_SB_TAIL, sizeof u->tail);
    u->n_cells = 0;
}

void auv_sb_restore(const auv_sb_undo *u, auv_sb_state *sb)
{
    int i;
    for (i = u->n_cells - 1; i >= 0; i--) { /* last written first: a slot may repeat */
        const int sl = u->slot[i];
        sb->cell_i[sl] = u->ci[i];
        sb->cell_b[sl] = u->cb[i];
        sb->cell_n[sl] = u->cn[i];
    }
    memcpy((unsigned char *)sb + AUV_SB_TAIL, u->tail, sizeof u->tail);
}

/* The estimate of cell i (an integral value, in ring slot sl): its own, else the nearest
 * filled cell at most LOOKBACK behind (the ring's slots walked down: j -= 1, sl - 1 with wrap,
 * as seabed.py does), and the index of the cell it comes from in *from; NaN (and NaN) when
 * none. */
static auv_real auv_sb_find(const auv_sb_state *sb, auv_real i, int sl, auv_real *from)
{
    auv_real j = i;
    int k;
    for (k = 0; k <= AUV_SB_LOOKBACK; k++) {
        if (auv_req(sb->cell_i[sl], j) && sb->cell_n[sl] > AUV_R(0.0)) {
            *from = j;
            return sb->cell_b[sl];
        }
        j -= AUV_R(1.0);
        sl = sl != 0 ? sl - 1 : AUV_SB_N_CELLS - 1;
    }
    *from = (auv_real)NAN;
    return (auv_real)NAN;
}

auv_real auv_sb_lookup_cell(const auv_sb_state *sb, auv_real x, auv_real cell, auv_real *from)
{
    const auv_real qx = x / cell;
    auv_real i;
    if (!auv_isfinite(qx)) {
        *from = (auv_real)NAN;
        return (auv_real)NAN;
    }
    i = R_FLOOR(qx) + AUV_R(0.0); /* float(math.floor(.)) is never -0.0 */
    return auv_sb_find(sb, i, auv_slot(i), from);
}

auv_real auv_sb_lookup(const auv_sb_state *sb, auv_real x, auv_real cell)
{
    auv_real from;
    return auv_sb_lookup_cell(sb, x, cell, &from);
}

/* seabed._forward: one forward-sonar reading (range r, age a) into the obstacle */
static void sb_forward(const auv_config *cfg, auv_sb_state *sb, auv_real r, auv_real a,
                       auv_real x, auv_real z, auv_real theta, auv_real u, auv_real w,
                       auv_real q)
{
    const auv_real *p = cfg->params.v;
    const auv_real g = p[AUV_P_SB_GATE_M], gate_n = p[AUV_P_SB_GATE_N];
    auv_real ct, st, xm, zm, th, xh, bh;
    uint32_t pn;
    if (r <= AUV_R(0.0)) {
        sb->fwd_nr++;
        sb->rejected[AUV_SB_REJECT_NO_RETURN]++;
        sb->fwd_pn = 0u;
        if ((auv_real)sb->fwd_nr >= gate_n) {
            sb->fwd_x = (auv_real)NAN;
            sb->fwd_b = (auv_real)NAN;
        }
        return;
    }
    if (!(-AUV_SB_AGE_TOL_S <= a && a <= p[AUV_P_SB_MAX_AGE_S])) {
        sb->rejected[AUV_SB_REJECT_STALE]++;
        sb->fwd_pn = 0u;
        return;
    }
    if (!(p[AUV_P_SB_R_MIN_M] <= r)) {
        sb->rejected[AUV_SB_REJECT_RANGE]++;
        sb->fwd_pn = 0u;
        return;
    }
    if (a < AUV_R(0.0)) {
        a = AUV_R(0.0);
    }
    ct = R_COS(theta);
    st = R_SIN(theta);
    xm = x - a * (u * ct + w * st);
    zm = z - a * (w * ct - u * st);
    th = theta - a * q;
    ct = R_COS(th);
    st = R_SIN(th);
    xh = xm + r * (cfg->sb_fwd_dir[0] * ct + cfg->sb_fwd_dir[1] * st);
    bh = zm + r * (cfg->sb_fwd_dir[1] * ct - cfg->sb_fwd_dir[0] * st);
    {
        /* standing up from the bottom: on the axis (seabed._forward, _FWD_UP) */
        const auv_real b_u = auv_sb_lookup(sb, x, p[AUV_P_SB_CELL_M]);
        if (!isnan(b_u) && bh < b_u - AUV_R(0.25) * p[AUV_P_SB_ALT_M]) {
            xh = xm + r * ct;
            bh = zm - r * st;
        }
    }
    if (!(auv_isfinite(xh) && auv_isfinite(bh))) {
        sb->rejected[AUV_SB_REJECT_GEOMETRY]++;
        sb->fwd_pn = 0u;
        return;
    }
    if (!isnan(sb->fwd_x) && R_FABS(xh - sb->fwd_x) <= g && R_FABS(bh - sb->fwd_b) <= g) {
        sb->fwd_x = xh;
        sb->fwd_b = bh;
        sb->fwd_pn = 0u;
        sb->fwd_nr = 0u;
        sb->accepted++;
        return;
    }
    pn = sb->fwd_pn;
    if (pn > 0u && R_FABS(xh - sb->fwd_px) <= g && R_FABS(bh - sb->fwd_pb) <= g) {
        pn++;
    } else {
        pn = 1u;
    }
    sb->fwd_nr = 0u;
    if ((auv_real)pn >= gate_n) { /* a new track */
        sb->fwd_x = xh;
        sb->fwd_b = bh;
        sb->fwd_pn = 0u;
        sb->accepted++;
        return;
    }
    sb->rejected[AUV_SB_REJECT_GATE]++;
    sb->fwd_px = xh;
    sb->fwd_pb = bh;
    sb->fwd_pn = pn;
}

void auv_sb_update(const auv_config *cfg, auv_sb_state *sb, const auv_ranges *rng, auv_real t,
                   auv_real x, auv_real z, auv_real theta, auv_real u, auv_real w, auv_real q,
                   auv_sb_undo *undo)
{
    const auv_real *p = cfg->params.v;
    const auv_real max_age = p[AUV_P_SB_MAX_AGE_S];
    const auv_real r_min = p[AUV_P_SB_R_MIN_M], r_max = p[AUV_P_SB_R_MAX_M];
    const auv_real cell = p[AUV_P_SB_CELL_M], gate = p[AUV_P_SB_GATE_M];
    const auv_real gate_n = p[AUV_P_SB_GATE_N], forget_n = p[AUV_P_SB_FORGET_N];
    const auv_real ct0 = R_COS(theta), st0 = R_SIN(theta);
    int j;
    for (j = 0; j < AUV_SB_N_BEAMS; j++) {
        const auv_real r = rng->r[j];
        auv_real a, th, xm, zm, ct, st, hx, hz, dz, dx, xh, bh, qx, i, pred, from, tm;
        int sl, fresh, why;
        if (isnan(r)) { /* no reading of this beam at this step */
            continue;
        }
        a = rng->age[j];
        if (r <= AUV_R(0.0)) {
            why = AUV_SB_REJECT_NO_RETURN;
        } else if (!(-AUV_SB_AGE_TOL_S <= a && a <= max_age)) {
            why = AUV_SB_REJECT_STALE;
        } else {
            if (a < AUV_R(0.0)) { /* within the link's 1 ms time resolution: now */
                a = AUV_R(0.0);
            }
            why = (r_min <= r && r <= r_max) ? -1 : AUV_SB_REJECT_RANGE;
        }
        if (why < 0) {
            /* the pose at the measurement time: back along the kinematics (1) over the age a */
            th = theta - a * q;
            xm = x - a * (u * ct0 + w * st0);
            zm = z - a * (w * ct0 - u * st0);
            ct = R_COS(th);
            st = R_SIN(th);
            hx = cfg->sb_dir[j][0];
            hz = cfg->sb_dir[j][1];
            dz = hz * ct - hx * st;
            dx = hx * ct + hz * st;
            xh = xm + r * dx;
            bh = zm + r * dz;
            qx = xh / cell;
            if (!(dz >= AUV_SB_DZ_MIN && auv_isfinite(qx) && auv_isfinite(bh))) {
                /* grazing, or a point that is not a place (absurd rates or positions) */
                why = AUV_SB_REJECT_GEOMETRY;
            }
        }
        if (why >= 0) {
            sb->rejected[why]++;
            sb->pend_n[j] = 0u; /* any outcome but the gate ends the beam's run of gated readings */
            continue;
        }
        i = R_FLOOR(qx) + AUV_R(0.0); /* float(math.floor(.)) is never -0.0 */
        sl = auv_slot(i);
        fresh = !(auv_req(sb->cell_i[sl], i) && sb->cell_n[sl] > AUV_R(0.0));
        /* the prediction: the cell's estimate, else the nearest filled cell behind */
        pred = auv_sb_find(sb, i, sl, &from);
        if (!isnan(pred) && R_FABS(bh - pred) > gate) {
            /* gated: an outlier, unless SB_GATE_N consecutive readings of the beam agree
             * with the first of their run (a step in the seabed) */
            if (sb->pend_n[j] > 0u && R_FABS(bh - sb->pend_b[j]) <= gate) {
                sb->pend_n[j]++;
                sb->pend_b[j] = bh; /* each agrees with the one before (seabed.py) */
            } else {
                sb->pend_n[j] = 1u;
                sb->pend_b[j] = bh;
            }
            if ((auv_real)sb->pend_n[j] < gate_n) {
                sb->rejected[AUV_SB_REJECT_GATE]++;
                continue;
            }
            fresh = 1; /* a real change of the seabed: the cell restarts from this reading */
        }
        sb->pend_n[j] = 0u;
        if (undo != NULL) {
            const int k = undo->n_cells++;
            undo->slot[k] = sl;
            undo->ci[k] = sb->cell_i[sl];
            undo->cb[k] = sb->cell_b[sl];
            undo->cn[k] = sb->cell_n[sl];
        }
        if (fresh) {
            sb->cell_i[sl] = i;
            sb->cell_b[sl] = bh;
            sb->cell_n[sl] = AUV_R(1.0);
        } else {
            auv_real n = sb->cell_n[sl] + AUV_R(1.0);
            if (n > forget_n) {
                n = forget_n;
            }
            sb->cell_n[sl] = n;
            sb->cell_b[sl] = sb->cell_b[sl] + (bh - sb->cell_b[sl]) / n;
        }
        tm = t - a; /* the newest accepted reading's measurement time */
        if (sb->accepted == 0u || tm > sb->t_valid) {
            sb->t_valid = tm;
        }
        sb->accepted++;
    }
    if (!isnan(sb->fwd_x) && x >= sb->fwd_x) { /* passed: the down-looking beams have it */
        sb->fwd_x = (auv_real)NAN;
        sb->fwd_b = (auv_real)NAN;
    }
    if (!isnan(rng->fwd_r)) {
        sb_forward(cfg, sb, rng->fwd_r, rng->fwd_age, x, z, theta, u, w, q);
    }
}

void auv_sb_target(const auv_config *cfg, auv_sb_state *sb, int32_t mode, auv_real s,
                   auv_real x, auv_real z, auv_real gamma, auv_sb_terms *terms,
                   auv_path *path)
{
    const auv_real *p = cfg->params.v;
    const auv_real cell = p[AUV_P_SB_CELL_M];
    const auv_real look = p[AUV_P_SB_LOOK_M];
    const auv_real wn = p[AUV_P_SB_WN], c = p[AUV_P_SB_CURV];
    auv_real z0 = sb->z0, z1 = sb->z1;
    auv_real z_env = (auv_real)NAN;
    auv_real b_under, i_u, b_f, i_f, xa, b_ahead, i_a, b_min;
    auv_real rise = AUV_R(0.0), z_hold, z_t, z2c;
    int i;
    b_under = auv_sb_lookup_cell(sb, x, cell, &i_u);
    /* the terrain's rise between the cells the estimates come from (at least 2 cells apart) */
    b_f = auv_sb_lookup_cell(sb, x + look, cell, &i_f);
    if (!isnan(b_f) && !isnan(b_under) && i_f - i_u >= AUV_R(2.0)) {
        rise = (b_under - b_f) / ((i_f - i_u) * cell);
    }
    /* the bottom at the look-ahead point; beyond the last estimate a rising terrain is
     * extrapolated with its rise (a falling one is not) */
    xa = s + look;
    b_ahead = auv_sb_lookup_cell(sb, xa, cell, &i_a);
    if (rise > AUV_R(0.0) && !isnan(b_ahead)) {
        const auv_real gap = xa - (i_a + AUV_R(0.5)) * cell;
        if (gap > AUV_R(0.0)) {
            b_ahead = b_ahead - rise * gap;
        }
    }
    z_hold = sb->z_hold;
    if (mode == AUV_BF_CLOSE) {
        /* CLOSE (the fin climbs, overriding the law): the path anchored to the vehicle, its
         * depth, its slope -tan(gamma) as -sin / cos (no tan in the image) within the slope
         * bounds cfg->sb_slope (climb) and cfg->sb_desc (descent), the numbers auv_sb_advance
         * bounds with, no curvature; the target its depth, the command 0. A gamma that is not
         * finite gives 0 (seabed.py's isfinite test: sin of inf or NaN is NaN here, and a NaN
         * is 0) */
        const auv_real m = cfg->sb_slope, md = cfg->sb_desc;
        z1 = -R_SIN(gamma) / R_COS(gamma);
        if (isnan(z1)) {
            z1 = AUV_R(0.0);
        }
        z1 = z1 > md ? md : (z1 < -m ? -m : z1);
        z0 = z;
        sb->z0 = z0;
        sb->z1 = z1;
        sb->z2 = AUV_R(0.0);
        z_t = z0;
        z2c = AUV_R(0.0);
    } else {
        if (mode == AUV_BF_TRACK) {
            const auv_real tau = p[AUV_P_SB_TGT_TAU_M];
            z_t = !isnan(b_ahead) ? b_ahead - p[AUV_P_SB_ALT_M] : z0;
            if (sb->mode == AUV_BF_TRACK && tau > AUV_R(0.0)) {
                /* the target low-passed along s (SB_TGT_TAU_M), outside the generator's
                 * loop, its input leading by tau along the terrain's rise (no lag on a
                 * ramp); entering TRACK it starts from the estimate itself */
                const auv_real zt = sb->zt, a = R_FABS(s - sb->zt_s);
                z_t = zt + (a / (tau + a)) * (z_t - tau * rise - zt);
            }
        } else if (mode == AUV_BF_HOLD) {
            if (sb->mode != AUV_BF_HOLD) {
                z_hold = z0;
            }
            z_t = z_hold;
        } else { /* CLIMB, STEEP (and an unknown mode): climb at the slope limit */
            z_t = z0 - AUV_SB_CLIMB_AIM_M;
        }
        /* the forward obstacle's envelope (seabed.py generator_target) */
        if (!isnan(sb->fwd_x)) {
            const auv_real mc = AUV_R(0.6) * cfg->sb_slope; /* seabed._ENV_FRAC */
            z_env = sb->fwd_b - p[AUV_P_SB_ALT_M] + mc * (sb->fwd_x - s - look)
                - mc * mc / (AUV_R(2.0) * c);
            if (z_env < z_t && (mode == AUV_BF_TRACK || mode == AUV_BF_HOLD)) {
                z_t = z_env;
            }
        }
        const auv_real dzt = z_t - z0;
        const auv_real lin = AUV_R(4.0) * c / (wn * wn);
        z2c = wn * wn * dzt - AUV_R(2.0) * wn * z1;
        /* the braking curve, descending and climbing (seabed.py generator_target) */
        if (dzt > lin) {
            const auv_real zb = AUV_R(2.0) * wn * (R_SQRT(AUV_R(2.0) * c * dzt - c * lin) - z1);
            if (zb < z2c) {
                z2c = zb;
            }
        } else if (dzt < -lin) {
            const auv_real zb = AUV_R(2.0) * wn * (-R_SQRT(AUV_R(-2.0) * c * dzt - c * lin) - z1);
            if (zb > z2c) {
                z2c = zb;
            }
        }
        if (z2c > c) {
            z2c = c;
        } else if (z2c < -c) {
            z2c = -c;
        }
    }
    sb->z_hold = z_hold;
    sb->mode = mode;
    sb->zt = z_t;
    sb->zt_s = s;
    /* the smallest altitude over the estimate from under the vehicle to SB_LOOK_M ahead */
    b_min = (!isnan(b_f) && b_f < b_under) ? b_f : b_under;
    terms->b_under = b_under;
    terms->alt_hat = b_under - z;
    terms->alt_min = b_min - z;
    terms->b_ahead = b_ahead;
    terms->rise = rise;
    terms->z_t = z_t;
    terms->z2 = sb->z2;
    terms->z2_cmd = z2c;
    terms->t_valid = sb->accepted > 0u ? sb->t_valid : (auv_real)NAN;
    terms->z_env = z_env;
    terms->accepted = sb->accepted;
    for (i = 0; i < AUV_SB_N_REJECT; i++) {
        terms->rejected[i] = sb->rejected[i];
    }
    auv_path_local(path, s, z0, z1, sb->z2);
}

void auv_sb_advance(const auv_config *cfg, auv_sb_state *sb, auv_real z2_cmd, auv_real ds)
{
    const auv_real m = cfg->sb_slope, md = cfg->sb_desc; /* climb, descent bounds (z down) */
    const auv_real tau = cfg->params.v[AUV_P_SB_CURV_TAU_M];
    const auv_real z1 = sb->z1, z2 = sb->z2;
    auv_real z1n = z1 + z2 * ds;
    if (z1n > md) {
        z1n = md;
    } else if (z1n < -m) {
        z1n = -m;
    }
    if (tau > AUV_R(0.0)) {
        const auv_real ads = R_FABS(ds);
        sb->z2 = z2 + (ads / (tau + ads)) * (z2_cmd - z2);
    } else {
        sb->z2 = z2_cmd;
    }
    sb->z0 = sb->z0 + AUV_R(0.5) * (z1 + z1n) * ds;
    sb->z1 = z1n;
}
