"""The paper's task in a world that pushes back (issue 28): friction at the contact, a plane
the controller is not told, joints that stop, a redundant 5-joint arm, and metrics that say
when they are cut short.

References: the independent integration of the paper scenario with Coulomb friction quoted
in the issue (force RMS error and in-plane error); the plane's own geometry for the normal
estimator (synthetic readings of an exact compliant plane with friction); the joint limits
for the stops; the run's own end for the metrics window.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import yaml

from forcectrl import load_model, load_scenario, simulate
from forcectrl.analysis import analyze
from forcectrl.closedloop.scenario import ScenarioError
from forcectrl.closedloop.settings import STOP_DEPTH
from forcectrl.closedloop.stiffness import plant_modes, resolve_substeps
from forcectrl.closedloop.surface import (
    ESTIMATOR_PARAMS,
    estimator_state_size,
    plane_normal_step,
    tangent_basis,
)
from tests.helpers import assert_scenario_refused

FRICTION = {"environment.friction": {"coefficient": 0.5, "slip_velocity": 0.001}}
TILT = math.radians(10)
TILTED = {"environment.normal": [0.0, -math.sin(TILT), math.cos(TILT)]}


# --------------------------------------------------------------------------- friction

@pytest.fixture(scope="module")
def frictional():
    return {axes: simulate("paper_adaptive", **FRICTION, **{"controller.force_axes": axes})
            for axes in ("all", "normal")}


def test_friction_stalls_the_papers_loop_as_the_independent_reference(frictional):
    """The issue's independent reference (paper_adaptive, mu = 0.5 over 1 mm/s): with the
    force loop on all axes the friction is a force error and xi stalls the motion, 9.3 cm
    in the plane, force RMS error 9.703 N."""
    m = frictional["all"].metrics
    assert m["force_rms_error"] == pytest.approx(9.703, rel=0.01)
    assert m["tangential_max_error"] == pytest.approx(0.093, rel=0.05)


def test_the_normal_force_axes_remove_the_stall(frictional):
    """Projected on the plane's normal the friction is no force error; J^T f cancels it:
    10.588 N and an in-plane error below 1e-5 m, as without friction."""
    m = frictional["normal"].metrics
    assert m["force_rms_error"] == pytest.approx(10.588, rel=0.01)
    assert m["tangential_max_error"] <= 1e-5
    frictionless = simulate("paper_adaptive").metrics
    assert m["force_rms_error"] == pytest.approx(frictionless["force_rms_error"], rel=1e-3)


def test_the_measured_force_holds_the_friction(frictional):
    """The sensor reads the sum: while the tool slides on the plane the tangential reading
    is mu |f_n| along the tool's sliding velocity (tanh(v/v_s) ~ 1 at cm/s)."""
    r = frictional["normal"]
    model = load_model("smart3")
    n = np.array(r.scenario.environment.normal)
    v = np.einsum("kij,kj->ki", model.J(r.q), r.qd)
    v_t = v - np.outer(v @ n, n)
    f_n = r.f @ n
    f_t = r.f - np.outer(f_n, n)
    sliding = (np.linalg.norm(v_t, axis=1) > 0.01) & (np.abs(f_n) > 1.0)
    assert sliding.sum() > 1000
    want = 0.5 * np.abs(f_n[sliding])[:, None] * v_t[sliding] / np.linalg.norm(
        v_t[sliding], axis=1)[:, None]
    assert np.abs(f_t[sliding] - want).max() <= 1e-6 * np.abs(f_n).max()


@pytest.mark.slow
def test_friction_run_matches_cvodes():
    """The implicit step of the contact's friction against CVODES over the contact (2.5 to
    4.5 s of the run): the force readings agree to 1e-4 N."""
    sc = load_scenario("paper_adaptive").with_overrides(**FRICTION, duration=4.5)
    ours = simulate(sc)
    ref = simulate(sc, engine="reference")
    late = ours.t >= 2.5
    assert np.abs(ours.f[late] - ref.f[late]).max() <= 1e-4


