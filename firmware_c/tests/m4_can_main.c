/* Cortex-M4F image for the size report with the fin-servo CAN codec: each period, one core
 * step, the command encoded as FIN_CMD (servo_units_rad_to_raw + servo_encode_cmd) and a
 * FIN_STATUS decoded into the measured fin angle (servo_decode_status + servo_units_rad_from_raw).
 * Linked with newlib's libm, no startup code: sizes (and the absence of soft-double) only. */
#include <string.h>
#include "auv_core.h"
#include "servo_codec.h"
#include "servo_units.h"
static auv_config cfg;
static auv_state st;
volatile auv_real sink;
volatile auv_measurement meas_in;
volatile uint8_t frame_out[8];
volatile uint8_t frame_in[8];
int main(void);
int main(void)
{
    auv_params p;
    auv_output out;
    auv_measurement m;
    servo_cmd_t cmd = {0, 1u, 0u, 0u, 0u};
    servo_status_t sst;
    uint8_t buf[8];
    int i;
    memset(&out, 0, sizeof out); /* auv_step leaves it untouched on an error return */
    auv_params_default(&p);
    if (auv_config_init(&cfg, &p, 0, 0, AUV_R(1.0)) != AUV_OK) return 1;
    auv_state_init(&cfg, &st, AUV_R(0.0));
    for (;;) {
        m.t = meas_in.t; m.x = meas_in.x; m.z = meas_in.z; m.theta = meas_in.theta;
        m.u = meas_in.u; m.w = meas_in.w; m.q = meas_in.q;
        auv_step(&cfg, &st, &m, &out);
        if (servo_units_rad_to_raw(out.delta_c, &cmd.angle_cdeg) == AUV_OK) {
            cmd.counter = (uint8_t)((cmd.counter + 1u) & 0x0Fu);
            cmd.step = st.steps;
            if (servo_encode_cmd(&cmd, buf) == AUV_OK) {
                for (i = 0; i < 8; i++) frame_out[i] = buf[i];
            }
        }
        for (i = 0; i < 8; i++) buf[i] = frame_in[i];
        if (servo_decode_status(SERVO_STATUS_ID, 0, buf, 8, &sst) == AUV_OK) {
            sink = servo_units_rad_from_raw(sst.meas_cdeg);
        }
    }
}
void _exit(int code);
void _exit(int code) { (void)code; for (;;) { } }
