/* Replay of recorded sensor readings through exported controllers; prints the torques.
 * replay_data.h (written by the test) defines REPLAY_SETS, REPLAY_N, replay_params[] and
 * replay_in[][][2 n + 3] = q (n), qd (n), f (3) per sample. With REPLAY_SETS = 2 the two
 * controllers run interleaved in one program. Prints per sample: set, k, rc, u (n),
 * theta_hat, the force axis (3). */
#include <stdio.h>

#include "fc_scenario.h"
#include "replay_data.h"

int main(void)
{
    fc_controller c[REPLAY_SETS];
    int s, k, i;
    for (s = 0; s < REPLAY_SETS; ++s) {
        fc_init(&c[s], &replay_params[s]);
    }
    for (k = 0; k < REPLAY_N; ++k) {
        for (s = 0; s < REPLAY_SETS; ++s) {
            fc_inputs in;
            fc_outputs out;
            int rc;
            for (i = 0; i < FC_N_JOINTS; ++i) {
                in.q[i] = replay_in[s][k][i];
                in.qd[i] = replay_in[s][k][FC_N_JOINTS + i];
            }
            for (i = 0; i < 3; ++i) {
                in.f[i] = replay_in[s][k][2 * FC_N_JOINTS + i];
            }
            rc = fc_step(&c[s], &in, &out);
            printf("%d %d %d", s, k, rc);
            for (i = 0; i < FC_N_JOINTS; ++i) {
                printf(" %.17e", (double)out.u[i]);
            }
            printf(" %.17e %.17e %.17e %.17e\n", (double)out.theta_hat, (double)out.normal[0],
                   (double)out.normal[1], (double)out.normal[2]);
        }
    }
    return 0;
}
