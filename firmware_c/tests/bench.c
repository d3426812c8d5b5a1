/* Host benchmark of auv_step: the saturated controller (default parameters) fed a smooth
 * synthetic trajectory near Case I. Usage: bench [steps] [repeats] [sb]; prints one line per
 * repeat "ns_per_step <value>" and a checksum. With "sb": SB_ENABLE = 1 and auv_step_rng, the
 * altimeter read every 20th step (10 Hz) and the four DVL beams every 40th (5 Hz) over a flat
 * bottom 5 m below (no reading: rng NaN). Not part of the core (it uses clock_gettime/printf). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <math.h>
#include "auv_core.h"

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static auv_config cfg;
static auv_state st;

int main(int argc, char **argv)
{
    long steps = argc > 1 ? atol(argv[1]) : 200000;
    int reps = argc > 2 ? atoi(argv[2]) : 5;
    auv_params p;
    auv_output out;
    double sum = 0.0;
    int r, j;
    const int sb = argc > 3 && strcmp(argv[3], "sb") == 0;
    auv_ranges rng;
    auv_params_default(&p); /* CTRL_TYPE 2: saturated */
    if (sb && auv_params_set(&p, AUV_P_SB_ENABLE, AUV_R(1.0)) != AUV_OK) {
        return 1;
    }
    if (auv_config_init(&cfg, &p, NULL, NULL, AUV_R(1.0)) != AUV_OK) {
        return 1;
    }
    for (r = 0; r < reps; r++) {
        long k;
        double t0, t1;
        auv_state_init(&cfg, &st, AUV_R(0.0));
        t0 = now_ns();
        for (k = 0; k < steps; k++) {
            const double t = (double)k * 0.005;
            auv_measurement m;
            m.t = (auv_real)t;
            m.x = (auv_real)(-4.0 + 1.25 * t);
            m.z = (auv_real)(15.0 + 5.0 * (1.0 - exp(-0.2 * t)) + 0.1 * sin(0.3 * t));
            m.theta = (auv_real)(0.1 * sin(0.2 * t));
            m.u = AUV_R(1.25);
            m.w = (auv_real)(0.02 * cos(0.2 * t));
            m.q = (auv_real)(0.02 * cos(0.2 * t));
            if (sb) {
                const double alt = 25.0 - (double)m.z;
                rng.mode = AUV_BF_TRACK;
                rng.fwd_r = (auv_real)NAN; /* no forward sonar */
                rng.fwd_age = AUV_R(0.0);
                for (j = 0; j < AUV_SB_N_BEAMS; j++) {
                    const int read = j == 0 ? k % 20 == 0 : k % 40 == 0;
                    rng.r[j] = read ? (auv_real)(j == 0 ? alt : alt / 0.8660254037844387)
                                    : (auv_real)NAN;
                    rng.age[j] = AUV_R(0.0);
                }
                auv_step_rng(&cfg, &st, &m, cfg.h, &rng, &out);
            } else {
                auv_step(&cfg, &st, &m, &out);
            }
            sum += (double)out.delta_c;
        }
        t1 = now_ns();
        printf("ns_per_step %.2f\n", (t1 - t0) / (double)steps);
    }
    printf("checksum %.17g steps %lu\n", sum, (unsigned long)st.steps);
    return 0;
}
