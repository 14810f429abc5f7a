"""The controller on arms of any size: the full-pose task on the 6-joint Puma 560 and the
7-joint Panda (redundancy resolved by the dynamically consistent inverse), against the
paper's Theorem 1, the shipped scenarios' tracking claims, an independent rigid-body
integration of the orientation loop and the scenario validation of the new fields."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from forcectrl import ScenarioError, load_model, load_scenario, simulate
from forcectrl.analysis import analyze, orientation_loop
from forcectrl.closedloop.scenario import parse_scenario, shipped_scenario_path
from tests.helpers import assert_scenario_refused

ARMS = ("puma560_adaptive", "panda_adaptive")


def _doc(name: str) -> dict:
    return yaml.safe_load(shipped_scenario_path(name).read_text())


def _scenario(doc: dict):
    return parse_scenario(yaml.safe_dump(doc), "test.yaml", "test")


def _quaternion_error(R_d: np.ndarray, R_e: np.ndarray) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(R_d @ R_e.T).as_quat()
    return np.array([x, y, z]) * (1.0 if w >= 0 else -1.0)


@pytest.fixture(scope="module")
def arm_runs():
    return {name: simulate(name) for name in ARMS}


def _hold_ends(r) -> list[float]:
    """Times at which each tooth's hold phase ends."""
    f = r.scenario.force
    period = f.rise + f.hold + f.fall + f.rest
    tc = r.metrics["t_contact"]
    return [tc + k * period + f.rise + f.hold for k in range(f.teeth)]


def test_start_pose_is_the_scenario_pose():
    """The inverse kinematics reaches start.point and start.rpy (SciPy's rpy convention as
    the independent reference: extrinsic x-y-z = Rz(yaw) Ry(pitch) Rx(roll))."""
    for name in ARMS:
        r = simulate(name, duration=0.01)
        sc = r.scenario
        model = load_model(sc.robot)
        q0 = np.array(sc.q0)
        assert np.abs(model.fk(q0) - sc.start_point).max() < 1e-10
        R_ref = Rotation.from_euler("xyz", sc.start_rpy).as_matrix()
        assert np.abs(model.R(q0) - R_ref).max() < 1e-10
        assert np.linalg.norm(r.e_o[0]) < 1e-10


@pytest.mark.slow
def test_theorem1_on_puma560():
    """k_hat = k in Theorem 1's setting (in contact from t = 0, p_d constant along the
    normal: the motion is tangential), the paper's teeth, on the whole six-joint arm: the
    force error is below 0.05 N by the end of each hold phase and the orientation error stays
    below 1e-4 rad."""
    sc = load_scenario("puma560_known_stiffness")
    start = [*sc.start_point[:2], sc.environment.rest_point[2] - 0.005]  # 5 mm in: 25 N
    r = simulate(sc, k_hat=5000.0, **{"start.point": start,
                                      "motion.displacement": [0.0, 0.25, 0.0]})
    assert r.metrics["t_contact"] == 0.0
    en = (r.f_d - r.f) @ np.array(r.scenario.environment.normal)
    ends = _hold_ends(r)
    assert len(ends) == 2
    for t_end in ends:
        k = int(np.argmin(np.abs(r.t - t_end)))
        assert abs(en[k]) < 0.05, (t_end, en[k])
    assert r.metrics["orientation_max_error"] < 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("name", ARMS)
