/* Host benchmark of auv_step: the saturated controller (default parameters) fed a smooth
 * synthetic trajectory near Case I. Usage: bench [steps] [repeats]; prints one line per repeat
 * "ns_per_step <value>" and a checksum. Not part of the core (it uses clock_gettime/printf). */
#include <stdio.h>
#include <stdlib.h>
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
    int r;
    auv_params_default(&p); /* CTRL_TYPE 2: saturated */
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
            auv_step(&cfg, &st, &m, &out);
            sum += (double)out.delta_c;
        }
        t1 = now_ns();
        printf("ns_per_step %.2f\n", (t1 - t0) / (double)steps);
    }
    printf("checksum %.17g steps %lu\n", sum, (unsigned long)st.steps);
    return 0;
}
