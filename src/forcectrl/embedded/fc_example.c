/* A replay loop for the board engineer: one controller, fc_init once, fc_step once per
 * sample. Here the readings are the arm held at the scenario's start configuration
 * (FC_SCENARIO_Q0, at rest, no contact force); on a board, read_sensors() reads the
 * encoders and the force sensor and apply_torques() drives the motors, every Ts.
 * Build: make example && ./fc_example.  Written by `forcectrl export-c`. */
#include <stdio.h>

#include "fc_scenario.h"

static const fc_real start_q[FC_N_JOINTS] = FC_SCENARIO_Q0;

static void read_sensors(fc_inputs *in)
{
    int i;
    for (i = 0; i < FC_N_JOINTS; ++i) {
        in->q[i] = start_q[i];
        in->qd[i] = 0;
    }
    in->f[0] = 0;
    in->f[1] = 0;
    in->f[2] = 0;
}

static void apply_torques(const fc_outputs *out, long k)
{
    if (k % 250 == 0) {
        printf("sample %4ld  u[0] = %12.6g N m  p_d = (%.6g, %.6g, %.6g) m\n", k,
               (double)out->u[0], (double)out->p_d[0], (double)out->p_d[1],
               (double)out->p_d[2]);
    }
}

int main(void)
{
    static fc_controller ctrl;
    fc_params p = FC_SCENARIO_PARAMS_INIT;
    fc_inputs in;
    fc_outputs out;
    long k;
    const char *bad = fc_param_error(&p);
    if (bad != 0 || fc_init(&ctrl, &p) != FC_OK) {
        printf("fc_init refused the parameters (%s)\n", bad != 0 ? bad : "?");
        return 1;
    }
    for (k = 0; k < 1000; ++k) {
        int status;
        read_sensors(&in);
        status = fc_step(&ctrl, &in, &out);
        if (status != FC_OK) {
            printf("sample %ld: fc_step returned %d; the torques must not be applied\n", k,
                   status);
            return 2;
        }
        apply_torques(&out, k);
    }
    printf("1000 samples at Ts = %g s: ok\n", (double)p.Ts);
    return 0;
}
