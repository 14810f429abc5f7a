"""Slotine-Li adaptation of the dynamic parameters (issue 35), against independent
references: the issue's prototype (a Pinocchio plant) on the payload case, the laws'
properties (positive definite pseudo-inertias, no drift with the exact model, the Lyapunov
balance halving with Ts), the controller's torque rebuilt from Pinocchio, the analysis'
sampled poles against a run that diverges, and the scenario's refusals."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
import yaml

from forcectrl import load_model, load_scenario, simulate
from forcectrl.analysis import analyze
from forcectrl.closedloop import dynamics as D
from forcectrl.closedloop.controller import dynamics_controller
from forcectrl.closedloop.runs import run_structure
from forcectrl.closedloop.scenario import ScenarioError, shipped_scenario_path
from forcectrl.simulate import SimulationError
from modelgen.spec import load_spec, shipped_spec_path
from tests.pinocchio_ref import PinocchioArm

DYN = {"law": "logdet", "gamma": 1, "lambda": 50, "kd": 50}
#: the issue's prototype on the payload case (fixed model): in-plane RMS before and after
#: the contact (mm) and the force RMS error (N)
PROTOTYPE_FIXED = (1.0115, 0.9830, 10.6415)


@pytest.fixture(scope="module")
def payload_case(tmp_path_factory):
    """The issue's setup: the controller's model smart3 with masses and COM inertias x (1.3,
    0.7, 0.7), the plant smart3 with a 2 kg payload at the tool; returns the scenario file
    (without controller.dynamics)."""
    from modelgen.emit import generate
    from modelgen.robot import load_robot

    root = tmp_path_factory.mktemp("payload")
    doc = yaml.safe_load(shipped_spec_path("smart3").read_text())
    doc["name"] = "smart3_off"
    for j, s in zip(doc["joints"], (1.3, 0.7, 0.7), strict=True):
        j["mass"] *= s
        j["inertia"] = [x * s for x in j["inertia"]]
    (root / "smart3_off.yaml").write_text(yaml.safe_dump(doc))
    generate(load_robot(root / "smart3_off.yaml"), root / "smart3_off")
    sc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    sc["robot"] = str(root / "smart3_off")
    sc["plant"] = {"robot": "smart3", "payload": {"mass": 2.0}}
    path = root / "payload.yaml"
    path.write_text(yaml.safe_dump(sc))
    return path


def _run(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(path, **kw)


def _mm(r):
    m = r.metrics
    return 1e3 * m["in_plane_rms_before_contact"], 1e3 * m["in_plane_rms_after_contact"]


def _in_plane_rms(r):
    """The in-plane RMS errors recomputed from the trajectory (an independent check of the
    metric): before the first sample with |f| >= the threshold, and from it on."""
    n = np.array(r.scenario.environment.normal)
    e = np.linalg.norm((r.p_d - r.p) - np.outer((r.p_d - r.p) @ n, n), axis=1)
    k = np.flatnonzero(np.linalg.norm(r.f, axis=1) >= r.scenario.contact_threshold)[0]
    return 1e3 * np.sqrt(np.mean(e[:k] ** 2)), 1e3 * np.sqrt(np.mean(e[k:] ** 2))


def test_fixed_model_reproduces_the_prototype(payload_case):
    r = _run(payload_case)
    before, after = _mm(r)
    np.testing.assert_allclose(_in_plane_rms(r), (before, after), rtol=1e-12)
    np.testing.assert_allclose((before, after, r.metrics["force_rms_error"]),
                               PROTOTYPE_FIXED, rtol=2e-4)
    assert "dynamics" not in r.metrics and r.theta_dyn is None


def test_logdet_law_on_the_payload_case(payload_case):
    fixed = _run(payload_case)
    r = _run(payload_case, **{"controller.dynamics": DYN})
    before, after = _mm(r)
    assert before <= 0.10 and after <= 0.01, (before, after)
    f0, f1 = fixed.metrics["force_rms_error"], r.metrics["force_rms_error"]
    assert abs(f1 - f0) <= 0.01 * f0
    d = r.metrics["dynamics"]
    assert d["torque_prediction_error"] <= 0.05 < d["torque_prediction_error_initial"]
    # every link's pseudo-inertia positive definite at every sample, recomputed here
    th = r.theta_dyn.reshape(len(r.t), 3, 13)[:, :, :10]
    assert np.linalg.eigvalsh(D.pseudo_inertia(th)).min() > 0
    assert 0 < d["min_pseudo_inertia"] <= 1
    # the Lyapunov function: what the sampling adds is small at 1 kHz
    assert abs(d["lyapunov"]["balance_error"]) <= 0.01
    assert d["lyapunov"]["V_end"] < d["lyapunov"]["V0"]


def test_projection_and_gradient_laws_on_the_payload_case(payload_case):
    for law in ("projection", "gradient"):
        r = _run(payload_case, **{"controller.dynamics": {**DYN, "law": law}})
        before, after = _mm(r)
        assert before <= 0.12 and after <= 0.01, (law, before, after)
        assert r.metrics["dynamics"]["min_pseudo_inertia"] > 0


def test_lyapunov_balance_error_halves_with_Ts(payload_case):
    """The balance of V against int s^T K_D s is a sampling error: first order in Ts."""
    errs = [_run(payload_case, Ts=Ts, duration=3.0, **{"controller.dynamics": DYN}
                 ).metrics["dynamics"]["lyapunov"]["balance_error"] for Ts in (1e-3, 5e-4)]
    assert 0.4 <= errs[1] / errs[0] <= 0.6, errs


def test_exact_model_tracks_and_does_not_drift():
    r = _run(shipped_scenario_path("paper_adaptive"), **{"controller.dynamics": DYN})
    before, after = _mm(r)
    assert before <= 0.001 and after <= 0.001
    assert r.metrics["dynamics"]["parameter_drift"] <= 1e-5
    assert r.metrics["dynamics"]["torque_prediction_error"] <= 1e-5


def test_law_none_keeps_theta_and_a_run_without_the_section_is_todays(payload_case):
    r = _run(payload_case, **{"controller.dynamics": {**DYN, "law": "none"}})
    assert np.array_equal(r.theta_dyn, np.broadcast_to(r.theta_dyn[0], r.theta_dyn.shape))
    plain = load_scenario(payload_case)
    assert plain.dynamics is None
    with_section = load_scenario(payload_case, {"controller.dynamics": DYN})
    assert run_structure(load_model(plain.robot), plain) != run_structure(
        load_model(with_section.robot), with_section)


def test_gains_are_run_time_values(payload_case):
    """Overrides of the adaptation's gains compile nothing: one run structure."""
    base = load_scenario(payload_case, {"controller.dynamics": DYN})
    model = load_model(base.robot)
    keys = [run_structure(model, base.with_overrides(**{f"controller.dynamics.{k}": v}))
            for k, v in (("gamma", 3.0), ("lambda", 30), ("kd", 80), ("epsilon", 0.1))]
    assert all(k == run_structure(model, base) for k in keys)
    law = base.with_overrides(**{"controller.dynamics.law": "gradient"})
    assert run_structure(model, law) != run_structure(model, base)


