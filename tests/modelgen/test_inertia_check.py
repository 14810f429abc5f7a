"""inertia_check: warn reproduces published values computed with non-physical data.

The classic Puma 560 set (Armstrong, Khatib and Burdick; Corke and Armstrong-Helouvry) has
link-1 inertia diag(0, 0.35, 0) and link-3 moments (0.066, 0.086, 0.0125), which break the
triangle inequality. The shipped ``puma560`` corrects them (see its comments); with
``inertia_check: warn`` the published tensors are accepted, and the generated model then
reproduces the values that Peter Corke's Robotics Toolbox prints for that data at
qn = [0, pi/4, pi, 0, pi/4, 0] (its test suite's reference values, 4 decimals; the
toolbox's inertia includes the reflected motor inertia G^2 Jm, as rotor_inertia does here).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from forcectrl import load_model
from modelgen.cli import main as modelgen_main
from modelgen.spec import SpecError, load_spec, shipped_spec_path

QN = [0.0, np.pi / 4, np.pi, 0.0, np.pi / 4, 0.0]
QD = [1.0, 2.0, 3.0, 1.0, 2.0, 3.0]
#: Robotics Toolbox, Puma560: inertia(qn), coriolis(qd, qn), gravload(qn), itorque(qd, qn)
M_PUBLISHED = [[3.6594, -0.4044, 0.1006, -0.0025, 0.0000, -0.0000],
               [-0.4044, 4.4137, 0.3509, 0.0000, 0.0024, 0.0000],
               [0.1006, 0.3509, 0.9378, 0.0000, 0.0015, 0.0000],
               [-0.0025, 0.0000, 0.0000, 0.1925, 0.0000, 0.0000],
               [0.0000, 0.0024, 0.0015, 0.0000, 0.1713, 0.0000],
               [-0.0000, 0.0000, 0.0000, 0.0000, 0.0000, 0.1941]]
C_PUBLISHED = [[-0.1735, -2.0494, -0.1178, -0.0002, -0.0045, 0.0001],
               [0.6274, 1.1572, 1.9287, -0.0015, -0.0003, -0.0000],
               [-0.3608, -0.7734, -0.0018, -0.0009, -0.0064, -0.0000],
               [0.0011, 0.0005, -0.0001, 0.0002, 0.0002, -0.0001],
               [-0.0002, 0.0028, 0.0046, -0.0002, -0.0000, -0.0000],
               [0.0001, 0.0000, 0.0000, 0.0000, 0.0000, 0]]
G_PUBLISHED = [-0.0000, 31.6399, 6.0351, 0.0000, 0.0283, 0]
ITORQUE_PUBLISHED = [3.1500, 9.4805, 3.6189, 0.1901, 0.3519, 0.5823]
ROUNDING = 5e-5 + 1e-9  # published to 4 decimals


def _classic_text(check: str | None) -> str:
    text = shipped_spec_path("puma560").read_text()
    for shipped, published in (
            ("[0.175, 0.35, 0.175, 0, 0, 0]", "[0, 0.35, 0, 0, 0, 0]"),
            ("[0.0735, 0.086, 0.0125, 0, 0, 0]", "[0.066, 0.086, 0.0125, 0, 0, 0]")):
        assert shipped in text
        text = text.replace(shipped, published)
    head = "name: puma560_classic\n" + (f"inertia_check: {check}\n" if check else "")
    return text.replace("name: puma560\n", head)


def test_strict_refuses_the_classic_tensors(tmp_path):
    spec = tmp_path / "classic.yaml"
    spec.write_text(_classic_text(None))
    with pytest.raises(SpecError, match=r"joints\[0\].inertia: .*triangle inequality.*"
                                        r"inertia_check: warn"):
        load_spec(spec)


@pytest.fixture(scope="module")
def classic(tmp_path_factory):
    folder = tmp_path_factory.mktemp("classic")
    spec = folder / "puma560_classic.yaml"
    spec.write_text(_classic_text("warn"))
    out = folder / "generated" / "puma560_classic"
    assert modelgen_main(["generate", str(spec), "--out", str(out)]) == 0
    return out


def test_warn_accepts_and_records_them(classic):
    manifest = json.loads((classic / "manifest.json").read_text())
    notes = manifest["spec"]["warnings"]
    assert manifest["spec"]["inertia_check"] == "warn"
    assert [n.split(":")[0] for n in notes] == ["joints[0].inertia", "joints[2].inertia"]
    assert all("triangle inequality" in n for n in notes)


def test_classic_data_reproduces_published_values(classic):
    m = load_model(classic, backend="serialized")
    np.testing.assert_allclose(m.B(QN), M_PUBLISHED, rtol=0, atol=ROUNDING)
    np.testing.assert_allclose(m.C(QN, QD), C_PUBLISHED, rtol=0, atol=ROUNDING)
    np.testing.assert_allclose(m.g(QN), G_PUBLISHED, rtol=0, atol=ROUNDING)
    np.testing.assert_allclose(m.B(QN) @ QD, ITORQUE_PUBLISHED, rtol=0, atol=ROUNDING)
    # the corrected shipped set does not: the test depends on the published tensors
    shipped = load_model("puma560", backend="serialized")
    assert np.abs(shipped.B(QN) - M_PUBLISHED).max() > 1e-3
