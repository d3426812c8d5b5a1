/*
 * lawnmower.h - the 3-D image's path: autopilot/path3d.py Lawnmower built from its four numbers
 * (LEGS, LENGTH_M, SPACING_M, RADIUS_M) in double, statement by statement in the order of
 * operations of Lawnmower.__post_init__ (so the segments equal Python's bit for bit; the image
 * rounds them to float for the core, as autopilot/ccore.py's float binding does). Plain C99, no
 * libm (additions and products only): tests/c/test_pil3.py builds it for the host too.
 */
#ifndef PIL_LAWNMOWER_H
#define PIL_LAWNMOWER_H

#include <stdint.h>

/** One segment (autopilot.path3d.Segment), in double. */
typedef struct {
    double s0, length, x0, y0, chi0, cx, cy, radius, turn;
    int32_t kind, label;
} pil_seg;

/** Receives segment i (0, 1, ...) as it is built. */
typedef void (*pil_seg_emit)(void *ctx, int32_t i, const pil_seg *g);

/** The segments of Lawnmower(legs, leg_m, spacing_m, radius_m, depth_m), each handed to
 *  emit(ctx, i, segment) in order (no array: the image rounds each to float as it comes): their
 *  number n >= 1, or -1 when Lawnmower refuses the numbers (legs outside [1, (max_seg + 3) / 4],
 *  a length outside [1, 1e5], a spacing outside [0, 1e5], a radius outside [1, 1e4], a depth
 *  outside [0, 1e4], a value not finite, a spacing under twice the radius with more than one
 *  leg; nothing emitted then) or there would be more than max_seg segments. *length_out (may be
 *  NULL) gets the path's length. */
int pil_lawnmower(int32_t legs, double leg_m, double spacing_m, double radius_m, double depth_m,
                  int32_t max_seg, pil_seg_emit emit, void *ctx, double *length_out);

#endif
