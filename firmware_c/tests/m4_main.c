/* Minimal Cortex-M4F image for the size report: one config, one state, steps from a buffer.
 * Linked with newlib's libm (-specs=nano.specs), no startup code: sizes only, never run. */
#include <string.h>
#include "auv_core.h"
static auv_config cfg;
static auv_state st;
volatile auv_real sink;
volatile auv_measurement meas_in;
int main(void);
int main(void)
{
    auv_params p;
    auv_output out;
    auv_measurement m;
    memset(&out, 0, sizeof out); /* auv_step leaves it untouched on an error return */
    auv_params_default(&p);
    if (auv_config_init(&cfg, &p, 0, 0, AUV_R(1.0)) != AUV_OK) return 1;
    auv_state_init(&cfg, &st, AUV_R(0.0));
    for (;;) {
        m.t = meas_in.t; m.x = meas_in.x; m.z = meas_in.z; m.theta = meas_in.theta;
        m.u = meas_in.u; m.w = meas_in.w; m.q = meas_in.q;
        auv_step(&cfg, &st, &m, &out);
        sink = out.delta_c;
    }
}
void _exit(int code);
void _exit(int code) { (void)code; for (;;) { } }
