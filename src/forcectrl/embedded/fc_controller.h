/*
 * forcectrl embedded controller: the inverse-dynamics parallel force/position controller of
 * Villani, Natale, Siciliano and Canudas de Wit, for one robot and one force law (see
 * fc_config.h), with the contact trigger and the references of section 6 built in.
 *
 * One call of fc_step() is one control sample (period params.Ts, 1 ms in the paper):
 *   eq. (8)        u = B(q) qdd_c + C(q, qd) qd + d(qd) + g(q) + J_p^T f
 *                  qdd_c = J^-1 (a - Jdot qd)                       (n = m)
 *                  qdd_c = J_B+ (a - Jdot qd) + (I - J_B+ J) z           (n > m),
 *                  J_B+ = B^-1 J^T (J B^-1 J^T)^-1, z = -kN qd + kq (q_post - q)
 *   full pose      a = [a_p + a_f; a_o], a_o = -kD_o J_o qd + kP_o e_O, e_O the vector part
 *                  of the quaternion of R_d R_e^T (eta >= 0); J = [J_p; J_o]
 *   approach axis  a = [a_p + a_f; S (kP_o z_e x z_d - kD_o J_o qd)], S the tool frame's x
 *                  and y rows; J = [J_p; S J_o] (the tool's roll left free)
 *   force axes     all (the paper), or along one direction nu: the scenario's normal
 *                  (normal) or the controller's own estimate of it (estimated, a recursive
 *                  least-squares fit of the plane and its compliance to p, J qd and f; see
 *                  the README); the force error is then nu nu^T (f_d - f) with the desired
 *                  force's magnitude along nu, and J_p^T f keeps the whole reading
 *   eq. (10)       a = a_p + a_f
 *   eq. (11)       a_p = pdd_d + kD (pd_d - J qd) + kP (p_d - p)     (corrected form)
 *   eq. (12)       a_f = xi'' + kD xi' + kP xi
 *   eq. (14)       xi'' + lambda2 xi' = lambda1 f_c
 *   force law      regulation (13), known stiffness (15)-(16) or adaptive (24)-(26)
 * The controller states advance by forward Euler over Ts.
 *
 * No heap, no recursion, no static mutable data: all state lives in the caller's
 * fc_controller, so any number of controllers can run side by side. C99.
 *
 * Units: SI (m, s, N, rad, N m). Vectors in the robot's base frame.
 */
#ifndef FC_CONTROLLER_H
#define FC_CONTROLLER_H

#include "fc_config.h"
#include "fc_core.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Run-time parameters; may be changed between two calls of fc_step(). */
typedef struct fc_params {
    fc_real kP;                    /**< position stiffness of eqs. (11)-(12), 1/s^2 */
    fc_real kD;                    /**< position damping of eqs. (11)-(12), 1/s */
    fc_real lambda1;               /**< force-filter gain of eq. (14), 1/s^2 */
    fc_real lambda2;               /**< force-filter damping of eq. (14), 1/s */
    fc_real lambda3;               /**< filter pole of eq. (25), 1/s (adaptive law) */
    fc_real gamma;                 /**< adaptation gain of eq. (26), m/(N^2 s) (adaptive law) */
    fc_real k_hat;                 /**< stiffness estimate of eq. (15), N/m (known stiffness) */
    fc_real Ts;                    /**< sample time, s */
    fc_real kP_o;                  /**< orientation stiffness, 1/s^2 (full-pose task) */
    fc_real kD_o;                  /**< orientation damping, 1/s (full-pose task) */
    fc_real kN;                    /**< null-space joint damping, 1/s (FC_N_JOINTS > FC_TASK_DIM) */
    fc_real kq;                    /**< null-space posture stiffness, 1/s^2 (FC_N_JOINTS >
                                        FC_TASK_DIM; 0: damping only) */
    fc_real contact_threshold;     /**< |f| (N) whose first sample starts the force teeth */
    fc_real force_peak[3];         /**< force at the top of a tooth, N (on the environment) */
    fc_real motion_start[3];       /**< start of the straight segment p_d, m */
    fc_real motion_displacement[3]; /**< displacement of the segment, m */
    fc_real motion_duration;       /**< duration of the segment (quintic time law), s */
    fc_real R_d[9];                /**< desired tool rotation, row by row (base frame);
                                        full-pose and axis tasks, a rotation matrix */
    fc_real q_post[FC_N_JOINTS];   /**< null-space posture, rad (m) (FC_N_JOINTS > FC_TASK_DIM) */
    fc_real normal0[3];            /**< force axes normal: the plane's unit normal; estimated:
                                        the prior normal, the estimate before the contact */
    fc_real normal_memory;         /**< estimated: time over which old readings fade, s */
    fc_real normal_tilt;           /**< estimated: prior standard deviation of the plane's tilt
                                        from normal0, rad (0 < tilt <= 1.5) */
    fc_real normal_velocity;       /**< estimated: speed below which the sliding direction is
                                        trusted less, m/s */
    fc_real normal_position_noise; /**< estimated: the tool point's uncertainty, m */
    fc_real normal_direction_noise; /**< estimated: the force and velocity directions'
                                        uncertainty, rad */
    fc_real normal_compliance;     /**< estimated: prior contact compliance, m/N */
    fc_real theta0;                /**< initial compliance estimate theta_hat(0), m/N (fc_init) */
    fc_real dyn_gamma;             /**< FC_DYNAMICS: adaptation gain (dimensionless) */
    fc_real dyn_lambda;            /**< FC_DYNAMICS: lambda of v_r = pd_c + lambda (p_c - p), 1/s */
    fc_real dyn_K_D[FC_N_JOINTS * FC_N_JOINTS]; /**< FC_DYNAMICS: damping K_D, row by row,
                                        N m s/rad (symmetric positive definite) */
    fc_real dyn_epsilon;           /**< FC_DYNAMICS, projection law: the floor L >= eps L(0) */
    fc_real dyn_kappa;             /**< FC_DYNAMICS, composite term: its weight (0: none) */
    fc_real dyn_filter_a;          /**< FC_DYNAMICS, composite term: filter pole a, rad/s */
    fc_real dyn_theta0[FC_N_THETA]; /**< FC_DYNAMICS: theta_hat(0), the standard parameters
                                        m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz, Ia, fv, fc
                                        link by link (fc_init) */
    fc_real u_max;                 /**< largest |u_i| accepted, N m: a sample asking more is
                                        refused (FC_ERR_BOUND); the actuators' limit */
    fc_real f_max;                 /**< largest |f_i| reading accepted, N: a larger one is
                                        refused (FC_ERR_INPUT); the force sensor's range */
} fc_params;

