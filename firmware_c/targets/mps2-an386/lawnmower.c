/* lawnmower.c - autopilot/path3d.py Lawnmower.__post_init__ in double (lawnmower.h). */
#include <math.h>

#include "lawnmower.h"

/* math.pi (repr), parsed to the same double */
#define PY_PI 3.141592653589793

static int in_range(double v, double lo, double hi)
{
    /* _checked: finite and lo <= v <= hi */
    return isfinite(v) && lo <= v && v <= hi;
}

static int put(pil_seg_emit emit, void *ctx, int32_t cap, int32_t *n, int32_t kind, double s0,
               double length, double x0, double y0, double chi0, double cx, double cy,
               double radius, double turn, int32_t label)
{
    pil_seg seg;
    pil_seg *g = &seg;
    if (*n >= cap) {
        return 0;
    }
    g->kind = kind;
    g->s0 = s0;
    g->length = length;
    g->x0 = x0;
    g->y0 = y0;
    g->chi0 = chi0;
    g->cx = cx;
    g->cy = cy;
    g->radius = radius;
    g->turn = turn;
    g->label = label;
    emit(ctx, *n, g);
    (*n)++;
    return 1;
}

int pil_lawnmower(int32_t legs, double leg_m, double spacing_m, double radius_m, double depth_m,
                  int32_t max_seg, pil_seg_emit emit, void *ctx, double *length_out)
{
    const double L = leg_m, S = spacing_m, R = radius_m;
    double s = 0.0, x = 0.0, y = 0.0, chi, turn, q, gap, cx;
    int32_t i, n = 0, n_max = (max_seg + 3) / 4;
    const int32_t cap = max_seg;
    if (emit == 0 || legs < 1 || legs > n_max) {
        return -1;
    }
    if (!in_range(L, 1.0, 1e5) || !in_range(S, 0.0, 1e5) || !in_range(R, 1.0, 1e4)
        || !in_range(depth_m, 0.0, 1e4)) {
        return -1;
    }
    if (legs > 1 && S < 2.0 * R) {
        return -1; /* the turn cannot join the legs */
    }
    for (i = 0; i < legs; ++i) {
        const int even = i % 2 == 0;
        chi = even ? 0.0 : PY_PI;
        if (!put(emit, ctx, cap, &n, 0, s, L, x, y, chi, 0.0, 0.0, 0.0, 0.0, 2 * i)) {
            return -1;
        }
        s += L;
        x += even ? L : -L;
        if (i == legs - 1) {
            break;
        }
        /* the turn: clockwise (+1) after a +x leg, anticlockwise (-1) after a -x leg */
        turn = even ? 1.0 : -1.0;
        q = 0.5 * PY_PI * R;
        /* first arc: course chi -> pi/2, centre R to the +y side */
        if (!put(emit, ctx, cap, &n, 1, s, q, x, y, chi, x, y + R, R, turn, 2 * i + 1)) {
            return -1;
        }
        s += q;
        y += R;
        x += even ? R : -R;
        gap = S - 2.0 * R;
        if (gap > 0.0) {
            if (!put(emit, ctx, cap, &n, 0, s, gap, x, y, 0.5 * PY_PI, 0.0, 0.0, 0.0, 0.0, 2 * i + 1)) {
                return -1;
            }
            s += gap;
            y += gap;
        }
        /* second arc: course pi/2 -> the next leg's */
        cx = even ? x - R : x + R;
        if (!put(emit, ctx, cap, &n, 1, s, q, x, y, 0.5 * PY_PI, cx, y, R, turn, 2 * i + 1)) {
            return -1;
        }
        s += q;
        x = cx;
        y = y + R;
    }
    if (length_out != 0) {
        *length_out = s;
    }
    return n;
}
