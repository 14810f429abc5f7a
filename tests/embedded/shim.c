/* ctypes shim for the closed-loop test: one controller on the scenario's parameters. */
#include <stddef.h>

#include "fc_scenario.h"

size_t shim_size(void) { return sizeof(fc_controller); }

void shim_init(fc_controller *c)
{
    fc_params p = FC_SCENARIO_PARAMS_INIT;
    fc_init(c, &p);
}

/* in: q, qd, f (9); out: u (3), p_d (3), f_d (3), theta_hat, xi (3) */
int shim_step(fc_controller *c, const fc_real *in, fc_real *out)
{
    fc_inputs x;
    fc_outputs y;
    int i, rc;
    for (i = 0; i < 3; ++i) {
        x.q[i] = in[i];
        x.qd[i] = in[3 + i];
        x.f[i] = in[6 + i];
    }
    rc = fc_step(c, &x, &y);
    for (i = 0; i < 3; ++i) {
        out[i] = y.u[i];
        out[3 + i] = y.p_d[i];
        out[6 + i] = y.f_d[i];
        out[10 + i] = c->state[i];
        out[13 + i] = y.normal[i];
    }
    out[9] = y.theta_hat;
    return rc;
}
