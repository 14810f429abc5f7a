/* forcectrl embedded controller: the glue between fc_controller.h and the generated step. */
#include <math.h>

#include "fc_controller.h"

/* The parameter vector of the generated step, in the order of forcectrl.closedloop.controller.PARAMS,
 * REFERENCE_PARAMS, the posture, (force axes other than all) AXES_PARAMS and (FC_DYNAMICS) the
 * adaptation's, forcectrl.closedloop.dynamics.DynamicsSettings.vector. */
static void fc_pack_params(const fc_params *p, fc_real v[FC_N_PARAMS])
{
    int i;
    const int post = 32, axes = 32 + FC_N_JOINTS;
    v[0] = p->kP;
    v[1] = p->kD;
    v[2] = p->lambda1;
    v[3] = p->lambda2;
    v[4] = p->lambda3;
    v[5] = p->gamma;
    v[6] = p->k_hat;
    v[7] = p->Ts;
    v[8] = p->kP_o;
    v[9] = p->kD_o;
    v[10] = p->kN;
    v[11] = p->kq;
    v[12] = p->contact_threshold;
    for (i = 0; i < 3; ++i) {
        v[13 + i] = p->force_peak[i];
        v[16 + i] = p->motion_start[i];
        v[19 + i] = p->motion_displacement[i];
    }
    v[22] = p->motion_duration;
    for (i = 0; i < 9; ++i) {
        v[23 + i] = p->R_d[i];
    }
    for (i = 0; i < FC_N_JOINTS; ++i) {
        v[post + i] = p->q_post[i];
    }
#if FC_FORCE_AXES_ID != FC_FORCE_AXES_ALL
    for (i = 0; i < 3; ++i) {
        v[axes + i] = p->normal0[i];
    }
    v[axes + 3] = p->normal_memory;
    v[axes + 4] = p->normal_tilt;
    v[axes + 5] = p->normal_velocity;
    v[axes + 6] = p->normal_position_noise;
    v[axes + 7] = p->normal_direction_noise;
    v[axes + 8] = p->normal_compliance;
#endif
#if FC_DYNAMICS
    {
        const int dyn = axes + (FC_FORCE_AXES_ID != FC_FORCE_AXES_ALL ? 9 : 0);
        const int nn = FC_N_JOINTS * FC_N_JOINTS;
        v[dyn] = p->dyn_gamma;
        v[dyn + 1] = p->dyn_lambda;
        for (i = 0; i < nn; ++i) {
            v[dyn + 2 + i] = p->dyn_K_D[i];
        }
        v[dyn + 2 + nn] = p->dyn_epsilon;
        v[dyn + 3 + nn] = p->dyn_kappa;
        v[dyn + 4 + nn] = p->dyn_filter_a;
    }
#endif
    (void)axes;
}

static fc_real fc_abs(fc_real x)
{
    return x < 0 ? -x : x;
}

static int fc_finite_pos(fc_real x)
{
    return isfinite(x) && x > 0;
}

static int fc_finite3(const fc_real v[3])
{
    return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]);
}

#if FC_ORIENTATION_ID != FC_ORIENTATION_NONE
/* R R^T = I within 1e-4 and det R > 0 (every entry finite) */
static int fc_rotation(const fc_real R[9])
{
    int i, j, k;
    fc_real det;
    for (i = 0; i < 9; ++i) {
        if (!isfinite(R[i])) return 0;
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            fc_real dot = 0;
            for (k = 0; k < 3; ++k) dot += R[3 * i + k] * R[3 * j + k];
            if (fc_abs(dot - (i == j)) > (fc_real)1e-4) return 0;
        }
    }
    det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6])
        + R[2] * (R[3] * R[7] - R[4] * R[6]);
    return det > 0;
}
#endif

