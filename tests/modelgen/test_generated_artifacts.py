"""Generated artifacts: C compiles strictly, equals the serialized functions, and is fresh."""

from __future__ import annotations

import filecmp
import json
import os
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from forcectrl import load_model
from forcectrl.io.integrity import seal
from modelgen.emit import generate
from modelgen.robot import load_robot
from tests.helpers import REPO, SHIPPED, random_states, spec_path

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wno-unused-parameter", "-pedantic", "-Werror"]


def _cc() -> str:
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler: install gcc to run the C tests")
    return cc


@pytest.mark.parametrize("robot", SHIPPED)
def test_c_compiles_warning_free(robot, tmp_path):
    src = REPO / "generated" / robot / f"{robot}_model.c"
    proc = subprocess.run([_cc(), *STRICT, "-c", str(src), "-o", str(tmp_path / "m.o")],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("robot", SHIPPED)
def test_compiled_equals_serialized(robot):
    _cc()
    compiled = load_model(robot, backend="compiled")
    assert compiled.backend == "compiled"
    rng = np.random.default_rng(11)
    for name, f in compiled.functions.items():
        ext = compiled.evaluators[name]
        for _ in range(50):
            args = [rng.uniform(-4, 4, f.size1_in(i)) for i in range(f.n_in())]
            for a, b in zip(f.call(args), ext.call(args), strict=True):
                a, b = np.array(a), np.array(b)
                assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(a).max()), name


def test_c_has_no_heap_and_static_work_sizes():
    src = (REPO / "generated" / "smart3" / "smart3_model.c").read_text()
    header = (REPO / "generated" / "smart3" / "smart3_model.h").read_text()
    for bad in ("malloc", "calloc", "realloc", "free("):
        assert bad not in src
    for fn in ("fk", "J", "Jdot", "B", "C", "g", "friction", "terms"):
        assert f"int smart3_{fn}_work(" in header
        assert f"void smart3_{fn}_incref(void);" in header
        assert f"#define smart3_{fn}_SZ_W " in header


def _assert_same_as_committed(robot: str, out) -> None:
    """Every file of ``out`` (generated from the shipped spec) equals the committed one."""
    committed = REPO / "generated" / robot
    cmp = filecmp.dircmp(committed, out)
    assert not cmp.left_only and not cmp.right_only, (cmp.left_only, cmp.right_only)
    for name in cmp.common_files:
        fresh = (out / name).read_bytes()
        if name == "manifest.json":  # the spec's path is recorded relative to the folder
            doc = json.loads(fresh)
            assert doc["spec"]["path"] == os.path.relpath(spec_path(robot), out)
            doc["spec"]["path"] = f"../../modelgen/robots/{robot}.yaml"
            if doc["urdf"]:
                doc["urdf"]["path"] = f"../../modelgen/robots/{doc['urdf']['file']}"
            fresh = (json.dumps(seal(doc), indent=2, sort_keys=True) + "\n").encode()
        assert (committed / name).read_bytes() == fresh, (
            f"generated/{robot}/{name} is stale: run modelgen generate "
            f"modelgen/robots/{robot}.yaml (from the repository top)")


@pytest.mark.slow
@pytest.mark.parametrize("robot", SHIPPED)
def test_committed_generated_is_fresh(robot, tmp_path):
    """Regenerate into a temporary folder: every file must equal the committed one."""
    out = tmp_path / robot
    generate(load_robot(spec_path(robot)), out)
    _assert_same_as_committed(robot, out)


