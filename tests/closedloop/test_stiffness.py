"""The plant's own time constants and the integrator that survives them (issue 20, items 1
and 2): analyze and a diverging run name a plant mode the RK4 step cannot resolve; the
shipped scenarios get no such warning and keep RK4; a stiff wrist (the xArm7's, and the
same on a DH arm) runs with the linearly implicit ROS2, independent of the substeps and
in agreement with a CVODES reference of the same closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from forcectrl import load_model, simulate
from forcectrl.analysis import analyze
from forcectrl.closedloop.scenario import load_scenario, shipped_scenario_path
from forcectrl.closedloop.stiffness import RESOLVED, plant_modes, plant_warnings
from forcectrl.simulate import RunWarning, SimulationError, run_scenario
from tests.helpers import example_robot_data, smart3_variant

SHIPPED = ["paper_adaptive", "paper_known_stiffness", "puma560_adaptive",
           "puma560_known_stiffness", "panda_adaptive", "ur5_adaptive"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_resolve_their_plant(name):
    sc = load_scenario(name)
    m = plant_modes(sc)
    assert m.step * max(m.friction_rate, m.contact_omega) < RESOLVED
    assert plant_warnings(sc, m) == []
    assert not [w for w in analyze(sc, with_kyp=False).warnings if "plant" in w]


@pytest.fixture(scope="module")
def stiff(tmp_path_factory):
    """smart3 with a light third link and 1 N m of Coulomb friction on its joint (the
    xArm7's wrist, in a 3-joint arm), and 20 N m s/rad of viscous friction (as the other
    joints have), whose linear instability under too long a step is not bounded by the
    tanh: a friction time constant of microseconds."""
    def edit(doc):
        doc["joints"][2].update(mass=0.05, com=[0.0, 0.0, 0.01],
                                inertia=[1e-5, 1e-5, 1e-5, 0, 0, 0], rotor_inertia=0.0,
                                viscous=20.0, coulomb=1.0, coulomb_velocity=0.01)

    return smart3_variant(tmp_path_factory.mktemp("stiff"), "smart3_stiff", edit, 0.5)


def test_friction_rate_is_the_generalized_eigenvalue(stiff):
    """Against the spec's own numbers: D = diag(viscous + coulomb / coulomb_velocity), the
    largest eigenvalue of B^-1 D at the start."""
    sc = load_scenario(stiff)
    m = plant_modes(sc)
    model = load_model(sc.robot, backend="serialized")
    doc = yaml.safe_load((load_model(sc.robot).folder / "spec.yaml").read_text())
    D = np.diag([j.get("viscous", 0) + j.get("coulomb", 0) / j.get("coulomb_velocity", 0.01)
                 for j in doc["joints"]])
    lam = np.linalg.eigvals(np.linalg.solve(model.B(sc.q0), D)).real
    assert m.friction_rate == pytest.approx(lam.max(), rel=1e-6)
    assert m.friction_joint == "j3"
    assert m.step * m.friction_rate > 10  # microseconds against a 250-us step


def test_analyze_warns_on_explicit_rk4_and_names_the_joint(stiff):
    rep = analyze(load_scenario(stiff, {"integrator": "rk4"}), with_kyp=False)
    plant = [w for w in rep.warnings if w.startswith("the plant's friction on joint j3")]
    assert plant and "integrator to auto" in plant[0]
    assert "## Plant" in rep.to_markdown() and rep.to_dict()["plant"]["friction_joint"] == "j3"
    auto = analyze(load_scenario(stiff), with_kyp=False)  # auto: ROS2, nothing to say
    assert auto.plant.integrator == "rosenbrock"
    assert not [w for w in auto.warnings if w.startswith("the plant's")]


def test_a_diverging_stiff_run_names_the_plant(stiff):
    with pytest.warns(RunWarning, match=r"^sc: the plant's friction on joint j3"), \
            pytest.raises(SimulationError, match=r"diverged at t = .*likely cause: the plant's "
                                                 r"friction on joint j3"):
        simulate(stiff, integrator="rk4")  # warned before the run, named again at divergence


def test_shipped_scenarios_keep_an_explicit_step():
    """auto picks the explicit Dormand-Prince 5(4) wherever an explicit step resolves the
    plant (its metrics are compared with the CVODES reference in test_closed_loop)."""
    assert {plant_modes(load_scenario(n)).integrator for n in SHIPPED} == {"dopri5"}


def _errors(r):
    """Force RMS error and the orientation error (for the position task, where it has no
    metric, the largest logged |e_O|: the tool's orientation against the identity)."""
    o = r.metrics["orientation_max_error"]
    return r.metrics["force_rms_error"], (np.max(np.linalg.norm(r.e_o, axis=1)) if o is None
                                          else o)


def _agree(a, b, what):
    (fa, oa), (fb, ob) = _errors(a), _errors(b)
    assert abs(fa - fb) <= 0.01 * abs(fb), f"{what}: force RMS {fa} vs {fb}"
    assert abs(oa - ob) <= 2e-3, f"{what}: orientation {oa} vs {ob}"


def test_stiff_dh_wrist_runs_independent_of_substeps(stiff):
    """The DH arm with the xArm7's wrist: the run finishes at the default 4 substeps and
    agrees with 16 and with CVODES (BDF, 1e-10) within 1 % in the force RMS error; the
    position task logs the tool's orientation, compared within 2e-3 rad."""
    sc = load_scenario(stiff, {"start.point": [0.8, -0.125, 0.75], "duration": 2.5})
    runs = {sub: run_scenario(sc.with_overrides(substeps=sub)) for sub in (4, 16)}
    ref = run_scenario(sc, engine="reference")
    assert runs[4].metrics["contact"] and ref.metrics["contact"]
    _agree(runs[4], runs[16], "substeps 4 vs 16")
    _agree(runs[4], ref, "ROS2 vs CVODES")
    # the wrist sticks and slips on the plane: there ROS2 converges to CVODES at first
    # order (7e-4 rad at 4 substeps, 1.7e-4 at 16); in free space its error is 3.5e-8
    err = {sub: np.max(np.abs(r.q - ref.q)) for sub, r in runs.items()}
    assert err[4] < 1.5e-3 and err[16] < 0.4 * err[4], err


@pytest.fixture(scope="module")
def xarm7(tmp_path_factory):
    """example-robot-data's xArm7 (1 N m Coulomb friction on every joint, a wrist of
    1.4e-4 kg m^2), tip link_eef, with the Panda's full-pose adaptive task."""
    from modelgen.emit import generate
    from modelgen.urdf import load_urdf

    root = tmp_path_factory.mktemp("xarm7")
    generate(load_urdf(example_robot_data("xarm_description/urdf/xarm7.urdf"), tip="link_eef"),
             root / "xarm7")
    doc = yaml.safe_load(shipped_scenario_path("panda_adaptive").read_text())
    doc["robot"] = str(root / "xarm7")
    doc["start"] = {"point": [0.4, 0.0, 0.27], "rpy": [np.pi, 0.0, -np.pi / 4]}
    doc["environment"]["rest_point"] = [0.0, 0.0, 0.25]
    doc["simulation"]["duration"] = 2.0
    path = root / "xarm7.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.slow
def test_xarm7_runs_independent_of_substeps_and_agrees_with_cvodes(xarm7):
    sc = load_scenario(xarm7)
    modes = plant_modes(sc)
    assert modes.friction_joint == "joint7" and modes.step * modes.friction_rate > 100
    assert modes.integrator == "rosenbrock" and plant_warnings(sc, modes) == []
    # the wrist's stop would need 17 substeps at 0.5 mrad: it is as stiff as the step holds
    wrist = next(st for st in sc.joint_stops if st.joint == 6)
    B = load_model(sc.robot).B(sc.q0)[6, 6]
    assert sc.Ts / sc.substeps * math.sqrt(wrist.stiffness / B) == pytest.approx(0.9)
    explicit = plant_warnings(sc.with_overrides(integrator="rk4"))
    assert explicit and "joint joint7" in explicit[0] and "unstable" in explicit[0]
    runs = {sub: run_scenario(sc.with_overrides(substeps=sub)) for sub in (4, 16)}
    ref = run_scenario(sc, engine="reference")
    assert runs[4].metrics["contact"]
    _agree(runs[4], runs[16], "substeps 4 vs 16")
    _agree(runs[4], ref, "ROS2 vs CVODES")


def test_friction_the_plant_lacks_is_named(stiff):
    """plant.friction_scale = 0 under the stiff wrist: the controller's compensation of a
    friction the plant lacks is a sampled feedback no integrator can fix; it is named."""
    sc = load_scenario(stiff, {"plant.friction_scale": 0.0})
    warned = [w for w in plant_warnings(sc) if "compensation" in w]
    assert warned and "friction_scale = 0" in warned[0]
    assert not [w for w in plant_warnings(load_scenario(stiff, {"plant.friction_scale": 1.0}))
                if "compensation" in w]


def test_a_plane_too_stiff_for_the_step_gets_the_substeps_it_needs(tmp_path):
    """At 7e8 N/m the contact oscillates at 4.9e3 rad/s; with 4 substeps the tool bounced
    off the plane between samples and the run reported no contact while joint 2 pushed at
    -408 N m (issue 27). Without substeps in the scenario a run takes the fewest that
    resolve the contact (h omega <= 1) and touches the plane, as CVODES does; with too few
    given it is refused, naming the number needed; beyond a run's limits it is refused."""
    from forcectrl.closedloop.scenario import ScenarioError
    from forcectrl.closedloop.stiffness import plant_modes, resolve_substeps

    sc = load_scenario("paper_adaptive").with_overrides(stiffness=7e8, duration=3.2)
    assert not sc.substeps_given and sc.substeps == 4
    omega = plant_modes(sc).contact_omega
    r = simulate(sc)
    need = math.ceil(sc.Ts * omega)
    assert need == 5 and resolve_substeps(sc).substeps == need  # the contact's floor
    integ = r.metrics["integration"]  # and above it what the tolerance needs (issue 39)
    assert integ["integrator"] == "dopri5" and not integ["substeps_given"]
    assert r.scenario.substeps == integ["substeps"] >= need and integ["met"]
    ref = simulate(sc, engine="reference", duration=3.0)
    assert r.metrics["contact"] and ref.metrics["contact"]
    assert r.metrics["t_contact"] == pytest.approx(ref.metrics["t_contact"], abs=2e-3)
    with pytest.raises(ScenarioError, match=r"simulation.substeps: 4 substeps cannot follow "
                                            r"it: the contact.*raise it to at least 5"):
        simulate(sc, substeps=4)
    with pytest.raises(ScenarioError, match=r"environment.stiffness: .*takes 1845 substeps, "
                                            r"more than the 1000"):
        resolve_substeps(sc.with_overrides(stiffness=1e14, duration=10))
    for name in ("paper_adaptive", "paper_known_stiffness", "puma560_adaptive",
                 "puma560_known_stiffness", "panda_adaptive", "ur5_adaptive"):
        shipped = load_scenario(name)  # the shipped scenarios: 4 for choosing the integrator
        assert resolve_substeps(shipped) is shipped and shipped.substeps == 4