const char *fc_param_error(const fc_params *p)
{
    int i;
    if (p == 0) return "NULL";
    if (!fc_finite_pos(p->kP)) return "kP";
    if (!fc_finite_pos(p->kD)) return "kD";
    if (!fc_finite_pos(p->lambda1)) return "lambda1";
    if (!fc_finite_pos(p->lambda2)) return "lambda2";
    if (!(isfinite(p->lambda3) && p->lambda3 >= 0)) return "lambda3";
    if (!(isfinite(p->gamma) && p->gamma >= 0)) return "gamma";
    if (!(isfinite(p->k_hat) && p->k_hat >= 0)) return "k_hat";
    if (!(isfinite(p->theta0) && p->theta0 >= 0)) return "theta0";
    if (!(isfinite(p->kP_o) && p->kP_o >= 0)) return "kP_o";
    if (!(isfinite(p->kD_o) && p->kD_o >= 0)) return "kD_o";
    if (!(isfinite(p->kN) && p->kN >= 0)) return "kN";
    if (!(isfinite(p->kq) && p->kq >= 0)) return "kq";
    for (i = 0; i < 9; ++i) {
        if (!isfinite(p->R_d[i])) return "R_d";
    }
    for (i = 0; i < FC_N_JOINTS; ++i) {
        if (!isfinite(p->q_post[i])) return "q_post";
    }
    if (!fc_finite3(p->normal0)) return "normal0";
    if (!isfinite(p->normal_memory)) return "normal_memory";
    if (!isfinite(p->normal_tilt)) return "normal_tilt";
    if (!isfinite(p->normal_velocity)) return "normal_velocity";
    if (!isfinite(p->normal_position_noise)) return "normal_position_noise";
    if (!isfinite(p->normal_direction_noise)) return "normal_direction_noise";
    if (!isfinite(p->normal_compliance)) return "normal_compliance";
#if FC_FORCE_AXES_ID != FC_FORCE_AXES_ALL
    if (fc_abs(p->normal0[0] * p->normal0[0] + p->normal0[1] * p->normal0[1]
               + p->normal0[2] * p->normal0[2] - 1) > (fc_real)1e-4) return "normal0";
#endif
#if FC_FORCE_AXES_ID == FC_FORCE_AXES_ESTIMATED
    if (!(p->normal_memory > 0)) return "normal_memory";
    if (!(p->normal_tilt > 0 && p->normal_tilt <= (fc_real)1.5)) return "normal_tilt";
    if (!(p->normal_velocity > 0)) return "normal_velocity";
    if (!(p->normal_position_noise > 0)) return "normal_position_noise";
    if (!(p->normal_direction_noise > 0)) return "normal_direction_noise";
    if (!(p->normal_compliance > 0)) return "normal_compliance";
#endif
#if FC_ORIENTATION_ID != FC_ORIENTATION_NONE
    if (!(p->kP_o > 0)) return "kP_o";
    if (!(p->kD_o > 0)) return "kD_o";
    if (!fc_rotation(p->R_d)) return "R_d";
#endif
#if FC_N_JOINTS > FC_TASK_DIM
    if (!(p->kN > 0)) return "kN";
#endif
#if FC_LAW_ID == FC_LAW_ADAPTIVE
    if (!(p->lambda3 > 0)) return "lambda3";
    if (!(p->gamma > 0)) return "gamma";
    if (!(p->theta0 > 0)) return "theta0";
#elif FC_LAW_ID == FC_LAW_KNOWN_STIFFNESS
    if (!(p->k_hat > 0)) return "k_hat";
#endif
    if (!(isfinite(p->Ts) && p->Ts >= (fc_real)1e-6 && p->Ts <= 1)) return "Ts";
    if (!fc_finite_pos(p->contact_threshold)) return "contact_threshold";
    if (!fc_finite3(p->force_peak)) return "force_peak";
    if (!fc_finite3(p->motion_start)) return "motion_start";
    if (!fc_finite3(p->motion_displacement)) return "motion_displacement";
    if (!fc_finite_pos(p->motion_duration)) return "motion_duration";
#if FC_DYNAMICS
    if (!fc_finite_pos(p->dyn_gamma)) return "dyn_gamma";
    if (!fc_finite_pos(p->dyn_lambda)) return "dyn_lambda";
    for (i = 0; i < FC_N_JOINTS * FC_N_JOINTS; ++i) {
        if (!isfinite(p->dyn_K_D[i])) return "dyn_K_D";
    }
    for (i = 0; i < FC_N_JOINTS; ++i) {
        if (!(p->dyn_K_D[i * (FC_N_JOINTS + 1)] > 0)) return "dyn_K_D";
    }
    if (!(isfinite(p->dyn_epsilon) && p->dyn_epsilon > 0 && p->dyn_epsilon < 1))
        return "dyn_epsilon";
    if (!(isfinite(p->dyn_kappa) && p->dyn_kappa >= 0)) return "dyn_kappa";
    if (!(isfinite(p->dyn_filter_a) && p->dyn_filter_a >= 0)) return "dyn_filter_a";
    for (i = 0; i < FC_N_THETA; ++i) {
        if (!isfinite(p->dyn_theta0[i])) return "dyn_theta0";
    }
#endif
    if (!fc_finite_pos(p->u_max)) return "u_max";
    if (!fc_finite_pos(p->f_max)) return "f_max";
    return 0;
}

