"""The URDF front end against Pinocchio, against the DH front end, and on bad input.

* Published URDFs (example-robot-data's UR5 and Panda, fingers locked) and a hand-written one
  (a prismatic joint, a fixed joint mid-chain, the axis 0.6 0 0.8, rpy off the axes): B, full
  C, g, fk, R, J, Jg, Jdot qd and the frame drift at 100 random states, to 1e-9 relative,
  against Pinocchio loading the same file, reduced to the same chain.
* DH and URDF go through one derivation: an arm written as a DH spec and as an equivalent URDF
  gives the same numbers and operation counts within 10%.
* Every bad input exits 2 naming the element, and writes nothing.
"""

from __future__ import annotations

import json
import math
import re
import zlib
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from forcectrl import load_model
from modelgen.chain import Rotation, Translation, from_dh
from modelgen.cli import main as modelgen_main
from modelgen.derive import derive_casadi
from modelgen.emit import build_functions, declare_functions, op_count
from modelgen.robot import load_robot
from modelgen.spec import SpecError, load_spec, shipped_spec_path
from modelgen.urdf import SNAP_TOL
from tests.helpers import REPO, example_robot_data, spec_path
from tests.pinocchio_ref import pinocchio_terms

RTOL = 1e-9


erd = example_robot_data


UR5 = "ur_description/urdf/ur5_robot.urdf"
PANDA = "panda_description/urdf/panda.urdf"
FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


def _rel(ours: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(ours.reshape(ref.shape) - ref))) / max(1.0, float(np.max(
        np.abs(ref))))


def _against_pinocchio(chain, urdf: Path, tip: str, lock=(), count: int = 100,
                       method: str = "auto") -> None:
    m = derive_casadi(chain, method=method)
    f = ca.Function("f", [m.q, m.qd], [m.p, m.J, m.Jdot @ m.qd, m.B, m.C, m.g, m.R, m.Jg,
                                       m.Jg_drift, m.nle])
    model = pin.buildModelFromUrdf(str(urdf))
    if lock:
        model = pin.buildReducedModel(model, [model.getJointId(j) for j in lock],
                                      pin.neutral(model))
    assert model.nv == chain.n
    assert [model.names[i] for i in range(1, model.njoints)] == [j.name for j in chain.joints]
    data, fid = model.createData(), model.getFrameId(tip)
    # seeded by the file's name, not its (temporary) folder: the same states on every run
    rng = np.random.default_rng(zlib.crc32(urdf.name.encode()))
    lim = [j.limits or {} for j in chain.joints]
    lower = np.array([max(d.get("lower", -np.pi), -np.pi) for d in lim])
    upper = np.array([min(d.get("upper", np.pi), np.pi) for d in lim])
    for k in range(count):
        q, qd = rng.uniform(lower, upper), rng.uniform(-3, 3, chain.n)
        ours = [np.array(x) for x in f(q, qd)]
        # Pinocchio's continuous joint has q = (cos, sin)
        q = np.concatenate([[math.cos(x), math.sin(x)] if jm.nq == 2 else [x]
                            for x, jm in zip(q, model.joints[1:], strict=True)])
        got = pinocchio_terms(model, data, fid, q, qd)
        ref = [got[k] for k in ("fk", "J", "Jdot_qd", "B", "C", "g", "R", "Jg", "Jg_drift",
                                "nle")]
        for name, x, y in zip("fk J Jdot_qd B C g R Jg Jg_drift nle".split(), ours, ref,
                              strict=True):
            err = _rel(x, y)
            assert err < RTOL, f"{urdf.name} state {k} {name}: relative error {err:.2e}"


def test_ur5_matches_pinocchio():
    chain = load_robot(erd(UR5), tip="tool0")
    assert chain.n == 6 and chain.info["tip"] == "tool0"
    _against_pinocchio(chain, erd(UR5), "tool0")