@pytest.mark.parametrize("robot", ["smart3", pytest.param("ur5", marks=pytest.mark.slow)])
def test_generated_bytes_do_not_depend_on_round_off(robot, tmp_path, monkeypatch):
    """generated/ must be byte-identical on every machine, whose LAPACK and BLAS round
    differently (issue 27: another CPU changed the last digit of every base-parameter map).
    Stand-ins for another machine: the random states of the base parameters in reverse
    order (another round-off in every QR and SVD of the double-precision stack, other
    states in the exact elimination) and BLAS on one thread. Every file still equals the
    committed one, and the old double-precision least squares does differ here."""
    from threadpoolctl import threadpool_limits

    import modelgen.base

    states = modelgen.base._states
    monkeypatch.setattr(modelgen.base, "_states", lambda *a: states(*a)[::-1])
    with threadpool_limits(limits=1, user_api="blas"):
        generate(load_robot(spec_path(robot)), tmp_path / robot)
    _assert_same_as_committed(robot, tmp_path / robot)
    # the witness: least squares in double precision over the reordered stack is not
    # byte-identical to the recorded map, so the test above would catch a regression
    rec = json.loads((REPO / "generated" / robot / "manifest.json").read_text())
    base = rec["parameters"]["base"]
    Y = ca.Function.load(str(REPO / "generated" / robot / "regressor.casadi"))
    W = modelgen.base.stacked(Y, states(Y.size1_in(0), base["states"], 0)[::-1])
    kept = base["columns"]
    names = rec["parameters"]["standard"]["names"]
    dropped = [j for j in range(len(names)) if j not in kept
               and names[j] not in base["no_effect"]]
    Kd = np.linalg.lstsq(W[:, kept], W[:, dropped], rcond=None)[0]
    assert np.abs(Kd - np.array(base["map"])[:, dropped]).max() > 0


def test_generation_is_deterministic(tmp_path):
    spec = load_robot(spec_path("rprr_modified"))
    generate(spec, tmp_path / "a")
    generate(spec, tmp_path / "b")
    for f in sorted((tmp_path / "a").iterdir()):
        assert f.read_bytes() == (tmp_path / "b" / f.name).read_bytes(), f.name


def test_serialized_functions_compose_symbolically():
    m = load_model("smart3", backend="serialized")
    q = ca.SX.sym("q", 3)
    expr = m.functions["B"](q) @ ca.DM.ones(3)
    f = ca.Function("h", [q], [expr])
    np.testing.assert_allclose(np.array(f([0.1, 0.2, 0.3])).ravel(),
                               m.B([0.1, 0.2, 0.3]) @ np.ones(3), rtol=1e-14)


def test_manifest_records_io_and_op_counts():
    m = load_model("puma560", backend="serialized")
    fn = m.manifest["functions"]
    assert fn["C"]["inputs"] == [{"name": "q", "shape": [6, 1]}, {"name": "qd", "shape": [6, 1]}]
    assert fn["J"]["outputs"] == [{"name": "J", "shape": [3, 6]}]
    for name, f in m.functions.items():
        assert fn[name]["op_count"] == f.n_instructions() - f.nnz_in() - f.nnz_out()
    assert m.manifest["casadi_version"] == ca.__version__


@pytest.mark.slow
def test_dense_seven_joint_arm_generates_and_matches_pinocchio(tmp_path, specs):
    """The dense 7-joint arm (random a, d, twists off pi/2, full inertias) goes through
    modelgen generate (the expansion is abandoned within its budget, the recursive forms
    are emitted) and its compiled C agrees with the serialized functions and Pinocchio."""
    import pinocchio as pin

    from tests.pinocchio_ref import PinocchioArm

    spec = specs["dense7"]
    res = generate(spec, tmp_path / "dense7")
    manifest = json.loads((tmp_path / "dense7" / "manifest.json").read_text())
    assert {manifest["functions"][k]["form"] for k in ("B", "C", "rnea")} == {"recursive"}
    m = load_model(tmp_path / "dense7", backend="compiled")
    ref = load_model(tmp_path / "dense7", backend="serialized")
    arm = PinocchioArm(spec)
    rng = np.random.default_rng(7)
    for q, qd in random_states(7, 20, seed=7):
        qdd, tau = rng.uniform(-3, 3, 7), rng.uniform(-10, 10, 7)
        for name, args in (("B", (q,)), ("C", (q, qd)), ("rnea", (q, qd, qdd)),
                           ("fd", (q, qd, tau))):
            np.testing.assert_allclose(getattr(m, name)(*args), getattr(ref, name)(*args),
                                       rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(m.rnea(q, qd, qdd), pin.rnea(arm.model, arm.data, q, qd, qdd),
                                   rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(m.fd(q, qd, tau), pin.aba(arm.model, arm.data, q, qd, tau),
                                   rtol=1e-9, atol=1e-9)
    assert res.op_counts["rnea"] < res.op_counts["C"]
