/* Hostile parameters and readings through the exported C API (built with ASan and UBSan by
 * tests/test_embedded.py). hostile_data.h (written by the test) defines HOSTILE_Q0[], a
 * valid configuration of the arm. Prints one line per case:
 *   init <field> <value#> <rc> <name fc_param_error gives or ->
 *   step <slot> <value#> <rc> <state unchanged 0/1> <state finite 0/1>
 *   spike <rc of the spike> <rc after> <outputs equal to a controller that never saw it>
 *   bound <rc> <state unchanged>   param <rc> <state unchanged> */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fc_scenario.h"
#include "hostile_data.h"

#define NV 8
#if FC_REAL_BYTES == 4
#define HUGE_R 1e38f
#define DENORMAL_R 1e-40f
#define SPIKE_R 1e30f
#else
#define HUGE_R 1e300
#define DENORMAL_R 1e-310
#define SPIKE_R 1e300
#endif
static fc_real value(int i)
{
    switch (i) {
    case 0: return (fc_real)NAN;
    case 1: return (fc_real)INFINITY;
    case 2: return -(fc_real)INFINITY;
    case 3: return HUGE_R;
    case 4: return -HUGE_R;
    case 5: return DENORMAL_R;
    case 6: return 0;
    default: return -1;
    }
}

#define FIELD(name) { #name, &p.name }
#define FIELD3(name, i) { #name, &p.name[i] }

static int state_finite(const fc_controller *c)
{
    int i;
    for (i = 0; i < FC_N_STATE; ++i) {
        if (!isfinite(c->state[i])) return 0;
    }
    return 1;
}

static void good_inputs(fc_inputs *in)
{
    int i;
    for (i = 0; i < FC_N_JOINTS; ++i) {
        in->q[i] = HOSTILE_Q0[i];
        in->qd[i] = 0;
    }
    for (i = 0; i < 3; ++i) in->f[i] = 0;
}

int main(void)
{
    fc_params p = FC_SCENARIO_PARAMS_INIT;
    const fc_params good = FC_SCENARIO_PARAMS_INIT;
    struct { const char *name; fc_real *at; } fields[] = {
        FIELD(kP), FIELD(kD), FIELD(lambda1), FIELD(lambda2), FIELD(lambda3), FIELD(gamma),
        FIELD(k_hat), FIELD(Ts), FIELD(contact_threshold), FIELD3(force_peak, 0),
        FIELD3(force_peak, 1), FIELD3(force_peak, 2), FIELD3(motion_start, 0),
        FIELD3(motion_start, 1), FIELD3(motion_start, 2), FIELD3(motion_displacement, 0),
        FIELD3(motion_displacement, 1), FIELD3(motion_displacement, 2), FIELD(motion_duration),
        FIELD(theta0), FIELD(u_max), FIELD(f_max), FIELD(kP_o), FIELD(kD_o), FIELD(kN),
        FIELD3(R_d, 0), FIELD(kq), FIELD3(q_post, 0), FIELD3(normal0, 0), FIELD(normal_memory),
        FIELD(normal_tilt), FIELD(normal_velocity), FIELD(normal_position_noise),
        FIELD(normal_direction_noise), FIELD(normal_compliance)};
    const int nf = (int)(sizeof fields / sizeof fields[0]);
    fc_controller c, ref, fresh;
    fc_inputs in;
    fc_outputs out, out_ref;
    fc_real before[FC_N_STATE];
    int f, v, s, rc, rc2, k, same;

    /* fc_step before any fc_init succeeded */
    memset(&fresh, 0, sizeof fresh);
    good_inputs(&in);
    printf("uninit %d\n", fc_step(&fresh, &in, &out));

    for (f = 0; f < nf; ++f) {
        for (v = 0; v < NV; ++v) {
            const char *name;
            p = good;
            *fields[f].at = value(v);
            rc = fc_init(&c, &p);
            name = fc_param_error(&p);
            printf("init %s %d %d %s\n", fields[f].name, v, rc, name ? name : "-");
            if (rc != FC_OK) {
                rc2 = fc_step(&c, &in, &out);
                printf("after %s %d %d\n", fields[f].name, v, rc2);
            }
        }
    }

    /* every reading slot: q (n), qd (n), f (3) */
    for (s = 0; s < 2 * FC_N_JOINTS + 3; ++s) {
        for (v = 0; v < NV; ++v) {
            fc_real *slot;
            fc_init(&c, &good);
            good_inputs(&in);
            for (k = 0; k < 3; ++k) fc_step(&c, &in, &out);
            slot = s < FC_N_JOINTS ? &in.q[s] : s < 2 * FC_N_JOINTS ? &in.qd[s - FC_N_JOINTS]
                                                                   : &in.f[s - 2 * FC_N_JOINTS];
            *slot = value(v);
            memcpy(before, c.state, sizeof before);
            rc = fc_step(&c, &in, &out);
            printf("step %d %d %d %d %d\n", s, v, rc,
                   memcmp(before, c.state, sizeof before) == 0, state_finite(&c));
        }
    }

    /* a single force spike: refused, and the controller goes on as if it never came */
    fc_init(&c, &good);
    fc_init(&ref, &good);
    good_inputs(&in);
    for (k = 0; k < 50; ++k) {
        fc_step(&c, &in, &out);
        fc_step(&ref, &in, &out_ref);
    }
    in.f[2] = SPIKE_R;
    rc = fc_step(&c, &in, &out);
    in.f[2] = 0;
    same = 1;
    for (k = 0; k < 50; ++k) {
        rc2 = fc_step(&c, &in, &out);
        fc_step(&ref, &in, &out_ref);
        same = same && rc2 == FC_OK && memcmp(out.u, out_ref.u, sizeof out.u) == 0
               && memcmp(c.state, ref.state, sizeof c.state) == 0;
    }
    printf("spike %d %d %d\n", rc, rc2, same);

    /* a torque above u_max is refused */
    fc_init(&c, &good);
    c.params.u_max = (fc_real)1e-6;
    memcpy(before, c.state, sizeof before);
    rc = fc_step(&c, &in, &out);
    printf("bound %d %d\n", rc, memcmp(before, c.state, sizeof before) == 0);

    /* parameters broken between two calls */
    fc_init(&c, &good);
    fc_step(&c, &in, &out);
    c.params.Ts = (fc_real)NAN;
    memcpy(before, c.state, sizeof before);
    rc = fc_step(&c, &in, &out);
    printf("param %d %d\n", rc, memcmp(before, c.state, sizeof before) == 0);
    return 0;
}
