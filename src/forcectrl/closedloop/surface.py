"""Online estimation of the contact plane's normal (``controller.force_axes: estimated``).

The controller is not told the plane (section 6: "uncertainty occurs as to both the geometry
and the stiffness"). It fits the plane, and the plane's compliance with it, to what it
measures: the tool point p, its velocity pdot = J qd and the contact force f.

The model
---------
The plane of eq. (7), with unit normal n, rest point p0 and stiffness k = 1/theta, holds the
tool at ``n^T (p - p0) = -F theta`` while in contact, F = -n^T f >= 0 the normal force. With
friction (:mod:`forcectrl.closedloop.environment`) f has a tangential part too, but that part is
normal
to n, so ``n^T f = -F`` still. Write the normal as a tilt (a1, a2) of the prior normal n0
over two unit tangents t1, t2 of n0's plane, ``n = (n0 - a1 t1 - a2 t2) / N`` with ``N =
sqrt(1 + a1^2 + a2^2)``, and measure positions from the first contact point p_c, d = p -
p_c. Multiplied by N the plane reads

    n0^T d = C + a1 t1^T d + a2 t2^T d + theta n0^T f - beta1 t1^T f - beta2 t2^T f

with ``beta_i = theta a_i``: linear in w = (C, a1, a2, theta, beta1, beta2) and exact (no
small-angle step, and the regressor does not depend on the estimate). A second relation
comes from the force and the velocity: the normal force and the friction (any isotropic law
along the sliding velocity) span the plane of n and the sliding velocity, and so does pdot
(its normal part is the compliant plane's indentation rate), so ``n^T (f x pdot) = 0``:

    n0^T b = a1 t1^T b + a2 t2^T b,   b = (f x pdot) / (|f| sqrt(|pdot|^2 + v0^2))

(b shrinks to nothing at rest, where it says nothing).

The estimator
-------------
Recursive least squares with stabilised forgetting (Kulhavy and Zarrop, 1993), in the
square-root information form (Bierman, 1977; the recursive plane fit of the
surface-estimation literature, e.g. Karayiannidis and Doulgeri, 2009, who estimate the
normal from the velocity, and Yoshikawa and Sudou, 1993, from force and velocity). The
information the fit holds is

    Lambda <- lambda Lambda + (1 - lambda) Lambda0 + phi phi^T / sp^2 + phi_b phi_b^T / sd^2

with both relations' rows added, and lambda applied, each sample of contact (F >= the
contact threshold, F taken along the previous estimate), lambda = exp(-Ts / memory), sp
the position noise (m), sd the direction noise, and the prior w0 = (0, 0, 0, theta0, 0,
0), Lambda0 = diag(sigma)^-2 with sigma = (1 m, tan tilt, tan tilt, 3 theta0, 3 theta0 tan
tilt, 3 theta0 tan tilt). The unknowns are scaled by sigma (so that Lambda0 = 1 and the
prior's mean is 0), and the fit keeps the triangular factor R of Lambda = R^T R and z = R
w instead of Lambda: each sample Givens rotations take ``[sqrt(lambda) R; sqrt(1 - lambda)
I; phi^T / sp; phi_b^T / sd]`` to triangular form, and w solves R w = z by back
substitution, n_hat = (n0 - a1 t1 - a2 t2) / |.|. The factor spans the square root of
Lambda's range (1e5 where Lambda spans 1e10), so the fit holds in single precision on a
board, where the information matrix would lose its small eigenvalues to rounding. The
forgetting decays the data towards the prior rather than towards nothing, so R never loses
rank and the estimate never winds up where the motion excites nothing. Before the contact
the estimate is the prior, n_hat = n0; while the tool is off the plane afterwards it is
held (nothing comes in, nothing is forgotten).

Assumptions: the surface is one plane, compliant along its normal (eq. (7)); the friction
lies along the sliding velocity (any isotropic law: Coulomb's, viscous, none); the tool
point p is the contact point. Under them both relations are exact, so with noise-free
readings the estimate is the plane's normal as soon as the data determine it: the plane
relation gives the slope along the direction the tool slides once the motion and the force
are not proportional (a stroke at a steady force, say; while the force grows with the
indentation alone, tilt and compliance cannot be told apart), and the force-velocity
relation gives the slope across that direction while the tool slides. Along a tangent the
tool has neither slid along nor across, the prior holds. What the controller's analysis
does not prove: :func:`forcectrl.analysis.analyze` treats the loop with the estimate
frozen; the estimator's convergence rests on the excitation the task gives.
"""