def test_panda_without_fingers_matches_pinocchio():
    chain = load_robot(erd(PANDA), tip="panda_hand_tcp")
    assert chain.n == 7
    assert set(FINGERS) <= {j.split(" ")[0] for j in chain.info["locked"]}
    assert any("lumped" in n and "panda_finger_joint1" in n for n in chain.notes)
    # damping of the URDF's <dynamics> is the viscous friction, the limits are kept
    assert all(j.viscous == 0.003 for j in chain.joints)
    assert chain.joints[3].limits == {"lower": -3.0718, "upper": -0.0698, "velocity": 2.175,
                                      "effort": 87.0}
    _against_pinocchio(chain, erd(PANDA), "panda_hand_tcp", lock=FINGERS)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["trigpoly", "recursive"])
def test_panda_forced_forms_match_pinocchio(method):
    _against_pinocchio(load_robot(erd(PANDA), tip="panda_hand_tcp"), erd(PANDA),
                       "panda_hand_tcp", lock=FINGERS, count=30, method=method)


HAND = """<?xml version="1.0"?>
<robot name="Hand-Written RPR">
  <link name="world"/>
  <link name="base"><inertial><mass value="2"/><inertia ixx="1" iyy="1" izz="1" ixy="0"
      ixz="0" iyz="0"/></inertial></link>
  <joint name="mount" type="fixed"><parent link="world"/><child link="base"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.1 0.2 0.3"/></joint>
  <link name="l1"><inertial><origin xyz="0.05 0.01 0.2" rpy="0.3 -0.2 0.1"/><mass value="3"/>
    <inertia ixx="0.04" iyy="0.05" izz="0.03" ixy="0.001" ixz="-0.002"
        iyz="0.003"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.4" rpy="0.2 -0.4 0.7"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-2" upper="2" effort="50" velocity="2"/><dynamics damping="0.4"
        friction="0.2"/></joint>
  <link name="l2"><inertial><origin xyz="0 0.02 0.1"/><mass value="2"/>
    <inertia ixx="0.02" iyy="0.02" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.1 0 0.3" rpy="1.5707963267948966 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-0.3" upper="0.3" effort="100" velocity="1"/></joint>
  <link name="bracket"><inertial><origin xyz="0.03 0 0.05"/><mass value="0.7"/>
    <inertia ixx="0.002" iyy="0.003" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="weld" type="fixed"><parent link="l2"/><child link="bracket"/>
    <origin xyz="0 0.1 0.2" rpy="0 0.35 -0.5"/></joint>
  <link name="l3"><inertial><origin xyz="0.1 0 0"/><mass value="1.2"/>
    <inertia ixx="0.01" iyy="0.012" izz="0.008" ixy="0.0005" ixz="0"
        iyz="-0.0004"/></inertial></link>
  <joint name="j3" type="continuous"><parent link="bracket"/><child link="l3"/>
    <origin xyz="0.05 0 0.1" rpy="-0.6 0.25 0"/><axis xyz="0 0 -1"/></joint>
  <link name="sensor"><inertial><mass value="0.3"/><inertia ixx="0.001" iyy="0.001"
      izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="sensor_mount" type="revolute"><parent link="l3"/><child link="sensor"/>
    <origin xyz="0 0.05 0" rpy="0 0 0.4"/><axis xyz="1 0 0"/><limit lower="-1" upper="1"
        effort="1" velocity="1"/></joint>
  <link name="tool"/>
  <joint name="flange" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0.2 0.01 -0.03" rpy="0.4 0 -0.2"/></joint>
</robot>
"""


def test_hand_written_urdf_matches_pinocchio(tmp_path):
    path = tmp_path / "rpr.urdf"
    path.write_text(HAND)
    chain = load_robot(path, tip="tool")
    assert chain.name == "hand_written_rpr"
    assert [j.type for j in chain.joints] == ["revolute", "prismatic", "revolute"]
    assert chain.joints[2].limits is None  # continuous: no position limits
    assert chain.joints[0].viscous == 0.4 and chain.joints[0].coulomb == 0.2
    notes = " | ".join(chain.notes)
    assert "weld" in notes and "sensor_mount (revolute, locked at 0)" in notes
    _against_pinocchio(chain, path, "tool", lock=("sensor_mount",))
    # the exact twist: the prismatic joint's rotation is a signed permutation
    rot = [p for p in chain.joints[1].before if isinstance(p, Rotation)]
    assert any(p.angle == math.pi / 2 and p.axis == 0 for p in rot)


