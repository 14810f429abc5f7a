/* Replay of the scenario's simulated run through fc_step: the sensor readings forcectrl
 * simulate computed (q, qd and the contact force f, per sample, in fc_replay_data.h) go in,
 * and each sample's torques are compared with the simulation's. Prints the worst torque
 * difference, max over samples and joints of |u - u_sim|, relative to the run's largest
 * torque max |u_sim| (a float reading of q alone moves a small torque by 1e-3 of itself),
 * and exits 0 within FC_REPLAY_TOL, 1 beyond it, 2 when fc_init or fc_step refuses.
 * Host: make replay && ./fc_replay.  Cortex-M4F under QEMU: make qemu (board/).
 * Written by `forcectrl export-c`. */
#include <math.h>
#include <stdio.h>

#include "fc_scenario.h"
#include "fc_replay_data.h"

int main(void)
{
    static fc_controller ctrl;
    fc_params p = FC_SCENARIO_PARAMS_INIT;
    fc_inputs in;
    fc_outputs out;
    double worst = 0.0, scale = 0.0, worst_rel;
    long k, worst_k = 0;
    int i;
    if (fc_init(&ctrl, &p) != FC_OK) {
        printf("fc_replay: fc_init refused the parameters (%s)\n", fc_param_error(&p));
        return 2;
    }
    for (k = 0; k < FC_REPLAY_N; ++k) {
        int status;
        for (i = 0; i < FC_N_JOINTS; ++i) {
            in.q[i] = fc_replay_in[k][i];
            in.qd[i] = fc_replay_in[k][FC_N_JOINTS + i];
        }
        for (i = 0; i < 3; ++i) {
            in.f[i] = fc_replay_in[k][2 * FC_N_JOINTS + i];
        }
        status = fc_step(&ctrl, &in, &out);
        if (status != FC_OK) {
            printf("fc_replay: sample %ld: fc_step returned %d\n", k, status);
            return 2;
        }
        for (i = 0; i < FC_N_JOINTS; ++i) {
            double d = fabs((double)out.u[i] - fc_replay_u[k][i]);
            double r = fabs(fc_replay_u[k][i]);
            if (d > worst) {
                worst = d;
                worst_k = k;
            }
            scale = r > scale ? r : scale;
        }
    }
    worst_rel = worst / (scale > 0.0 ? scale : 1.0);
    printf("fc_replay: %d samples, worst torque difference %.3e N m at sample %ld, %.3e of "
           "the largest torque %.4g N m, tolerance %.0e: %s\n", FC_REPLAY_N, worst, worst_k,
           worst_rel, scale, FC_REPLAY_TOL,
           worst_rel <= FC_REPLAY_TOL ? "within tolerance" : "BEYOND TOLERANCE");
    return worst_rel <= FC_REPLAY_TOL ? 0 : 1;
}
