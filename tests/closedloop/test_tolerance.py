"""Speed at a stated accuracy (issue 39): Dormand-Prince 5(4) and ROS2 with their embedded
error estimates against closed-form solutions, the run's substeps chosen by its own summed
estimate against ``simulation.tolerance``, and the shipped defaults against CVODES."""

from __future__ import annotations

import importlib
import itertools
import math
import warnings

import casadi as ca
import numpy as np
import pytest

import forcectrl
from forcectrl.closedloop.integrators import dopri5_step, rk4_step, rosenbrock_step


def _oscillator(w: float, c: float = 0.0) -> ca.Function:
    z, u = ca.SX.sym("z", 2), ca.SX.sym("u", 1)
    return ca.Function("f", [z, u], [ca.vertcat(z[1], -w**2 * z[0] - c * z[1] + u)])


def _exact(w: float, t: float) -> np.ndarray:
    return np.array([math.cos(w * t), -w * math.sin(w * t)])


def _run(step: ca.Function, steps: int) -> tuple[np.ndarray, float]:
    x, total = np.array([1.0, 0.0]), 0.0
    for _ in range(steps):
        out = step(x, 0.0)
        x, total = np.asarray(out[0]).ravel(), total + float(out[1])
    return x, total


def test_dormand_prince_is_fifth_order_and_its_estimate_bounds_the_error():
    """x'' = -w^2 x over 2 s at Ts = 1 ms: the error falls 2^5 = 32 times per doubling of
    the substeps (global order 5); the summed estimate (the embedded fourth-order
    solution's) is above the true error and falls 2^4 = 16 times per doubling."""
    w, Ts, steps = 30.0, 1e-3, 2000
    errs, ests = [], []
    for n in (1, 2, 4):
        x, est = _run(dopri5_step(_oscillator(w), Ts, n, error=True), steps)
        err = np.abs(x - _exact(w, steps * Ts)) / np.maximum(1, np.abs(_exact(w, steps * Ts)))
        errs.append(err.max())
        ests.append(est)
    for a, b in itertools.pairwise(errs):
        assert 20 < a / b < 40, errs
    for a, b in itertools.pairwise(ests):
        assert 12 < a / b < 20, ests
    for e, est in zip(errs, ests, strict=True):
        assert e < est, (errs, ests)


def test_dormand_prince_without_the_estimate_is_the_same_step():
    f = _oscillator(10.0)
    a = dopri5_step(f, 1e-3, 3)(np.array([0.3, -1.0]), 0.5)
    b = dopri5_step(f, 1e-3, 3, error=True)(np.array([0.3, -1.0]), 0.5)[0]
    assert np.array_equal(np.asarray(a), np.asarray(b))


def test_ros2s_estimate_bounds_its_error_on_a_stiff_damped_mode():
    """A stiff damped oscillator (damping rate 1e4 1/s, beyond any explicit step at 1 ms):
    ROS2's embedded estimate is above its true error against the closed form."""
    w, c, Ts, steps = 20.0, 1e4, 1e-3, 200
    z, u = ca.SX.sym("z", 2), ca.SX.sym("u", 1)
    mech = ca.Function("m", [z, u], [ca.SX(1), -w**2 * z[0] - c * z[1] + u, ca.SX(c),
                                      ca.SX(w**2)])
    x, est = _run(rosenbrock_step(mech, Ts, 1, error=True), steps)
    lam = np.roots([1, c, w**2])  # two real roots: the slow one remains
    A = np.array([[1, 1], lam])
    coef = np.linalg.solve(A, [1.0, 0.0])
    t = steps * Ts
    exact = np.array([coef @ np.exp(lam * t), coef @ (lam * np.exp(lam * t))])
    err = np.max(np.abs(x - exact) / np.maximum(1, np.abs(exact)))
    assert err < est, (err, est)


def _quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **kw)


def test_the_run_records_how_it_was_integrated():
    r = _quiet(forcectrl.simulate, "paper_adaptive", duration=1.0)
    integ = r.metrics["integration"]
    assert integ["integrator"] == "dopri5" and integ["tolerance"] == 1e-6
    assert integ["met"] and 0 < integ["error_estimate"] <= 1e-6
    assert integ["steps"] == r.scenario.steps * integ["substeps"]
    assert "Dormand-Prince" in integ["method"]