# ------------------------------------------------------------------- DH and URDF: one path
def dh_as_urdf(spec_file: Path, digits: int | None = None) -> str:
    """The arm of a DH spec written as a URDF: one fixed joint per constant piece of each
    row, the joint itself about z, the link's inertia on the last fixed child. With
    ``digits``, angles are printed to that many significant digits (as older files do)."""
    chain = from_dh(load_spec(spec_file))
    fmt = (lambda x: repr(float(x))) if digits is None else (lambda x: f"{x:.{digits}g}")
    out = ['<?xml version="1.0"?>', f'<robot name="{chain.name}">', '<link name="L0"/>']
    count = [0]

    def fixed(parent: str, piece) -> str:
        count[0] += 1
        child = f"F{count[0]}"
        if isinstance(piece, Translation):
            origin = f'xyz="{" ".join(map(fmt, piece.xyz))}"'
        else:
            rpy = [0.0, 0.0, 0.0]
            rpy[piece.axis] = piece.angle
            origin = f'rpy="{" ".join(map(fmt, rpy))}"'
        out.append(f'<link name="{child}"/>')
        out.append(f'<joint name="fixed{count[0]}" type="fixed"><parent link="{parent}"/>'
                   f'<child link="{child}"/><origin {origin}/></joint>')
        return child

    parent = "L0"
    for i, j in enumerate(chain.joints):
        for piece in j.before:
            parent = fixed(parent, piece)
        off = j.offset
        origin = (f'rpy="0 0 {fmt(off)}"' if j.type == "revolute" else f'xyz="0 0 {fmt(off)}"')
        out.append(f'<link name="Z{i + 1}"/>')
        out.append(f'<joint name="{j.name}" type="{j.type}"><parent link="{parent}"/>'
                   f'<child link="Z{i + 1}"/><origin {origin}/><axis xyz="0 0 1"/>'
                   f'<limit lower="-3" upper="3" effort="1" velocity="1"/>'
                   f'<dynamics damping="{j.viscous!r}" friction="{j.coulomb!r}"/></joint>')
        parent = f"Z{i + 1}"
        for piece in j.after:
            parent = fixed(parent, piece)
        # the link's inertia on a massless-origin child at the link frame
        ixx, iyy, izz, ixy, ixz, iyz = j.inertia
        link = parent
        out.append(f'<link name="M{i + 1}"><inertial><origin xyz="{" ".join(map(repr, j.com))}"/>'
                   f'<mass value="{j.mass!r}"/><inertia ixx="{ixx!r}" iyy="{iyy!r}" '
                   f'izz="{izz!r}" ixy="{ixy!r}" ixz="{ixz!r}" iyz="{iyz!r}"/></inertial></link>')
        out.append(f'<joint name="mass{i + 1}" type="fixed"><parent link="{link}"/>'
                   f'<child link="M{i + 1}"/></joint>')
    for piece in chain.tool:
        parent = fixed(parent, piece)
    out.append(f'<link name="tip"/><joint name="tipj" type="fixed"><parent link="{parent}"/>'
               f'<child link="tip"/></joint>')
    out.append("</robot>")
    return "\n".join(out)