# --- the laws' properties ---------------------------------------------------------------------

def test_dual_map_and_pseudo_inertia_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        theta, g = rng.normal(size=10), rng.normal(size=10)
        assert np.allclose(D.theta_from_pseudo(D.pseudo_inertia(theta)), theta)
        G = np.array(ca.evalf(D._dual_sx(ca.DM(g))))
        assert np.isclose(np.trace(G @ D.pseudo_inertia(theta)), g @ theta)


def test_logdet_metric_is_the_hessian_of_minus_log_det():
    A = np.random.default_rng(5).normal(size=(4, 4))
    theta = D.theta_from_pseudo(A @ A.T + np.eye(4))
    H = D.logdet_metric(theta)
    f = lambda t: -np.linalg.slogdet(D.pseudo_inertia(t))[1]  # noqa: E731
    h, E = 1e-4, np.eye(10)
    num = np.array([[(f(theta + h * (E[a] + E[b])) - f(theta + h * (E[a] - E[b]))
                      - f(theta - h * (E[a] - E[b])) + f(theta - h * (E[a] + E[b])))
                     / (4 * h * h) for b in range(10)] for a in range(10)])
    np.testing.assert_allclose(H, num, rtol=1e-5, atol=1e-5 * np.abs(H).max())


def test_logdet_step_positive_definite_at_any_step_and_first_order():
    t, g, h = ca.SX.sym("t", 10), ca.SX.sym("g", 10), ca.SX.sym("h")
    step = ca.Function("s", [t, g, h], [D._logdet_step(t, g, h)])
    rng = np.random.default_rng(1)
    for _ in range(50):
        A = rng.normal(size=(4, 4))
        L = A @ A.T + 0.01 * np.eye(4)
        theta, gv = D.theta_from_pseudo(L), rng.normal(size=10) * 10 ** rng.uniform(-3, 3)
        G = np.array(ca.evalf(D._dual_sx(ca.DM(gv))))
        for hv in (1e-6, 1e-2, 1.0, 1e3, 1e12):
            new = D.pseudo_inertia(theta + np.array(step(theta, gv, hv)).ravel())
            assert np.linalg.eigvalsh(new).min() > 0, hv
        # L' = -L G L to first order: h small against the step's own scale 1/|L G|
        h = 1e-9 / np.linalg.norm(L @ G)
        d = np.array(step(theta, gv, h)).ravel()
        np.testing.assert_allclose(D.pseudo_inertia(d) / h, -L @ G @ L, rtol=1e-6,
                                   atol=1e-6 * np.abs(L @ G @ L).max())