from __future__ import annotations

import math

import casadi as ca

__all__ = ["ESTIMATOR_PARAMS", "N_UNKNOWNS", "estimator_state_size", "plane_normal_step",
           "tangent_basis"]

#: run-time parameters of the force axes (``normal``: the normal only; ``estimated``: the
#: prior normal n0 and the estimator's settings, :class:`forcectrl.closedloop.scenario.ForceAxes`)
ESTIMATOR_PARAMS = ("normal_x", "normal_y", "normal_z", "normal_memory", "normal_tilt",
                    "normal_velocity", "normal_position_noise", "normal_direction_noise",
                    "normal_compliance")
#: the plane fit's unknowns w = (C, a1, a2, theta, beta1, beta2)
N_UNKNOWNS = 6
_TRI = [(i, j) for i in range(N_UNKNOWNS) for j in range(i, N_UNKNOWNS)]


def estimator_state_size() -> int:
    """Entries of the estimator's state: the estimate n_hat (3), the square-root information
    factor R less the prior's (the identity), upper triangle row by row (21), z = R w (6) and
    the first contact point p_c (3). All zero before the contact."""
    return 3 + len(_TRI) + N_UNKNOWNS + 3


def tangent_basis(n0: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Two unit tangents t1, t2 = n0 x t1 of the plane normal to the unit vector n0: t1 is
    x (or y, when n0 is within 45 degrees of x) with its n0 part removed."""
    e = ca.if_else(ca.fabs(n0[0]) < math.sqrt(0.5), ca.DM([1, 0, 0]), ca.DM([0, 1, 0]))
    t1 = e - ca.dot(e, n0) * n0
    t1 = t1 / ca.norm_2(t1)
    return t1, ca.cross(n0, t1)


def _rotate_in(R: list[list[ca.SX]], z: list[ca.SX], row: list[ca.SX], y: ca.SX,
               first: int = 0) -> None:
    """Givens rotations that fold the row ``[row | y]`` into the upper-triangular ``[R | z]``
    (in place; ``row`` zero before column ``first``). R's diagonal stays > 0."""
    row = list(row)
    for j in range(first, N_UNKNOWNS):
        r = ca.sqrt(R[j][j] ** 2 + row[j] ** 2)
        c, s = R[j][j] / r, row[j] / r
        R[j][j] = r
        for k in range(j + 1, N_UNKNOWNS):
            R[j][k], row[k] = c * R[j][k] + s * row[k], c * row[k] - s * R[j][k]
        z[j], y = c * z[j] + s * y, c * y - s * z[j]


def _back_substitute(R: list[list[ca.SX]], z: list[ca.SX]) -> list[ca.SX]:
    """x of the upper-triangular R x = z."""
    x: list[ca.SX] = [ca.SX(0)] * N_UNKNOWNS
    for i in reversed(range(N_UNKNOWNS)):
        x[i] = (z[i] - sum((R[i][k] * x[k] for k in range(i + 1, N_UNKNOWNS)), ca.SX(0))) \
            / R[i][i]
    return x


def _rows(n0: ca.SX, t1: ca.SX, t2: ca.SX, d: ca.SX, f: ca.SX, pdot: ca.SX, prm: ca.SX,
          sigma: ca.SX, threshold: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
    """The two relations of one sample as scaled rows ``(phi, y)``: the plane (the prior's
    prediction theta0 n0^T f moved to the left) and the force-velocity plane."""
    v0, sp, sd, theta0 = prm[5], prm[6], prm[7], prm[8]
    phi = sigma * ca.vertcat(1.0, ca.dot(t1, d), ca.dot(t2, d), ca.dot(n0, f),
                             -ca.dot(t1, f), -ca.dot(t2, f)) / sp
    y = (ca.dot(n0, d) - theta0 * ca.dot(n0, f)) / sp
    b = ca.cross(f, pdot) / (ca.sqrt(ca.dot(f, f) + threshold ** 2 * 1e-12)
                             * ca.sqrt(ca.dot(pdot, pdot) + v0 ** 2))
    phb = sigma * ca.vertcat(0.0, ca.dot(t1, b), ca.dot(t2, b), 0.0, 0.0, 0.0) / sd
    return [(phi, y), (phb, ca.dot(n0, b) / sd)]


def plane_normal_step(s: ca.SX, before: ca.SX, p: ca.SX, pdot: ca.SX, f: ca.SX, prm: ca.SX,
                      Ts: ca.SX, threshold: ca.SX) -> tuple[ca.SX, ca.SX]:
    """One sample of the plane fit (see the module docstring).

    Parameters
    ----------
    s
        The estimator's state (:func:`estimator_state_size` entries; zeros at the start).
    before
        1 while the contact has not been triggered, this sample included; 0 after.
    p, pdot, f
        The tool point (m), its velocity (m/s) and the measured force on the environment
        (N) at this sample.
    prm
        The :data:`ESTIMATOR_PARAMS`.
    Ts, threshold
        The sample time (s) and the contact threshold (N).

    Returns
    -------
    tuple
        The estimate n_hat after this sample (unit) and the state after it.
    """
    n0, memory, tilt = prm[0:3], prm[3], prm[4]
    t1, t2 = tangent_basis(n0)
    ta = ca.sin(tilt) / ca.cos(tilt)  # tan: sin and cos are in every board's math
    sigma = ca.vertcat(1.0, ta, ta, 3 * prm[8], 3 * prm[8] * ta, 3 * prm[8] * ta)
    fresh = s[0:3].T @ s[0:3] == 0  # the first sample: no estimate yet, the prior
    n_prev = ca.if_else(fresh, n0, s[0:3])
    # the first contact point: followed until the contact (or taken at the first sample,
    # for a controller started in contact)
    p_c = ca.if_else(ca.logic_or(before, fresh), p, s[3 + len(_TRI) + N_UNKNOWNS:])
    g = ca.if_else(ca.logic_and(before == 0, -ca.dot(n_prev, f) >= threshold), 1.0, 0.0)
    # sqrt(lambda) in contact; off the plane nothing comes in and nothing is forgotten
    keep = ca.if_else(g > 0, ca.sqrt(ca.exp(-Ts / memory)), 1.0)
    R = [[ca.SX(0)] * N_UNKNOWNS for _ in range(N_UNKNOWNS)]
    for k, (i, j) in enumerate(_TRI):
        R[i][j] = keep * (s[3 + k] + (1.0 if i == j else 0.0))
    z = [keep * s[3 + len(_TRI) + i] for i in range(N_UNKNOWNS)]
    prior = ca.sqrt(1 - keep ** 2)
    for i in range(N_UNKNOWNS):  # the prior's share, sqrt(1 - lambda) I, mean 0
        _rotate_in(R, z, [ca.SX(0)] * i + [prior] + [ca.SX(0)] * (N_UNKNOWNS - 1 - i),
                   ca.SX(0), first=i)
    for phi, y in _rows(n0, t1, t2, p - p_c, f, pdot, prm, sigma, threshold):
        _rotate_in(R, z, [g * phi[i] for i in range(N_UNKNOWNS)], g * y)
    w = sigma * ca.vertcat(*_back_substitute(R, z))
    nhat = n0 - w[1] * t1 - w[2] * t2
    nhat = nhat / ca.norm_2(nhat)
    tri = ca.vertcat(*(R[i][j] - (1.0 if i == j else 0.0) for i, j in _TRI))
    return nhat, ca.vertcat(nhat, tri, ca.vertcat(*z), p_c)