@pytest.mark.parametrize("robot", ["arm7_standard", "smart3", "panda", "rprr_modified"])
def test_dh_and_equivalent_urdf_agree(robot, tmp_path):
    """Same numbers (1e-12) and, term by term, operation counts within 10%."""
    path = tmp_path / f"{robot}.urdf"
    spec = load_spec(spec_path(robot))
    path.write_text(dh_as_urdf(spec_path(robot), digits=10 if robot == "arm7_standard" else None))
    rotors = {f"j{i + 1}": {"rotor_inertia": j.rotor_inertia, "coulomb_velocity":
                            j.coulomb_velocity} for i, j in enumerate(spec.joints)}
    from modelgen.urdf import load_urdf

    urdf = load_urdf(path, tip="tip", gravity=spec.gravity, overrides=rotors)
    if robot == "arm7_standard":  # angles printed to 10 digits, as older files do
        assert any("snapped" in n for n in urdf.notes)
    models = {"dh": derive_casadi(spec), "urdf": derive_casadi(urdf)}
    funcs = {k: build_functions(m.chain, declare_functions(m)) for k, m in models.items()}
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, qd = rng.uniform(-1, 1, spec.n), rng.uniform(-2, 2, spec.n)
        for name in ("fk", "J", "B", "g", "R", "Jg"):
            a, b = (np.array(funcs[k][name](q)) for k in ("dh", "urdf"))
            assert _rel(b, a) < 1e-12, (robot, name)
        for name in ("C", "Jdot", "nle", "Jg_drift", "friction"):
            args = (q, qd) if name != "friction" else (qd,)
            a, b = (np.array(funcs[k][name](*args)) for k in ("dh", "urdf"))
            assert _rel(b, a) < 1e-12, (robot, name)
    for name in ("fk", "J", "Jdot", "B", "C", "g", "nle", "rnea", "R", "Jg", "Jg_drift",
                 "terms"):
        dh, ur = op_count(funcs["dh"][name]), op_count(funcs["urdf"][name])
        assert ur <= 1.10 * dh + 2, f"{robot} {name}: {ur} ops from URDF, {dh} from DH"
        assert dh <= 1.10 * ur + 2, f"{robot} {name}: {ur} ops from URDF, {dh} from DH"


# ------------------------------------------------------------------- the shipped URDF robot
def test_shipped_ur5_is_the_published_ur5():
    """modelgen/robots/ur5.urdf is example-robot-data's UR5 without meshes: same chain."""
    shipped, published = load_robot(shipped_spec_path("ur5")), load_robot(erd(UR5), tip="tool0")
    assert shipped.joints == published.joints and shipped.tool == published.tool


def test_shipped_ur5_loads_and_simulates(tmp_path):
    m = load_model("ur5")
    assert m.joint_names[0] == "shoulder_pan_joint"
    assert m.joint_limits["elbow_joint"]["upper"] == pytest.approx(math.pi, abs=1e-9)
    assert m.manifest["urdf"]["file"] == "ur5.urdf" and m.manifest["chain"]["tip"] == "tool0"
    arm = pin.buildModelFromUrdf(str(REPO / "modelgen" / "robots" / "ur5.urdf"))
    data = arm.createData()
    q, qd = np.linspace(-1, 1, 6), np.linspace(0.5, -0.5, 6)
    B = pin.crba(arm, data, q)
    assert _rel(m.B(q), np.triu(B) + np.triu(B, 1).T) < RTOL
    assert _rel(m.C(q, qd), pin.computeCoriolisMatrix(arm, data, q, qd)) < RTOL
    assert np.allclose(m.gravity, [0, 0, -9.81])
    out = tmp_path / "run"
    from forcectrl.cli.commands import main as forcectrl_main

    rc = forcectrl_main(["simulate", "ur5_adaptive", "--set", "simulation.duration=4",
                         "--no-figure", "--quiet", "--out", str(out)])
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["contact"] and metrics["orientation_max_error"] < 1e-3
    assert metrics["tangential_max_error"] < 1e-3


