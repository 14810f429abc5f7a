/* Replay of recorded sensor readings through exported controllers; prints the torques.
 * replay_data.h (written by the test) defines REPLAY_SETS, REPLAY_N, replay_params[] and
 * replay_in[][][9] = q (3), qd (3), f (3) per sample. With REPLAY_SETS = 2 the two
 * controllers run interleaved in one program. */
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
            for (i = 0; i < 3; ++i) {
                in.q[i] = replay_in[s][k][i];
                in.qd[i] = replay_in[s][k][3 + i];
                in.f[i] = replay_in[s][k][6 + i];
            }
            rc = fc_step(&c[s], &in, &out);
            printf("%d %d %d %.17e %.17e %.17e %.17e\n", s, k, rc, (double)out.u[0],
                   (double)out.u[1], (double)out.u[2], (double)out.theta_hat);
        }
    }
    return 0;
}
