"""The plant's integrators (forcectrl.closedloop.integrators) against closed-form solutions of
linear
mechanical systems ``M qdd + D qd + K q = u`` (the matrix exponential), and the loop form
of their substeps."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from forcectrl import load_model, load_scenario
from forcectrl.closedloop.integrators import UNROLL, cvodes_step, rk4_step, rosenbrock_step, unroll
from forcectrl.simulate import closed_loop_step

rng = np.random.default_rng(7)
N = 3
_A = rng.standard_normal((N, N))
M = _A @ _A.T + N * np.eye(N)
K = np.diag([40.0, 10.0, 25.0])


def _system(D: np.ndarray):
    """The linear system as dynamics and as mechanics (M, h, D, K exact: for it ROS2 is the
    Rosenbrock method with the exact Jacobian)."""
    z, u, c = ca.SX.sym("z", 2 * N), ca.SX.sym("u", N), ca.SX.sym("env", 1)
    q, qd = z[:N], z[N:]
    h = u - D @ qd - c * (K @ q)
    dyn = ca.Function("dyn", [z, u, c], [ca.vertcat(qd, ca.solve(ca.DM(M), h))],
                      ["z", "u", "env"], ["zdot"])
    mech = ca.Function("mech", [z, u, c], [ca.DM(M), h, ca.DM(D), c * ca.DM(K)],
                       ["z", "u", "env"], ["M", "h", "D", "K"])
    return dyn, mech


def _exact(D: np.ndarray, z0: np.ndarray, u: np.ndarray, T: float) -> np.ndarray:
    """z(T) of the linear system with u held, by the matrix exponential of the augmented
    system (z, 1)."""
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((N, N)), np.eye(N)], [-Mi @ K, -Mi @ D]])
    Aug = np.zeros((2 * N + 1, 2 * N + 1))
    Aug[:2 * N, :2 * N] = A
    Aug[N:2 * N, -1] = Mi @ u
    return (scipy.linalg.expm(Aug * T) @ np.append(z0, 1.0))[:2 * N]


z0 = np.array([0.1, -0.2, 0.05, 0.3, 0.0, -0.1])
u0 = np.array([1.0, -2.0, 0.5])
SOFT = np.diag([0.5, 1.0, 0.2])


def _err(step, Ts, D):
    return np.max(np.abs(np.asarray(step(z0, u0, 1.0)).ravel() - _exact(D, z0, u0, Ts)))


def test_rk4_is_fourth_order_and_the_loop_equals_the_unrolled_steps():
    dyn, _ = _system(SOFT)
    e = [_err(rk4_step(dyn, 0.2, s), 0.2, SOFT) for s in (8, 16)]
    assert e[0] / e[1] == pytest.approx(16, rel=0.15)
    looped = rk4_step(dyn, 0.2, 16)  # a loop of 4 turns of a 4-substep body
    assert not looped.is_a("SXFunction") and rk4_step(dyn, 0.2, 4).is_a("SXFunction")
    x = z0
    for _ in range(16):
        x = np.asarray(rk4_step(dyn, 0.2 / 16, 1)(x, u0, 1.0)).ravel()
    assert np.max(np.abs(np.asarray(looped(z0, u0, 1.0)).ravel() - x)) < 1e-15


def test_rosenbrock_is_second_order():
    _, mech = _system(SOFT)
    e = [_err(rosenbrock_step(mech, 0.2, s), 0.2, SOFT) for s in (16, 32, 64)]
    assert e[0] / e[1] == pytest.approx(4, rel=0.15) and e[1] / e[2] == pytest.approx(4, rel=0.15)


def test_rosenbrock_damps_a_friction_mode_of_any_rate():
    """Friction of 1e4 N m s/rad on unit-order inertia (rates ~1e4 1/s) with steps of
    10 ms (h x rate ~ 100): RK4 blows up; ROS2 (L-stable) follows the slow, friction-
    dominated motion, as the exact solution does."""
    stiff = np.diag([1e4, 2e4, 5e3])
    dyn, mech = _system(stiff)
    exact = _exact(stiff, z0, u0, 0.1)
    ros = np.asarray(rosenbrock_step(mech, 0.1, 10)(z0, u0, 1.0)).ravel()
    rk4 = np.asarray(rk4_step(dyn, 0.1, 10)(z0, u0, 1.0)).ravel()
    assert np.max(np.abs(ros - exact)) < 1e-4 * np.max(np.abs(z0))
    assert not np.max(np.abs(rk4)) < 1e3
    ref = np.asarray(cvodes_step(dyn, 0.1)(z0, u0, 1.0)).ravel()
    assert np.max(np.abs(ref - exact)) < 1e-8


def test_unroll_divides_the_substeps():
    assert [unroll(s) for s in (1, 2, 3, 4, 5, 8, 9, 1000)] == [1, 2, 3, 4, 1, 4, 3, 4]
    assert all(unroll(s) <= UNROLL for s in range(1, 200))


@pytest.mark.parametrize("integrator", ["rk4", "rosenbrock"])
def test_any_substeps_compile_in_bounded_size(integrator, tmp_path):
    """The generated C of a sample with 1000 substeps is no bigger than with 4 (a loop
    over a body, not 1000 copies)."""
    sc = load_scenario("paper_adaptive")
    model = load_model(sc.robot)
    size = {}
    for sub in (4, 1000):
        step = closed_loop_step(model, sc.with_overrides(substeps=sub), integrator)
        cg = ca.CodeGenerator(f"s{sub}.c")
        cg.add(step)
        cg.generate(str(tmp_path) + "/")
        size[sub] = (tmp_path / f"s{sub}.c").stat().st_size
    assert size[1000] < 1.5 * size[4], size