# ------------------------------------------------------------------- the command line
def test_cli_generates_from_a_urdf_and_regenerates_the_same(tmp_path, capsys):
    urdf = tmp_path / "rpr.urdf"
    text = _bad(HAND, 'rpy="1.5707963267948966 0 0"', 'rpy="1.570796327 0 0"')  # an old file's
    urdf.write_text(text)
    out = tmp_path / "gen"
    assert modelgen_main(["generate", str(urdf), "--tip", "tool", "--tool", "0", "0", "0.05",
                          "--name", "rpr", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "note:" in err and "snapped" in err
    man = json.loads((out / "manifest.json").read_text())
    assert man["chain"]["options"] == ["--tip", "tool", "--tool", "0.0", "0.0", "0.05", "--name",
                                       "rpr"]
    assert man["spec"]["copy"] == "spec.urdf" and (out / "spec.urdf").read_text() == text
    m = load_model(out)
    assert m.name == "rpr" and m.joint_limits["slide"]["lower"] == -0.3
    # the tool point moved 5 cm along the tip's z
    ch = load_robot(urdf, tip="tool")
    f = build_functions(ch, declare_functions(derive_casadi(ch, method="recursive")))
    q = np.array([0.3, 0.1, -0.4])
    R = np.array(f["R"](q))
    assert np.allclose(m.fk(q), np.array(f["fk"](q)).ravel() + 0.05 * R[:, 2], atol=1e-12)
    # an edited URDF makes the folder stale, with the command that regenerates it
    urdf.write_text(text.replace('damping="0.4"', 'damping="0.5"'))
    with pytest.warns(UserWarning, match=r"older than its spec .*rpr.urdf.*modelgen generate "
                                         r".*rpr.urdf --tip tool --tool 0.0 0.0 0.05 --name rpr"):
        load_model(out)


def test_urdf_spec_overrides_and_options(tmp_path):
    (tmp_path / "rpr.urdf").write_text(HAND)
    spec = tmp_path / "rpr.yaml"
    spec.write_text("name: rpr\nurdf: rpr.urdf\ntip: tool\ntool: [0, 0, 0.1]\n"
                    "joints:\n  j1: {viscous: 2.5, rotor_inertia: 0.3}\n")
    chain = load_robot(spec)
    assert chain.joints[0].viscous == 2.5 and chain.joints[0].rotor_inertia == 0.3
    assert chain.joints[0].coulomb == 0.2  # the URDF's, not overridden
    assert [f.copy for f in chain.inputs] == ["spec.yaml", "robot.urdf"]
    # a model of the URDF spec loaded in this process goes stale when the URDF changes
    out = tmp_path / "gen"
    assert modelgen_main(["generate", str(spec), "--out", str(out)]) == 0
    load_model(out)
    (tmp_path / "rpr.urdf").write_text(HAND.replace('damping="0.4"', 'damping="0.5"'))
    with pytest.warns(UserWarning, match=r"older than its URDF .*rpr.urdf"):
        load_model(out)
    spec.write_text("name: rpr\nurdf: rpr.urdf\ntip: tool\njoints:\n  nope: {viscous: 1}\n")
    with pytest.raises(SpecError, match=r"joints.nope: no such joint on the chain"):
        load_robot(spec)
    spec.write_text("name: rpr\nurdf: rpr.urdf\n")
    with pytest.raises(SpecError, match=r"tip: 2 leaf links.*sensor, tool"):
        load_robot(spec)
    with pytest.raises(SpecError, match=r"--tip applies to a URDF file"):
        load_robot(spec, tip="tool")
    with pytest.raises(SpecError, match=r"this spec names a URDF"):
        load_spec(spec)


def _bad(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


BAD = [
    ("malformed", HAND[:-20], r"malformed XML: line \d+"),
    ("missing link", _bad(HAND, '<child link="l2"/>', '<child link="l9"/>'),
     r"joint 'slide' <child>: no link named 'l9'"),
    ("missing parent", _bad(HAND, '<parent link="l1"/>', ""),
     r"joint 'slide': missing <parent link=...>"),
    ("loop", _bad(HAND, '<parent link="world"/><child link="base"/>',
                  '<parent link="tool"/><child link="base"/>'),
     r"form a loop \(links .* never reach the root 'world'\)"),
    ("two parents", _bad(HAND, '<child link="sensor"/>', '<child link="l2"/>'),
     r"joint 'sensor_mount': link 'l2' is already the child of joint 'slide'"),
    ("zero mass", _bad(HAND, '<mass value="3"/>', '<mass value="0"/>'),
     r"link 'l1' <inertial><mass>: the link moved by joint 'j1' needs a mass > 0"),
    ("negative mass", _bad(HAND, '<mass value="0.3"/>', '<mass value="-0.3"/>'),
     r"link 'sensor' <inertial><mass>: must be >= 0"),
    ("triangle", _bad(HAND, 'ixx="0.04" iyy="0.05" izz="0.03"', 'ixx="0.01" iyy="0.05" '
                                                               'izz="0.01"'),
     r"link 'l1' <inertial><inertia>: inertia tensor breaks the triangle inequality"),
    ("not psd", _bad(HAND, 'ixx="0.02" iyy="0.02" izz="0.01"', 'ixx="-0.02" iyy="0.02" '
                                                              'izz="0.01"'),
     r"link 'l2' <inertial><inertia>: inertia tensor is not positive semi-definite"),
    ("missing moment", _bad(HAND, ' iyz="-0.0004"', ""),
     r"link 'l3' <inertial><inertia>: missing attribute 'iyz'"),
    ("zero axis", _bad(HAND, '<axis xyz="0.6 0 0.8"/>', '<axis xyz="0 0 0"/>'),
     r"joint 'j1' <axis>: xyz=.*a zero axis has no direction"),
    ("bad number", _bad(HAND, 'xyz="0.1 0 0.3"', 'xyz="0.1 zero 0.3"'),
     r"joint 'slide' <origin>: xyz=.*'zero' is not a number"),
    ("floating", _bad(HAND, 'name="slide" type="prismatic"', 'name="slide" type="floating"'),
     r"joint 'slide': a floating joint cannot be on the chain"),
    ("entity", '<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY x SYSTEM "/etc/passwd">]>\n'
               + HAND.split("\n", 1)[1], r"document type declaration"),
    ("not a robot", "<?xml version='1.0'?><sdf/>", r"the root element must be <robot>"),
    ("mimic", _bad(HAND, '<limit lower="-0.3"', '<mimic joint="j1"/><limit lower="-0.3"'),
     r"joint 'slide' <mimic>: a mimic joint cannot be on the chain"),
]


@pytest.mark.parametrize("case,text,message", BAD, ids=[b[0] for b in BAD])
def test_bad_urdf_exit_2_names_the_element_and_writes_nothing(case, text, message, tmp_path,
                                                              capsys):
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(text)
    out = tmp_path / "gen"
    assert modelgen_main(["generate", str(urdf), "--tip", "tool", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(urdf) in err and "error:" in err
    assert re.search(message, err), err
    assert not out.exists()
    assert modelgen_main(["validate", str(urdf), "--tip", "tool"]) == 2


def test_non_unit_axis_is_normalized_with_a_warning(tmp_path, capsys):
    urdf = tmp_path / "a.urdf"
    urdf.write_text(_bad(HAND, '<axis xyz="0.6 0 0.8"/>', '<axis xyz="3 0 4"/>'))
    assert modelgen_main(["validate", str(urdf), "--tip", "tool"]) == 0
    assert "has length 5; normalized" in capsys.readouterr().err
    a = load_robot(urdf, tip="tool")
    urdf.write_text(HAND)
    assert a.joints == load_robot(urdf, tip="tool").joints


def test_snapping_tolerance_and_near_misses(tmp_path, capsys):
    """An older file's 1.570796327 is snapped to pi/2 (the model is then the exact one's,
    which is what Pinocchio is compared with above); 1.5708 is a near miss, used as written.
    (The snapped model against Pinocchio on the file as written differs by about 6 times the
    2e-10 rad of the snap, beyond 1e-9: the DH-equivalent test checks snapping instead.)"""
    urdf = tmp_path / "a.urdf"
    urdf.write_text(_bad(HAND, 'rpy="1.5707963267948966 0 0"', 'rpy="1.570796327 0 0"'))
    old = load_robot(urdf, tip="tool")
    assert "1.570796327 taken as pi/2" in " | ".join(old.notes)
    urdf.write_text(HAND)
    assert old.joints == load_robot(urdf, tip="tool").joints
    urdf.write_text(_bad(HAND, 'rpy="1.5707963267948966 0 0"', 'rpy="1.5708 0 0"'))
    assert modelgen_main(["validate", str(urdf), "--tip", "tool"]) == 0
    err = capsys.readouterr().err
    assert "near miss" in err and "1.5708" in err and "used as written" in err
    near = load_robot(urdf, tip="tool")
    assert any(p.angle == 1.5708 for p in near.joints[1].before if isinstance(p, Rotation))
    assert SNAP_TOL < 1e-8  # only the rounding of a printed pi/2 is snapped


def test_tip_and_base_errors(tmp_path):
    urdf = tmp_path / "a.urdf"
    urdf.write_text(HAND)
    with pytest.raises(SpecError, match=r"tip: no link named 'nope'"):
        load_robot(urdf, tip="nope")
    with pytest.raises(SpecError, match=r"link 'l1' is not below the base 'l2'"):
        load_robot(urdf, base="l2", tip="l1")
    with pytest.raises(SpecError, match=r"no revolute, continuous or prismatic joint"):
        load_robot(urdf, base="world", tip="base")
    chain = load_robot(urdf, base="l1", tip="tool")  # a sub-chain: j1 is not on it
    assert [j.name for j in chain.joints] == ["slide", "j3"]


POINT = """<?xml version="1.0"?>
<robot name="point">
  <link name="base"/>
  <link name="arm"><inertial><mass value="1"/>
    <inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="spin" type="continuous"><parent link="base"/><child link="arm"/>
    <axis xyz="0 0 1"/></joint>
</robot>
"""


def test_a_joint_that_moves_no_inertia_is_refused(tmp_path, capsys):
    """A point mass on its own joint's axis: B = 0, no simulation can use the model."""
    urdf = tmp_path / "point.urdf"
    urdf.write_text(POINT)
    assert modelgen_main(["generate", str(urdf), "--out", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err
    assert "B is not positive definite at q = [0.]" in err and "'spin'" in err
    assert not (tmp_path / "gen").exists()


@pytest.mark.parametrize("old,new,field", [
    ('<mass value="3"/>', '<mass value="1e308"/>', r"link 'l1' <inertial><mass>: 1e\+308 kg"),
    ('xyz="0 0 0.4"', 'xyz="0 0 1e200"', r"joint 'j1' <origin> xyz: 1e\+200 m is beyond"),
])
def test_huge_numbers_are_refused(old, new, field, tmp_path, capsys):
    urdf = tmp_path / "big.urdf"
    urdf.write_text(_bad(HAND, old, new))
    assert modelgen_main(["validate", str(urdf), "--tip", "tool"]) == 2
    assert re.search(field, capsys.readouterr().err)
    spec = tmp_path / "big.yaml"
    text = shipped_spec_path("smart3").read_text()
    spec.write_text(text.replace("a: 0.150", "a: 1.0e+200", 1))
    with pytest.raises(SpecError, match=r"joints\[0\]\.a: 1e\+200 m is beyond"):
        load_spec(spec)


def test_long_chains_and_deep_branches(tmp_path):
    """33 moving joints are refused; a 3000-link side branch is lumped (no recursion limit)."""
    def urdf(moving: int, branch: int) -> str:
        link = ('<link name="{0}"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" '
                'izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>')
        out = ['<robot name="long">', '<link name="l0"/>']
        for i in range(1, moving + 1):
            out += [link.format(f"l{i}"), f'<joint name="j{i}" type="revolute"><parent '
                    f'link="l{i - 1}"/><child link="l{i}"/><origin xyz="0.1 0 0"/>'
                    f'<axis xyz="0 0 1"/></joint>']
        parent = "l1"
        for k in range(branch):
            out += [link.format(f"b{k}"), f'<joint name="f{k}" type="fixed"><parent '
                    f'link="{parent}"/><child link="b{k}"/><origin xyz="0 0 0.001"/></joint>']
            parent = f"b{k}"
        return "\n".join([*out, "</robot>"])

    path = tmp_path / "long.urdf"
    path.write_text(urdf(33, 0))
    with pytest.raises(SpecError, match=r"33 moving joints; at most 32"):
        load_robot(path)
    path.write_text(urdf(2, 3000))
    chain = load_robot(path, tip="l2")
    assert chain.joints[0].mass == pytest.approx(3001.0)
