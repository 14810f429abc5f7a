/* forcectrl embedded controller: the glue between fc_controller.h and the generated step. */
#include <math.h>

#include "fc_controller.h"

/* The parameter vector of the generated step, in the order of forcectrl.controller.PARAMS
 * and REFERENCE_PARAMS. */
static void fc_pack_params(const fc_params *p, fc_real v[FC_N_PARAMS])
{
    int i;
    v[0] = p->kP;
    v[1] = p->kD;
    v[2] = p->lambda1;
    v[3] = p->lambda2;
    v[4] = p->lambda3;
    v[5] = p->gamma;
    v[6] = p->k_hat;
    v[7] = p->Ts;
    v[8] = p->contact_threshold;
    for (i = 0; i < 3; ++i) {
        v[9 + i] = p->force_peak[i];
        v[12 + i] = p->motion_start[i];
        v[15 + i] = p->motion_displacement[i];
    }
    v[18] = p->motion_duration;
}

void fc_init(fc_controller *c, const fc_params *p)
{
    int i;
    c->params = *p;
    for (i = 0; i < FC_N_STATE; ++i) {
        c->state[i] = 0;
    }
    c->state[FC_STATE_THETA_HAT] = p->theta0;
    c->state[FC_STATE_T_CONTACT] = -1;
    c->state[FC_STATE_SAMPLE] = 0;
    for (i = 0; i < FC_SZ_W; ++i) {
        c->work[i] = 0;
    }
}

int fc_step(fc_controller *c, const fc_inputs *in, fc_outputs *out)
{
    fc_real prm[FC_N_PARAMS];
    fc_real next[FC_N_STATE];
    const fc_real *arg[FC_SZ_ARG];
    fc_real *res[FC_SZ_RES];
    casadi_int iw[FC_SZ_IW + 1];
    int i;

    fc_pack_params(&c->params, prm);
    arg[0] = in->q;
    arg[1] = in->qd;
    arg[2] = in->f;
    arg[3] = c->state;
    arg[4] = prm;
    res[0] = out->u;
    res[1] = next;
    res[2] = out->p_d;
    res[3] = out->f_d;
    if (FC_CORE(arg, res, iw, c->work, 0) != 0) {
        return FC_ERR_EVAL;
    }
    for (i = 0; i < FC_N_JOINTS; ++i) {
        if (!isfinite(out->u[i])) {
            return FC_ERR_NONFINITE;
        }
    }
    for (i = 0; i < FC_N_STATE; ++i) {
        if (!isfinite(next[i])) {
            return FC_ERR_NONFINITE;
        }
    }
    for (i = 0; i < FC_N_STATE; ++i) {
        c->state[i] = next[i];
    }
    out->theta_hat = c->state[FC_STATE_THETA_HAT];
    out->in_contact = c->state[FC_STATE_T_CONTACT] >= 0;
    return FC_OK;
}