def test_adaptive_arms_track_force_pose_and_plane(name, arm_runs):
    """The adaptive runs track the teeth (as well as the 3-joint paper run: the same force
    loop) with the orientation error below 1e-3 rad and the in-plane error below 1e-3 m."""
    r = arm_runs[name]
    paper = simulate("paper_adaptive")
    m = r.metrics
    assert m["orientation_max_error"] < 1e-3
    assert m["tangential_max_error"] < 1e-3
    assert m["second_tooth_rms_error"] < 1.05 * paper.metrics["second_tooth_rms_error"]
    assert m["theta_final"] > 1e-4  # the estimate moved towards the true 1/k = 2e-4
    # the orientation error of the log is e_O of the joint angles (checked with SciPy)
    model = load_model(r.scenario.robot)
    for k in (0, len(r.t) // 2, len(r.t) - 1):
        ref = _quaternion_error(r.scenario.R_d, model.R(r.q[k]))
        assert np.abs(r.e_o[k] - ref).max() < 1e-12


@pytest.mark.slow
def test_panda_null_space_motion_stays_bounded(arm_runs):
    """On the 7-joint arm the self-motion is damped: joint velocities stay bounded, the
    joints stay near the start, and at the end the motion has died out, null space included."""
    r = arm_runs["panda_adaptive"]
    model = load_model("panda")
    assert np.abs(r.qd).max() < 1.0
    assert np.abs(r.q - r.q[0]).max() < 1.0
    q, qd = r.q[-1], r.qd[-1]
    B, J = model.B(q), model.Jg(q)
    Binv = np.linalg.inv(B)
    JB = Binv @ J.T @ np.linalg.inv(J @ Binv @ J.T)
    null = (np.eye(7) - JB @ J) @ qd
    assert np.linalg.norm(null) < 1e-3 and np.linalg.norm(qd) < 1e-2


@pytest.mark.parametrize("name", ARMS)
def test_compiled_equals_python_loop_on_6_and_7_joints(name):
    compiled = simulate(name, duration=0.3)
    loop = simulate(name, duration=0.3, engine="loop")
    assert np.abs(compiled.q - loop.q).max() <= 1e-9
    assert np.abs(compiled.u - loop.u).max() <= 1e-9 * max(1.0, np.abs(loop.u).max())


def test_orientation_loop_against_rigid_body_integration():
    """The analysis' linearized orientation loop s^2 + kD_o s + kP_o / 2 against the exact
    rotational dynamics omega' = -kD_o omega + kP_o e_O, R' = [omega]x R, integrated by
    SciPy from a small error (the 1/2 of the quaternion kinematics included)."""
    kP_o, kD_o = 4050.0, 90.0
    lp = orientation_loop(kP_o, kD_o, 1e-3)
    assert np.allclose(sorted(lp.poles, key=lambda z: z.real),
                       sorted(np.roots([1, kD_o, kP_o / 2]), key=lambda z: z.real))
    R_d = np.eye(3)
    axis = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
    R0 = Rotation.from_rotvec(-2e-3 * axis).as_matrix()

    def rhs(_t, y):
        R, w = y[:9].reshape(3, 3), y[9:]
        W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        return np.concatenate([(W @ R).ravel(), -kD_o * w + kP_o * _quaternion_error(R_d, R)])

    ts = np.linspace(0, 0.2, 41)
    sol = solve_ivp(rhs, (0, 0.2), np.concatenate([R0.ravel(), np.zeros(3)]), t_eval=ts,
                    rtol=1e-11, atol=1e-14)
    e = np.array([_quaternion_error(R_d, sol.y[:9, k].reshape(3, 3)) @ axis
                  for k in range(ts.size)])
    # critically damped double pole at -45: e(t) = e0 (1 + 45 t) exp(-45 t)
    lin = e[0] * (1 + 45 * ts) * np.exp(-45 * ts)
    assert np.abs(e - lin).max() < 1e-3 * abs(e[0])


def test_analyze_any_robot_reports_orientation_and_null_space_loops():
    names = [lp.name for lp in analyze(_scenario(_doc("panda_adaptive"))).loops]
    assert any(x.startswith("orientation") for x in names)
    assert any(x.startswith("null space") for x in names)
    names = [lp.name for lp in analyze(_scenario(_doc("puma560_adaptive"))).loops]
    assert any(x.startswith("orientation") for x in names)
    assert not any(x.startswith("null space") for x in names)


def test_orientation_defaults_follow_the_arm():
    doc = _doc("puma560_adaptive")
    del doc["task"]
    assert _scenario(doc).orientation == "full"  # n >= 6
    doc = _doc("paper_adaptive")
    assert _scenario(doc).orientation == "none" and _scenario(doc).m == 3


def test_position_task_on_a_six_joint_arm_is_redundant():
    """task.orientation: none on the Puma: m = 3 < n = 6, resolved with kN."""
    doc = _doc("puma560_adaptive")
    doc["task"]["orientation"] = "none"
    doc["controller"]["kN"] = 20
    r = simulate(_scenario(doc), duration=3.5)
    assert r.metrics["contact"] and r.metrics["orientation_max_error"] is None
    assert r.metrics["tangential_max_error"] < 1e-3


def test_singular_start_is_refused():
    """A start pose on the wrist singularity (q5 = 0) is refused, naming the start."""
    model = load_model("puma560")
    q = np.array([0.05, -1.29, 0.29, 0.4, 0.0, 0.05])
    doc = _doc("puma560_adaptive")
    doc["start"]["point"] = model.fk(q).tolist()
    doc["start"]["rpy"] = Rotation.from_matrix(model.R(q)).as_euler("xyz").tolist()
    doc["start"]["seed"] = q.tolist()
    with pytest.raises(ScenarioError, match=r"test.yaml: start: .*singular"):
        _scenario(doc)


BAD = [
    ("paper_adaptive", ["task", "orientation"], "full", "task.orientation",
     "m = 6 dimensions but smart3 has 3 joints"),
    ("paper_adaptive", ["task", "orientation"], "sideways", "task.orientation",
     "must be one of"),
    ("puma560_adaptive", ["start", "rpy"], None, "start.rpy", "required by task.orientation"),
    ("puma560_adaptive", ["controller", "kP_o"], float("nan"), "controller.kP_o", "finite"),
    ("puma560_adaptive", ["controller", "kD_o"], None, "controller.kD_o", "required"),
    ("puma560_adaptive", ["controller", "kP_o"], "inf", "controller.kP_o", "finite"),
    ("panda_adaptive", ["controller", "kN"], 0, "controller.kN", "> 0"),
    ("panda_adaptive", ["controller", "kN"], -5, "controller.kN", "> 0"),
    ("panda_adaptive", ["controller", "kN"], None, "controller.kN", "required for a redundant"),
    ("panda_adaptive", ["start", "seed"], [0, 0, 0], "start.seed", "expected 7 joint values"),
    ("panda_adaptive", ["start", "rpy"], [0, 0], "start.rpy", "list of 3 numbers"),
    ("puma560_adaptive", ["start", "point"], [2.0, 0.0, 0.0], "start.rpy", "unreachable"),
]


@pytest.mark.parametrize(("name", "path", "value", "field", "reason"), BAD,
                         ids=[f"{b[0]}-{b[3]}-{b[2]}" for b in BAD])
def test_bad_arm_scenario_exit_2_and_nothing_written(name, path, value, field, reason,
                                                     tmp_path, capsys):
    doc = _doc(name)
    node = doc
    for key in path[:-1]:
        node = node.setdefault(key, {})
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    assert_scenario_refused(doc, field, reason, tmp_path, capsys)