/** Sensor readings of one sample. */
typedef struct fc_inputs {
    fc_real q[FC_N_JOINTS];        /**< joint positions, rad (m for a prismatic joint) */
    fc_real qd[FC_N_JOINTS];       /**< joint velocities, rad/s */
    fc_real f[3];                  /**< force exerted by the tool on the environment, N */
} fc_inputs;

/** Results of one sample. */
typedef struct fc_outputs {
    fc_real u[FC_N_JOINTS];        /**< torques to apply over the next sample, N m: the
                                        joints', or the motors' (FC_TORQUE_SIDE) */
    fc_real p_d[3];                /**< desired position at this sample, m */
    fc_real f_d[3];                /**< desired force at this sample, N */
    fc_real theta_hat;             /**< compliance estimate after this sample, m/N */
    fc_real normal[3];             /**< the direction the force loop acted along at this
                                        sample: the estimate (estimated), normal0 (normal);
                                        zeros for all */
    int in_contact;                /**< 1 once the contact trigger has fired */
    fc_real theta_dyn[FC_N_THETA]; /**< FC_DYNAMICS: the adapted standard parameters after
                                        this sample (dyn_theta0's layout); zeros without */
} fc_outputs;

/** One controller instance: parameters, state and work memory (FC_CONTROLLER_BYTES). */
typedef struct fc_controller {
    fc_params params;              /**< run-time parameters (copied by fc_init) */
    int ready;                     /**< 1 after a successful fc_init */
    fc_real state[FC_N_STATE];     /**< xi, xi', phibar, theta_hat, phibar_set, t_contact, k
                                        (and, estimated, the plane fit's: FC_STATE_NORMAL) */
    fc_real work[FC_SZ_W];         /**< work array of the generated step */
} fc_controller;

enum {
    FC_OK = 0,                     /**< torques computed, state advanced */
    FC_ERR_EVAL = 1,               /**< the generated step reported an error */
    FC_ERR_NONFINITE = 2,          /**< a torque or the next state would be NaN/inf */
    FC_ERR_PARAM = 3,              /**< a parameter is non-finite or out of range (see
                                        fc_param_error), fc_init has not succeeded, or an
                                        argument is NULL */
    FC_ERR_INPUT = 4,              /**< a reading is non-finite, or |f_i| > f_max */
    FC_ERR_BOUND = 5               /**< a torque would exceed u_max in magnitude */
};

/** The name of the first parameter that is non-finite or out of range ("kP", "Ts",
 *  "force_peak", ...), or NULL when all are valid. The ranges are those of the scenario
 *  validation: gains > 0, 1e-6 <= Ts <= 1, contact_threshold > 0, motion_duration > 0,
 *  u_max > 0, f_max > 0, every field finite; lambda3, gamma, theta0 > 0 for the adaptive law
 *  and k_hat > 0 for the known-stiffness law; kP_o, kD_o > 0 and R_d a rotation (within
 *  1e-4) for the full-pose and axis tasks; kN > 0 and kq >= 0 for a redundant arm; normal0
 *  a unit vector (within 1e-4) for the normal and estimated force axes; normal_memory,
 *  normal_velocity, the noises and normal_compliance > 0 and 0 < normal_tilt <= 1.5 for
 *  estimated. A NULL p gives "NULL". */
const char *fc_param_error(const fc_params *p);

/** Set the parameters and the state at t = 0 (xi = xi' = 0, theta_hat = theta0, the plane
 *  fit at its prior).
 *  Returns FC_OK, or FC_ERR_PARAM (the controller is then unusable: fc_step returns
 *  FC_ERR_PARAM until an fc_init succeeds). A NULL c or p gives FC_ERR_PARAM, and nothing
 *  is written through a NULL pointer. */
int fc_init(fc_controller *c, const fc_params *p);

/** One control sample at t = k Ts: torques for the readings in `in`. Returns FC_OK or an
 *  FC_ERR_* code; on any error the state is left unchanged (a single bad sample never
 *  poisons the controller) and `out` must not be applied. The parameters are checked again
 *  at every call, since the caller may change them between calls. A NULL c, in or out
 *  gives FC_ERR_PARAM, and nothing is read or written through a NULL pointer. */
int fc_step(fc_controller *c, const fc_inputs *in, fc_outputs *out);

#ifdef __cplusplus
}
#endif

#endif /* FC_CONTROLLER_H */