int fc_init(fc_controller *c, const fc_params *p)
{
    int i;
    if (c == 0) {
        return FC_ERR_PARAM;
    }
    c->ready = 0;
    if (fc_param_error(p) != 0) {
        return FC_ERR_PARAM;
    }
    c->params = *p;
    for (i = 0; i < FC_N_STATE; ++i) {
        c->state[i] = 0;
    }
    c->state[FC_STATE_THETA_HAT] = p->theta0;
    c->state[FC_STATE_T_CONTACT] = -1;
    c->state[FC_STATE_SAMPLE] = 0;
#if FC_DYNAMICS
    for (i = 0; i < FC_N_THETA; ++i) {
        c->state[FC_STATE_THETA_DYN + i] = p->dyn_theta0[i];
    }
#endif
    for (i = 0; i < FC_SZ_W; ++i) {
        c->work[i] = 0;
    }
    c->ready = 1;
    return FC_OK;
}

int fc_step(fc_controller *c, const fc_inputs *in, fc_outputs *out)
{
    fc_real prm[FC_N_PARAMS];
    fc_real next[FC_N_STATE];
    const fc_real *arg[FC_SZ_ARG];
    fc_real *res[FC_SZ_RES];
    casadi_int iw[FC_SZ_IW + 1];
    int i;

    if (c == 0 || in == 0 || out == 0) {
        return FC_ERR_PARAM;
    }
    if (c->ready != 1 || fc_param_error(&c->params) != 0) {
        return FC_ERR_PARAM;
    }
    for (i = 0; i < FC_N_JOINTS; ++i) {
        if (!isfinite(in->q[i]) || !isfinite(in->qd[i])) {
            return FC_ERR_INPUT;
        }
    }
    for (i = 0; i < 3; ++i) {
        if (!isfinite(in->f[i]) || fc_abs(in->f[i]) > c->params.f_max) {
            return FC_ERR_INPUT;
        }
    }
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
#if FC_DYNAMICS
    res[4] = 0; /* the sliding variable s: not needed */
#endif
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
    for (i = 0; i < FC_N_JOINTS; ++i) {
        if (fc_abs(out->u[i]) > c->params.u_max) {
            return FC_ERR_BOUND;
        }
    }
    for (i = 0; i < FC_N_STATE; ++i) {
        c->state[i] = next[i];
    }
    out->theta_hat = c->state[FC_STATE_THETA_HAT];
    for (i = 0; i < FC_N_THETA; ++i) {
#if FC_DYNAMICS
        out->theta_dyn[i] = c->state[FC_STATE_THETA_DYN + i];
#else
        out->theta_dyn[i] = 0;
#endif
    }
    out->in_contact = c->state[FC_STATE_T_CONTACT] >= 0;
    for (i = 0; i < 3; ++i) {
#if FC_FORCE_AXES_ID == FC_FORCE_AXES_ESTIMATED
        out->normal[i] = c->state[FC_STATE_NORMAL + i];
#elif FC_FORCE_AXES_ID == FC_FORCE_AXES_NORMAL
        out->normal[i] = c->params.normal0[i];
#else
        out->normal[i] = 0;
#endif
    }
    return FC_OK;
}