def test_projection_clips_eigenvalues_in_the_metric():
    """Jacobi's eigen-decomposition against numpy's, and the projection's floor."""
    M = ca.SX.sym("M", 4, 4)
    lam, V = D._jacobi(M)
    f = ca.Function("j", [M], [lam, V])
    rng = np.random.default_rng(2)
    for _ in range(20):
        A = rng.normal(size=(4, 4))
        S = A + A.T
        ev, vecs = (np.array(x) for x in f(S))
        np.testing.assert_allclose(np.sort(ev.ravel()), np.linalg.eigvalsh(S), atol=1e-10)
        np.testing.assert_allclose(vecs @ np.diag(ev.ravel()) @ vecs.T, S, atol=1e-10)
    t = ca.SX.sym("t", 10)
    L0 = np.diag([0.5, 0.4, 0.3, 2.0])
    C = np.linalg.cholesky(L0)
    proj = ca.Function("p", [t], [D._project(t, C, ca.SX(0.1))])
    bad = D.theta_from_pseudo(np.diag([0.5, -0.2, 0.3, 2.0]))
    out = D.pseudo_inertia(np.array(proj(bad)).ravel())
    Ci = np.linalg.inv(C)
    assert np.linalg.eigvalsh(Ci @ out @ Ci.T).min() >= 0.1 - 1e-9
    good = D.theta_from_pseudo(L0 * 1.5)
    np.testing.assert_allclose(np.array(proj(good)).ravel(), good, rtol=1e-12)


# --- the torque, rebuilt from Pinocchio --------------------------------------------------------

def _dyn(law="gradient", n=3, kd=None):
    K = np.diag(np.linspace(20.0, 30.0, n)) if kd is None else kd
    return D.DynamicsSettings(law, 2.0, 40.0, tuple(map(tuple, K)), None,
                              D.Adapt(tuple(range(n))))


