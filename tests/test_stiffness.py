"""The plant's own time constants (issue 20, item 2): analyze and a diverging run name a
plant mode the RK4 step cannot resolve; the shipped scenarios get no such warning."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from forcectrl import load_model, simulate
from forcectrl.analysis import analyze
from forcectrl.scenario import load_scenario
from forcectrl.simulate import RunWarning, SimulationError
from forcectrl.stiffness import RESOLVED, plant_modes, plant_warnings
from tests.conftest import smart3_variant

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


def test_analyze_warns_and_names_the_joint(stiff):
    rep = analyze(load_scenario(stiff), with_kyp=False)
    plant = [w for w in rep.warnings if w.startswith("the plant's friction on joint j3")]
    assert plant and "substeps" in plant[0]
    assert "## Plant" in rep.to_markdown() and rep.to_dict()["plant"]["friction_joint"] == "j3"


def test_a_diverging_stiff_run_names_the_plant(stiff):
    with pytest.warns(RunWarning, match=r"^sc: the plant's friction on joint j3"), \
            pytest.raises(SimulationError, match=r"diverged at t = .*likely cause: the plant's "
                                                 r"friction on joint j3"):
        simulate(stiff)  # warned before the run, named again when it diverges