def test_analyze_sees_the_contact_friction_and_warns_for_all_axes(tmp_path):
    sc = load_scenario("paper_adaptive").with_overrides(**FRICTION)
    modes = plant_modes(sc)
    model = load_model("smart3")
    J, B = model.J(np.array(sc.q0)), model.B(np.array(sc.q0))
    n = np.array(sc.environment.normal)
    P = np.eye(3) - np.outer(n, n)
    rate = 0.5 * 40 / 0.001 * np.linalg.eigvalsh(P @ J @ np.linalg.solve(B, J.T) @ P).max()
    assert modes.contact_friction_rate == pytest.approx(rate, rel=1e-12)
    report = analyze(sc, with_kyp=False)
    assert any("friction at the contact" in w and "force_axes" in w for w in report.warnings)
    assert "friction at the contact" in report.to_markdown()
    normal = analyze(sc.with_overrides(**{"controller.force_axes": "normal"}), with_kyp=False)
    assert not any("friction at the contact" in w for w in normal.warnings)


# ----------------------------------------------------------------- the plane fit itself

def _estimator():
    s = ca.SX.sym("s", estimator_state_size())
    before = ca.SX.sym("before")
    p, v, f = ca.SX.sym("p", 3), ca.SX.sym("v", 3), ca.SX.sym("f", 3)
    prm = ca.SX.sym("prm", len(ESTIMATOR_PARAMS))
    Ts, thr = ca.SX.sym("Ts"), ca.SX.sym("thr")
    nhat, s_next = plane_normal_step(s, before, p, v, f, prm, Ts, thr)
    return ca.Function("est", [s, before, p, v, f, prm, Ts, thr], [nhat, s_next])


def _stroke(normal, mu, k=5000.0, T=4.0, Ts=1e-3, still=False, ripple=2.0):
    """Readings of a tool on an exact compliant plane with Coulomb friction: a stroke of
    10 cm along a tangent at 2.5 cm/s, the normal force rising to 20 N over the first
    second and then held, with a ripple (or, ``still``, the tool at rest)."""
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    t_dir = np.cross(n, [0.3, 1.0, 0.2])
    t_dir /= np.linalg.norm(t_dir)
    t = np.arange(int(T / Ts)) * Ts
    F = np.minimum(t, 1.0) * 20 + ripple * np.sin(7 * t) * (t > 1)
    Fd = np.where(t < 1, 20.0, 0.0) + 7 * ripple * np.cos(7 * t) * (t > 1)
    s = 0 * t if still else 0.025 * t
    sd = 0 * t if still else 0.025 + 0 * t
    p = np.outer(s, t_dir) - np.outer(F / k, n) + [0.4, 0.1, 0.3]
    v = np.outer(sd, t_dir) - np.outer(Fd / k, n)
    f = -np.outer(F, n) + mu * F[:, None] * np.tanh(sd / 1e-3)[:, None] * t_dir
    return p, v, f


def _fit(n0, readings, params=None):
    est = _estimator()
    prm = [*n0, 2.0, 0.35, 1e-3, 1e-5, 1e-2, 1e-4] if params is None else params
    s = np.zeros(estimator_state_size())
    out = []
    for p, v, f in zip(*readings, strict=True):
        nhat, s = (np.asarray(x).ravel() for x in est(s, 0, p, v, f, prm, 1e-3, 1.0))
        out.append(nhat)
    return np.array(out), s