def test_controller_torque_against_pinocchio():
    """u = B qdd_r + C qd_r + g + d - K_D s (the exact model, f = f_d = 0, xi = 0), with
    qd_r = J^-1 (pd_d + lambda (p_d - p)) and qdd_r its time derivative by central
    differences along the motion, every term from Pinocchio; and the gradient law's step
    -Ts gamma H0^-1 Y^T s."""
    model = load_model("smart3")
    arm = PinocchioArm(load_spec(shipped_spec_path("smart3")))
    pm, pdat, fid = arm.model, arm.data, arm.frame_id
    dyn = _dyn()
    theta0 = model.parameters.values
    step = dynamics_controller(model, "regulation", "none", dyn, theta0)
    rng = np.random.default_rng(4)
    q, qd = np.array([-0.15, 0.9, -0.65]), rng.uniform(-0.5, 0.5, 3)
    p_d, pd_d, pdd_d = np.array([0.8, -0.1, 0.8]), rng.uniform(-0.2, 0.2, 3), rng.uniform(
        -1, 1, 3)
    Ts = 1e-3
    prm = np.zeros(12)
    prm[[2, 3, 7]] = 180.0, 30.0, Ts  # lambda1, lambda2, Ts
    zero, x = np.zeros(3), np.zeros(11)
    u, _, th_next, s = (np.array(v).ravel() for v in step(
        q, qd, zero, p_d, pd_d, pdd_d, zero, zero, zero, np.eye(3), x, prm, q,
        theta0, dyn.vector()))

    def qd_r(t):
        qt = q + t * qd
        pin.forwardKinematics(pm, pdat, qt)
        pin.updateFramePlacements(pm, pdat)
        p = pdat.oMf[fid].translation
        J = pin.computeFrameJacobian(pm, pdat, qt, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        pc = p_d + t * pd_d + t * t / 2 * pdd_d
        return np.linalg.solve(J, pd_d + t * pdd_d + dyn.lam * (pc - p))

    h = 1e-5
    r, rdd = qd_r(0.0), (qd_r(h) - qd_r(-h)) / (2 * h)
    B = pin.crba(pm, pdat, q)
    B = np.triu(B) + np.triu(B, 1).T
    C = pin.computeCoriolisMatrix(pm, pdat, q, qd)
    g = pin.computeGeneralizedGravity(pm, pdat, q)
    d = model.friction(qd)
    K = np.asarray(dyn.K_D)
    ref = B @ rdd + C @ r + g + d - K @ (qd - r)
    np.testing.assert_allclose(s, qd - r, atol=1e-9)
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-6 * np.abs(ref).max())
    # the gradient law: theta+ - theta = -Ts gamma H0^-1 Y^T s, link by link
    Y = model.regressor_sl(q, qd, r, rdd)
    grad = Y.T @ (qd - r)
    want = theta0.copy()
    for i in range(3):
        b = 13 * i
        want[b:b + 10] -= Ts * dyn.gamma * np.linalg.solve(
            D.logdet_metric(theta0[b:b + 10]), grad[b:b + 10])
    np.testing.assert_allclose(th_next, want, rtol=0, atol=1e-9 * np.abs(theta0).max())


# --- the analysis against runs ----------------------------------------------------------------

def test_analysis_poles_and_a_run_that_diverges():
    sc = load_scenario("paper_adaptive", {"controller.dynamics": {**DYN, "kd": 2500},
                                          "duration": 1.0})
    rep = analyze(sc, with_kyp=False)
    lp = rep.loops[0]
    assert sorted(p.real for p in lp.poles) == pytest.approx([-2500, -50])
    assert "Slotine-Li" in lp.name and "Adapted dynamics" in rep.to_markdown()
    limit = rep.Ts_max
    assert 5e-4 < limit < 1e-3
    _run(sc.with_overrides(Ts=0.95 * limit))  # stable as sampled
    with pytest.raises(SimulationError, match="diverged"):
        _run(sc.with_overrides(Ts=1.05 * limit))


# --- what a scenario may say ------------------------------------------------------------------

@pytest.mark.parametrize("value, field, reason", [
    ({"lambda": 50}, "controller.dynamics.kd", "missing required field"),
    ({**DYN, "law": "textbook"}, "controller.dynamics.law", "must be one of"),
    ({**DYN, "kd": [[1, 2, 0], [2, 1, 0], [0, 0, 1]]}, "controller.dynamics.kd",
     "symmetric positive definite"),
    ({**DYN, "kd": [[1, 0], [0, 1]]}, "controller.dynamics.kd", "3 rows of 3 numbers"),
    ({**DYN, "adapt": {"links": [0, 2]}}, "controller.dynamics.adapt.links", "1 ... 3"),
    ({**DYN, "adapt": {"inertial": False}}, "controller.dynamics.adapt", "adapts nothing"),
    ({**DYN, "epsilon": 2}, "controller.dynamics.epsilon", "below 1"),
    ({**DYN, "composite": {"filter": 5}}, "controller.dynamics.composite.kappa",
     "missing required field"),
    ({**DYN, "gain": 1}, "controller.dynamics.gain", "unknown key"),
    ({**DYN, "gamma": "fast"}, "controller.dynamics.gamma", "expected a number"),
    ({**DYN, "kd": 1e300}, "controller.dynamics.kd", "beyond 1e+09"),
    ({**DYN, "lambda": -5}, "controller.dynamics.lambda", "must be > 0"),
    ({**DYN, "adapt": [1, 2]}, "controller.dynamics.adapt", "expected a mapping"),
    ({**DYN, "adapt": {"links": [True]}}, "controller.dynamics.adapt.links", "distinct link"),
    ({**DYN, "adapt": {"rotor": "yes"}}, "controller.dynamics.adapt.rotor", "true or false"),
    ("logdet", "controller.dynamics", "expected a mapping"),
])
def test_refusals(value, field, reason, tmp_path, capsys):
    from tests.helpers import assert_scenario_refused

    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    doc["controller"]["dynamics"] = value
    assert_scenario_refused(doc, field, reason, tmp_path, capsys)