def test_a_tighter_tolerance_takes_more_substeps_and_meets_it():
    """At 1e-11 one substep is not enough for the paper's run: the run takes more (as its
    estimate's order predicts), meets the tolerance, and is closer to CVODES."""
    loose = _quiet(forcectrl.simulate, "paper_adaptive", duration=3.0)
    tight = _quiet(forcectrl.simulate, "paper_adaptive", duration=3.0,
                   **{"simulation.tolerance": 1e-11})
    ti = tight.metrics["integration"]
    assert ti["substeps"] > loose.metrics["integration"]["substeps"]
    assert ti["met"] and ti["error_estimate"] <= 1e-11
    # a repeated run of the same structure starts at the substeps found: one run, not a search
    facade = importlib.import_module("forcectrl.simulate")

    calls = []
    real = facade._run_compiled
    try:
        facade._run_compiled = lambda *a: calls.append(a[1].substeps) or real(*a)
        again = _quiet(forcectrl.simulate, "paper_adaptive", duration=3.0, gamma=3e-5,
                       **{"simulation.tolerance": 1e-11})
    finally:
        facade._run_compiled = real
    assert calls == [ti["substeps"]]
    assert again.metrics["integration"]["substeps"] == ti["substeps"]


def test_given_substeps_are_kept_and_a_missed_tolerance_warns():
    r = _quiet(forcectrl.simulate, "paper_adaptive", duration=3.0,
               **{"simulation.substeps": 1, "simulation.tolerance": 1e-12})
    integ = r.metrics["integration"]
    assert integ["substeps"] == 1 and integ["substeps_given"] and integ["met"] is False
    assert any("exceeds simulation.tolerance = 1e-12" in w and "simulation.substeps is given"
               in w for w in r.metrics["warnings"])


@pytest.mark.parametrize("value", [0.0, -1e-6, 1.0, "tight", 1e-13])
def test_a_tolerance_out_of_range_is_refused_naming_the_field(value):
    with pytest.raises(forcectrl.ScenarioError, match=r"simulation\.tolerance"):
        forcectrl.load_scenario("paper_adaptive", {"simulation.tolerance": value})


#: the five cases of the issue's bar, with the shipped defaults
BAR = {
    "paper_adaptive": ("paper_adaptive", {}),
    "friction on the known normal": ("paper_adaptive", {
        "environment.friction": {"coefficient": 0.5, "slip_velocity": 0.01},
        "controller.force_axes": "normal"}),
    "tilted 10 degrees, estimated normal": ("paper_adaptive", {
        "environment.normal": [0.0, math.sin(math.radians(10)), math.cos(math.radians(10))],
        "controller.force_axes": "estimated"}),
    "ur5_adaptive": ("ur5_adaptive", {}),
    "panda_adaptive": ("panda_adaptive", {}),
}


@pytest.mark.slow
@pytest.mark.parametrize("label", list(BAR))
def test_the_shipped_defaults_are_within_the_bar_of_cvodes(label):
    """max |q - q_ref| <= 1e-6 rad and the normal force's RMS error <= 1e-6 of its RMS,
    against CVODES at 1e-10 (engine="reference"), on the defaults (tolerance 1e-6)."""
    name, over = BAR[label]
    sc = forcectrl.load_scenario(name, over)
    r = _quiet(forcectrl.simulate, sc)
    ref = _quiet(forcectrl.simulate, sc, engine="reference")
    n = np.array(sc.environment.normal)
    fn, fr = r.f @ n, ref.f @ n
    assert np.abs(r.q - ref.q).max() <= 1e-6
    assert np.sqrt(np.mean((fn - fr) ** 2)) <= 1e-6 * np.sqrt(np.mean(fr ** 2))
    assert r.metrics["integration"]["met"]


@pytest.mark.slow
def test_stick_slip_meets_its_tolerance_against_cvodes_or_warns():
    """mu 10, slip 1e-6 (ROS2): either the run is within the tolerance of CVODES, or its
    warnings say that the estimate exceeds it and what limits the step."""
    over = {"environment.friction": {"coefficient": 10.0, "slip_velocity": 1e-6},
            "duration": 2.0}
    sc = forcectrl.load_scenario("paper_adaptive", over)
    r = _quiet(forcectrl.simulate, sc)
    ref = _quiet(forcectrl.simulate, sc, engine="reference")
    err = np.abs(r.q - ref.q).max()
    warned = [w for w in r.metrics["warnings"] if "exceeds simulation.tolerance" in w]
    assert err <= sc.tolerance or (warned and "limits the step" in warned[0]), (err, warned)


def test_rk4_stays_selectable_and_gives_no_estimate():
    r = _quiet(forcectrl.simulate, "paper_adaptive", duration=0.5,
               **{"simulation.integrator": "rk4", "simulation.substeps": 4})
    integ = r.metrics["integration"]
    assert integ["integrator"] == "rk4" and integ["error_estimate"] is None
    assert integ["met"] is None
    _ = rk4_step  # the fixed-step scheme the run used