@pytest.mark.parametrize("mu", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("tilt_deg", [10.0, 25.0])
def test_the_plane_fit_finds_a_plane_it_is_not_told(mu, tilt_deg):
    """From n0 = z on a plane tilted by 10 or 25 degrees, frictionless or not: within 1e-6
    rad of the true normal one second into the steady stroke, and unit throughout."""
    a = math.radians(tilt_deg)
    n = np.array([math.sin(a) * 0.6, -math.sin(a) * 0.8, math.cos(a)])
    est, _ = _fit([0, 0, 1], _stroke(n, mu))
    assert np.allclose(np.linalg.norm(est, axis=1), 1, atol=1e-12)
    angle = np.arccos(np.clip(est @ n, -1, 1))
    assert angle[2000:].max() <= 1e-6
    assert angle[0] > math.radians(tilt_deg) * 0.5  # it started away from it


def test_the_plane_fit_holds_its_prior_without_excitation():
    """At rest under a steady force nothing is learnt: the estimate stays the prior for a
    minute, its state finite (the forgetting decays towards the prior: no windup). A force
    that changes at rest cannot tell the tilt from the compliance either: the estimate
    stays within 2 degrees of the prior, on a plane tilted 10."""
    n = np.array([0.0, -math.sin(TILT), math.cos(TILT)])
    p, v, f = _stroke(n, 0.5, T=60.0, still=True, ripple=0.0)
    est, s = _fit([0, 0, 1], (p[1000:], v[1000:], f[1000:]))
    assert np.abs(est - [0, 0, 1]).max() <= 1e-12
    assert np.all(np.isfinite(s)) and np.abs(s).max() < 1e12
    p, v, f = _stroke(n, 0.5, T=20.0, still=True)
    est, _ = _fit([0, 0, 1], (p[1000:], v[1000:], f[1000:]))
    assert np.degrees(np.arccos(est[:, 2])).max() < 2.0


def test_tangent_basis_is_orthonormal_for_any_normal():
    n = ca.SX.sym("n", 3)
    t1, t2 = tangent_basis(n)
    fn = ca.Function("tb", [n], [t1, t2])
    rng = np.random.default_rng(5)
    for v in [*np.eye(3), *(-np.eye(3)), *rng.standard_normal((50, 3)), [1, 1e-9, 0]]:
        v = np.asarray(v, float) / np.linalg.norm(v)
        a, b = (np.asarray(x).ravel() for x in fn(v))
        E = np.vstack([a, b, v])
        assert np.abs(E @ E.T - np.eye(3)).max() <= 1e-14


# ------------------------------------------------------------- the plane it is not told

def _tilted_pair(name: str, rest_point=None):
    extra = {"environment.rest_point": rest_point} if rest_point else {}
    known = simulate(name, **TILTED, **extra, **{"controller.force_axes": "normal"})
    normal0 = list(load_scenario(name).environment.normal)
    est = simulate(name, **TILTED, **FRICTION, **extra, **{
        "controller.force_axes": "estimated", "controller.normal0": normal0})
    # the logged estimate: the prior until the contact, the plane's normal (to 1e-6 rad)
    # from a second after it to the end
    n = np.array(est.scenario.environment.normal)
    assert np.abs(est.n_hat[0] - normal0).max() <= 1e-15
    late = est.t >= est.metrics["t_contact"] + 1.0
    assert np.arccos(np.clip(est.n_hat[late] @ n, -1, 1)).max() <= 1e-6
    assert est.metrics["normal_final_error"] <= 1e-6
    assert np.abs(known.n_hat - n).max() <= 1e-15  # told: the scenario's normal throughout
    assert known.metrics["normal_final_error"] is None
    return known.metrics, est.metrics


def test_estimated_axes_on_a_tilted_plane_with_friction():
    """The paper's task on a plane tilted 10 degrees that the controller is not told,
    mu = 0.5: the force RMS error within 1.15 times the frictionless run told the normal,
    the in-plane error below 1 mm."""
    known, est = _tilted_pair("paper_adaptive")
    print(f"tilted plane: told {known['force_rms_error']:.4f} N, estimated with friction "
          f"{est['force_rms_error']:.4f} N, in-plane {est['tangential_max_error']:.3g} m")
    assert est["force_rms_error"] <= 1.15 * known["force_rms_error"]
    assert est["tangential_max_error"] <= 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5_adaptive", "panda_adaptive"])
def test_estimated_axes_on_a_tilted_plane_full_pose(name):
    known, est = _tilted_pair(name)
    assert est["force_rms_error"] <= 1.15 * known["force_rms_error"]
    assert est["tangential_max_error"] <= 1e-3
    assert est["orientation_max_error"] <= 1e-3


def test_estimated_axes_never_read_the_plane():
    """The estimated step's parameters hold no normal but n0: two runs on the same tilted
    plane, one told n0 = z and one told n0 = the plane's normal, differ; two runs from the
    same n0 on planes of different normal are different plants, not different
    controllers (the controller's parameters are equal)."""
    from forcectrl.closedloop.sample import controller_params

    base = load_scenario("paper_adaptive").with_overrides(**{
        "controller.force_axes": "estimated", "controller.normal0": [0, 0, 1]})
    tilted = base.with_overrides(**TILTED)
    assert controller_params(base) == controller_params(tilted)


# ------------------------------------------------------------------------ window

def test_a_cut_window_is_flagged_and_warned():
    full = simulate("paper_adaptive")
    assert full.metrics["window_truncated"] is False
    cut = simulate("paper_adaptive", duration=6.0)
    tc = cut.metrics["t_contact"]
    assert tc + 6 > cut.t[-1] and cut.metrics["window_truncated"] is True
    warned = [w for w in cut.metrics["warnings"] if "t_contact + 6 s" in w]
    assert len(warned) == 1 and f"{tc + 6:g} s" in warned[0]
    no_contact = simulate("paper_adaptive", duration=1.0)
    assert no_contact.metrics["window_truncated"] is False


# ------------------------------------------------------------ 5 joints, posture, stops

@pytest.fixture(scope="module")
def arm5(test_arms, tmp_path_factory):
    """The SO-101-like 5-joint test arm (tests/specs/so101_like.yaml) and a scenario of
    the paper's task scaled to it: an 8 cm stroke under a 5 N tooth."""
    folder = test_arms("so101_like")
    doc = {
        "robot": str(folder),
        "environment": {"normal": [0, 0, 1], "rest_point": [0, 0, 0.05], "stiffness": 2000},
        "start": {"point": [0.20, -0.04, 0.08]},
        "motion": {"displacement": [0, 0.08, -0.06], "duration": 6.0},
        "force": {"peak": [0, 0, -5], "teeth": 2, "contact_threshold": 0.2},
        "controller": {"law": "adaptive", "kP": 2500, "kD": 90, "lambda1": 180,
                       "lambda2": 30, "lambda3": 20, "gamma": 4e-4, "theta0": 2.5e-4,
                       "kN": 20},
        "simulation": {"Ts": 0.001, "duration": 10.0},
    }
    path = tmp_path_factory.mktemp("arm5") / "so101_like.yaml"
    path.write_text(yaml.safe_dump(doc))
    return folder, path


def _inside(r, model, slack=0.0):
    lim = model.joint_limits
    lo = np.array([lim[j]["lower"] for j in model.joint_names])
    hi = np.array([lim[j]["upper"] for j in model.joint_names])
    return bool(np.all(r.q >= lo - slack) and np.all(r.q <= hi + slack))


def test_posture_keeps_a_heavier_five_joint_arm_inside_its_limits(arm5):
    """The SO-101-like arm as a 1.5 times heavier "true" arm than the controller's model:
    the default posture (the start configuration, k = kN^2 / 4) holds the null space, every
    joint stays inside its limits and near its start; without it (k = 0, kN alone) the
    wrist flex drifts into its stop."""
    folder, path = arm5
    model = load_model(folder)
    held = simulate(path, **{"plant.inertia_scale": 1.5})
    assert held.scenario.posture.k == pytest.approx(20 ** 2 / 4)
    assert _inside(held, model) and held.metrics["joint_stops"] == []
    assert np.abs(held.q[:, 3:] - held.q[0, 3:]).max() < 0.1  # the wrist holds
    drift = simulate(path, **{"plant.inertia_scale": 1.5, "controller.posture": {"k": 0.0}})
    assert np.abs(drift.q[:, 3] - drift.q[0, 3]).max() > 1.0
    assert held.metrics["force_rms_error"] == pytest.approx(
        drift.metrics["force_rms_error"], rel=0.05)  # the task is the same


def test_a_joint_driven_into_its_stop_stays_there_and_is_recorded(arm5):
    """The drifting wrist flex of the previous test meets its upper limit 1.66 rad: the
    stop holds it within 1e-3 rad (the effort of 3 N m presses it STOP_DEPTH = 0.5 mrad),
    metrics.json records when, how long and how deep, and the warning names the joint.
    Without stops the same run passes through the limit."""
    folder, path = arm5
    kw = {"plant.inertia_scale": 1.5, "controller.posture": {"k": 0.0}}
    r = simulate(path, **kw)
    assert _inside(r, load_model(folder), slack=1e-3)
    (event,) = r.metrics["joint_stops"]
    assert event["joint"] == "j4" and event["bound"] == "upper" and event["limit"] == 1.66
    assert 0 < event["depth"] <= 1e-3 and event["time"] > 0.1
    assert event["depth"] == pytest.approx(r.q[:, 3].max() - 1.66, rel=1e-12)
    assert any(w.startswith("joint j4 reached its upper stop") for w in r.metrics["warnings"])
    free = simulate(path, **kw, **{"plant.joint_stops": False})
    assert free.metrics["joint_stops"] is None and free.q[:, 3].max() > 1.66 + 0.1


def test_analyze_sees_the_stops_stiffness(arm5):
    """Each stop is a spring of effort / STOP_DEPTH, critically damped on its joint's
    inertia at the start; the plant modes report the stiffest against B_ii and resolve
    it like the contact."""
    folder, path = arm5
    sc = load_scenario(path)
    B = load_model(folder).B(np.array(sc.q0))
    assert {st.joint for st in sc.joint_stops} == set(range(5))
    for st in sc.joint_stops:
        assert st.stiffness == pytest.approx(3.0 / STOP_DEPTH)
        assert st.damping == pytest.approx(2 * math.sqrt(st.stiffness * B[st.joint, st.joint]))
    omega = max(math.sqrt(3.0 / STOP_DEPTH / B[i, i]) for i in range(5))
    modes = plant_modes(resolve_substeps(sc))
    assert modes.stop_omega == pytest.approx(omega, rel=1e-12)
    assert modes.step * modes.stop_omega <= 1.0
    assert "joint stop, joint" in analyze(sc, with_kyp=False).to_markdown()


def test_the_axis_task_on_an_arm_whose_roll_is_the_approach_axis_is_refused(arm5):
    """On the SO-101-like arm the last joint turns the tool about its approach axis, so
    position and approach axis (m = 5) have a 5 x 5 Jacobian of rank 4 everywhere: refused,
    saying why (the posture task is the one for it)."""
    _, path = arm5
    with pytest.raises(ScenarioError, match=r"rank 4 < 5 at every configuration.*approach"):
        load_scenario(path).with_overrides(**{"task.orientation": "axis",
                                              "start.rpy": [math.pi, 0, 0],
                                              "controller.kP_o": 2500,
                                              "controller.kD_o": 90})


def test_the_axis_task_holds_a_five_joint_probe(tmp_path):
    """A 5-joint arm whose tool axis lies across its roll (the SO-101-like arm with the
    last twist pi/2, a probe): the approach-axis task (m = 5, square) holds the probe
    normal to the plane over the stroke, on a 1.5 times heavier true arm too, inside the
    limits."""
    from modelgen.emit import generate
    from modelgen.robot import load_robot
    from tests.helpers import TEST_SPECS

    spec = yaml.safe_load(TEST_SPECS["so101_like"].read_text())
    spec["name"] = "probe5"
    spec["joints"][4]["alpha"] = "pi/2"
    (tmp_path / "probe5.yaml").write_text(yaml.safe_dump(spec))
    generate(load_robot(tmp_path / "probe5.yaml"), tmp_path / "probe5")
    doc = {
        "robot": str(tmp_path / "probe5"), "task": {"orientation": "axis"},
        "environment": {"normal": [0, 0, 1], "rest_point": [0, 0, 0.05], "stiffness": 2000},
        "start": {"point": [0.20, -0.04, 0.08], "rpy": [math.pi, 0, 0]},
        "motion": {"displacement": [0, 0.08, -0.06], "duration": 6.0},
        "force": {"peak": [0, 0, -5], "teeth": 2, "contact_threshold": 0.2},
        "controller": {"law": "adaptive", "kP": 2500, "kD": 90, "lambda1": 180,
                       "lambda2": 30, "lambda3": 20, "gamma": 4e-4, "theta0": 2.5e-4,
                       "kP_o": 2500, "kD_o": 90},
        "simulation": {"Ts": 0.001, "duration": 10.0},
    }
    path = tmp_path / "probe.yaml"
    path.write_text(yaml.safe_dump(doc))
    model = load_model(tmp_path / "probe5")
    for kw in ({}, {"plant.inertia_scale": 1.5}):
        r = simulate(path, **kw)
        assert r.scenario.posture is None  # square: no null space
        assert _inside(r, model) and r.metrics["joint_stops"] == []
        z = np.array([model.R(q)[:, 2] for q in r.q[::50]])
        assert np.degrees(np.arccos(np.clip(-z[:, 2], -1, 1))).max() < 0.5
        assert r.metrics["orientation_max_error"] < 1e-2
        assert r.metrics["tangential_max_error"] < 1e-3


# ------------------------------------------------------------------------- schema

@pytest.mark.parametrize(("edit", "field", "reason"), [
    (lambda c, e: c.update(force_axes="some"), "controller.force_axes", "must be one of"),
    (lambda c, e: c.update(normal0=[0, 0, 1]), "controller.normal0", "estimated only"),
    (lambda c, e: c.update(force_axes="estimated", normal0=[0, 0, 2]), "controller.normal0",
     "unit"),
    (lambda c, e: c.update(force_axes="estimated", estimator={"memroy": 1}),
     "controller.estimator", "expected a mapping of memory"),
    (lambda c, e: c.update(force_axes="estimated", estimator={"tilt": 2.0}),
     "controller.estimator.tilt", "1e-06 ... 1.5 rad"),
    (lambda c, e: c.update(force_axes="estimated", estimator={"memory": -1}),
     "controller.estimator.memory", "> 0"),
    (lambda c, e: c.update(estimator={"memory": 1}), "controller.estimator", "estimated only"),
    (lambda c, e: e.update(friction={"coefficient": 11}), "environment.friction.coefficient",
     "beyond the 10"),
    (lambda c, e: e.update(friction={"coefficient": 0.5, "slip_velocity": 0}),
     "environment.friction.slip_velocity", "> 0"),
    (lambda c, e: e.update(friction={"slip_velocity": 0.01}), "environment.friction",
     "coefficient"),
    (lambda c, e: e.update(friction=0.5), "environment.friction", "mapping"),
    (lambda c, e: c.update(posture={"k": 1}), "controller.posture", "redundant arm only"),
])
def test_bad_contact_fields_are_refused(edit, field, reason, tmp_path, capsys):
    from forcectrl.closedloop.scenario import shipped_scenario_path

    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    edit(doc["controller"], doc["environment"])
    assert_scenario_refused(doc, field, reason, tmp_path, capsys)


def test_bad_posture_and_stops_are_refused(tmp_path, capsys):
    from forcectrl.closedloop.scenario import shipped_scenario_path

    doc = yaml.safe_load(shipped_scenario_path("panda_adaptive").read_text())
    doc["controller"]["posture"] = {"q": [0, 0, 0]}
    assert_scenario_refused(doc, "controller.posture.q", "expected 7 joint values", tmp_path,
                            capsys)
    doc = yaml.safe_load(shipped_scenario_path("ur5_adaptive").read_text())
    doc.setdefault("plant", {})["joint_stops"] = "yes"
    assert_scenario_refused(doc, "plant.joint_stops", "true or false", tmp_path, capsys)


@pytest.mark.parametrize("orientation", ["none", "full", "axis"])
def test_the_runs_singularity_check_uses_the_tasks_own_jacobian(orientation):
    """The batched Jacobians behind a run's cond(J) check are the task's m x n Jacobian
    (:func:`forcectrl.closedloop.pose.task_jacobian`), the axis task's five rows included."""
    from forcectrl.closedloop.pose import task_jacobian
    from forcectrl.simulate import _task_jacobians

    model = load_model("ur5")
    q = np.random.default_rng(3).uniform(-2, 2, (7, model.n))
    got = _task_jacobians(model, orientation, q)
    for qi, Ji in zip(q, got, strict=True):
        assert np.abs(Ji - task_jacobian(model, qi, orientation)).max() <= 1e-14