def test_a_massless_link_is_refused_by_the_gradient_laws_naming_it():
    """The Puma's link 1 is massless: no metric for gradient and projection (refused, the
    link named); the log-det law adapts it within its rank."""
    for law in ("gradient", "projection"):
        with pytest.raises(ScenarioError, match=r"adapt: link 1's pseudo-inertia is singular"):
            load_scenario("puma560_adaptive", {"controller.dynamics": {**DYN, "law": law}})
    sc = load_scenario("puma560_adaptive", {"controller.dynamics": DYN})
    assert sc.dynamics.adapt.links == (0, 1, 2, 3, 4, 5)


@pytest.mark.slow
def test_logdet_keeps_a_singular_link_singular():
    r = _run("puma560_adaptive", duration=2.0, **{"plant.payload.mass": 1.0,
                                                  "controller.dynamics": DYN})
    L1 = D.pseudo_inertia(r.theta_dyn[:, :10])
    assert np.abs(L1[:, 3]).max() == 0  # link 1's mass and first moments stay 0
    assert r.metrics["dynamics"]["min_pseudo_inertia"] > 0


# --- the arms of 6 and 7 joints, with the full pose and the null space ----------------------

@pytest.mark.slow
@pytest.mark.parametrize("name, gamma", [("ur5_adaptive", 10.0), ("panda_adaptive", 1.0)])
def test_payload_case_converges_on_6_and_7_joints(name, gamma):
    r = _run(name, **{"plant.payload.mass": 2.0,
                      "controller.dynamics": {**DYN, "gamma": gamma}})
    fixed = _run(name, **{"plant.payload.mass": 2.0})
    n = np.array([0, 0, 1.0])

    def rms(res, a, b):
        e = (res.p_d - res.p) - np.outer((res.p_d - res.p) @ n, n)
        w = (res.t >= a) & (res.t < b)
        return np.sqrt(np.mean(np.sum(e[w] ** 2, axis=1)))

    assert rms(r, 9, 10) < 0.05 * rms(r, 0, 1)  # converges
    assert rms(r, 9, 10) < 0.05 * rms(fixed, 9, 10)
    assert r.metrics["dynamics"]["min_pseudo_inertia"] > 0
    nl = r.theta_dyn.shape[1] // 13
    th = r.theta_dyn.reshape(len(r.t), nl, 13)[:, :, :10]
    assert np.linalg.eigvalsh(D.pseudo_inertia(th)).min() > 0
    assert r.metrics["orientation_max_error"] < 0.02


# --- on a board -------------------------------------------------------------------------------

@pytest.mark.parametrize("real, law", [("double", "logdet"), ("float", "logdet"),
                                       ("float", "gradient"),
                                       pytest.param("double", "projection",
                                                    marks=pytest.mark.slow)])
def test_export_check_with_the_law_on(real, law, payload_case, tmp_path, capsys):
    """export-c --check on the payload case: the board's fc_step, theta_hat(0) set by
    fc_init from dyn_theta0, replays the simulated run within the bound of its precision
    (double 1e-9; float: an adapting law's 1e-2, see export.REPLAY_TOLERANCE_DYNAMICS_FLOAT)."""
    from forcectrl.cli.commands import main

    doc = yaml.safe_load(payload_case.read_text())
    doc["controller"]["dynamics"] = {**DYN, "law": law}
    sc = tmp_path / "sc.yaml"
    sc.write_text(yaml.safe_dump(doc))
    out = tmp_path / "fc"
    assert main(["export-c", str(sc), "--out", str(out), "--real", real, "--board", "none",
                 "--check"]) == 0
    text = capsys.readouterr().out
    assert "10000 samples of the simulated run through fc_step" in text
    worst = float(text.split(" of the largest torque")[0].rsplit(", ", 1)[1])
    assert worst <= (1e-9 if real == "double" else 5e-3), worst
    assert "#define FC_DYNAMICS 1" in (out / "fc_config.h").read_text()
    assert ".dyn_theta0 = {" in (out / "fc_scenario.h").read_text()


