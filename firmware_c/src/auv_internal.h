/* Internal helpers of the C core: libm names for the chosen real type, constants. */
#ifndef AUV_INTERNAL_H
#define AUV_INTERNAL_H

#include <math.h>
#include "auv_core.h"

/* C99 compile-time assertion (typedef of an array whose size is negative when false). */
#define AUV_STATIC_ASSERT(cond, tag) typedef char auv_static_assert_##tag[(cond) ? 1 : -1]

#ifdef AUV_REAL_FLOAT
#define R_SIN sinf
#define R_COS cosf
#define R_ATAN2 atan2f
#define R_SQRT sqrtf
#define R_EXP expf
#define R_FABS fabsf
#define R_FMOD fmodf
#define R_FLOOR floorf
#define R_COPYSIGN copysignf
#define R_HYPOT hypotf
#define R_NEARBYINT nearbyintf
#else
#define R_SIN sin
#define R_COS cos
#define R_ATAN2 atan2
#define R_SQRT sqrt
#define R_EXP exp
#define R_FABS fabs
#define R_FMOD fmod
#define R_FLOOR floor
#define R_COPYSIGN copysign
#define R_NEARBYINT nearbyint
#endif

/* math.pi (the double nearest pi; in the float build the float nearest it). */
#define AUV_PI AUV_R(3.141592653589793)

static inline int auv_isfinite(auv_real x) { return isfinite(x) ? 1 : 0; }

#endif