@pytest.mark.needs_arm
@pytest.mark.slow
def test_make_qemu_with_the_law_on(payload_case, tmp_path):
    import subprocess

    from forcectrl.export import export_c
    from tests.export.test_board_c_vs_python import _cross

    _cross()
    sc = load_scenario(payload_case, {"controller.dynamics": DYN, "duration": 3.0})
    out = export_c(sc, tmp_path / "fc", board="mps2-an386").out
    make = subprocess.run(["make", "-C", str(out), "qemu"], capture_output=True, text=True,
                          timeout=900)
    assert make.returncode == 0, make.stdout[-2000:] + make.stderr[-2000:]
    assert "within tolerance" in make.stdout


def test_cli_writes_the_dynamics_figure_and_metrics(payload_case, tmp_path, capsys):
    import json

    from forcectrl.cli.commands import main

    out = tmp_path / "run"
    assert main(["simulate", str(payload_case), "--out", str(out), "--quiet", "--set",
                 "duration=2", "--set", "controller.dynamics={law: logdet, lambda: 50, kd: 50}"]
                ) == 0
    text = capsys.readouterr().out
    assert "dynamics.torque_prediction_error" in text and "dynamics.png" in text
    m = json.loads((out / "metrics.json").read_text())
    assert m["dynamics"]["law"] == "logdet" and (out / "dynamics.png").stat().st_size > 10000
    arrays = np.load(out / "trajectory.npz")
    assert arrays["theta_dyn"].shape == (2000, 39) and arrays["s_dyn"].shape == (2000, 3)


@pytest.mark.parametrize("robot, orientation", [("panda", "full"), ("panda", "axis"),
                                                ("ur5", "full"), ("puma560", "axis")])
def test_reference_acceleration_is_the_rate_of_the_reference_velocity(robot, orientation):
    """qdd_r against central differences of qd_r along the motion q + t qd, p_c + t pd_c +
    t^2/2 pdd_c: exact for a square task and for a redundant one, whose null-space
    projector turns with q."""
    model = load_model(robot)
    f = D._reference_velocity(model, orientation)
    n = model.n
    rng = np.random.default_rng(6)
    q, qd = rng.uniform(-1, 1, n), rng.uniform(-0.5, 0.5, n)
    p_c, pd_c, pdd_c = model.fk(q) + 0.01, rng.uniform(-0.2, 0.2, 3), rng.uniform(-1, 1, 3)
    R_d = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R_d *= np.linalg.det(R_d)
    q_post = q + 0.1

    def qd_r(t):
        return np.array(f(q + t * qd, qd, p_c + t * pd_c + t * t / 2 * pdd_c, pd_c + t * pdd_c,
                          pdd_c, R_d, q_post, 7.0, 3.0)[0]).ravel()

    _, qdd_r, _ = (np.array(v).ravel() for v in f(q, qd, p_c, pd_c, pdd_c, R_d, q_post, 7.0,
                                                   3.0))
    h = 1e-5
    num = (qd_r(h) - qd_r(-h)) / (2 * h)
    np.testing.assert_allclose(qdd_r, num, rtol=0, atol=1e-6 * max(1.0, np.abs(num).max()))


def test_sweep_over_the_adaptation_gain(payload_case):
    """A sweep of controller.dynamics.gamma: one compiled structure, each row the single
    run's numbers, the dynamics metrics as columns."""
    from forcectrl.sweeps import sweep

    base = load_scenario(payload_case, {"controller.dynamics": DYN, "duration": 3.5})
    df = sweep(base, {"controller.dynamics.gamma": [0.5, 2.0]}, progress=False)
    assert list(df.status) == ["ok", "ok"]
    one = _run(base.with_overrides(**{"controller.dynamics.gamma": 2.0}))
    # a sweep's runs go in lanes (glibc's vector libm): the single run's to 1e-12
    assert df["dynamics.torque_prediction_error"][1] == pytest.approx(
        one.metrics["dynamics"]["torque_prediction_error"], rel=1e-12)
    assert df["in_plane_rms_after_contact"][1] == pytest.approx(
        one.metrics["in_plane_rms_after_contact"], rel=1e-12)
    assert (df["dynamics.torque_prediction_error"] < 0.1).all()  # from 0.34 at the start
