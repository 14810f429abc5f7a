"""The second hostile round (issue 19): every case of the probe, each as a test.

User files survive ``--force``; nothing injected through a name reaches compiled code or
``make``; damaged folders and caches never load; no input hangs, exhausts memory or ends
in a traceback; every angle and offset keeps ``fk`` consistent with ``J`` or is refused.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from forcectrl import load_model
from forcectrl.cli.commands import main as forcectrl_main
from forcectrl.closedloop.scenario import ScenarioError, load_scenario, shipped_scenario_path
from forcectrl.io.integrity import seal
from forcectrl.io.outputs import MARKER, STALE_SECONDS, plan_output, write_folder
from forcectrl.model.loader import ModelError
from modelgen.cli import main as modelgen_main
from modelgen.emit import generate
from modelgen.robot import load_robot
from modelgen.spec import SpecError
from tests.helpers import REPO

CLI = [sys.executable, "-m", "forcectrl.cli"]
#: the CLI in a process that prints its peak resident memory (KiB) last, as ``MAXRSS n``
MEASURED = [sys.executable, "-c",
            "import resource, sys\nfrom forcectrl.cli import main\ncode = main(sys.argv[1:])\n"
            "print('MAXRSS', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "
            "file=sys.stderr)\nsys.exit(code)"]


def _short(tmp_path: Path, **changes) -> Path:
    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    doc["simulation"]["duration"] = 0.3
    for dotted, v in changes.items():
        sec, key = dotted.split("__")
        doc.setdefault(sec, {})[key] = v
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _run(argv: list[str], timeout: float = 120) -> subprocess.CompletedProcess:
    """The CLI in a process of its own, bounded in time (a hang fails, it never blocks)."""
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, check=False,
                          env={**os.environ, "PYTHONPATH": str(REPO)})


def _one_line_exit(proc: subprocess.CompletedProcess, code: int = 2) -> str:
    assert proc.returncode == code, (proc.returncode, proc.stderr[-3000:])
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc.stderr


# ------------------------------------------------------------------ data loss
def test_force_never_replaces_a_users_file(tmp_path, capsys):
    sc = _short(tmp_path)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "metrics.json").write_text('{"mine": true}')
    (mine / "thesis.tex").write_text("\\chapter{}")
    assert forcectrl_main(["simulate", str(sc), "--out", str(mine), "--force"]) == 2
    err = capsys.readouterr().err
    assert "metrics.json" in err and "never over them" in err
    assert sorted(p.name for p in mine.iterdir()) == ["metrics.json", "thesis.tex"]
    assert (mine / "metrics.json").read_text() == '{"mine": true}'
    # the clash found only when the files are moved in (a name not known up front)
    plan = plan_output(mine, force=True)
    with pytest.raises(Exception, match="thesis.tex"):
        write_folder(plan, lambda tmp: (tmp / "thesis.tex").write_text("ours"))
    assert (mine / "thesis.tex").read_text() == "\\chapter{}"
    assert sorted(p.name for p in mine.iterdir()) == ["metrics.json", "thesis.tex"]


def test_stale_sweep_keeps_a_users_copy_named_like_ours(tmp_path):
    sc = _short(tmp_path)
    runs = tmp_path / "runs"
    assert forcectrl_main(["simulate", str(sc), "--out", str(runs / "first"), "--no-figure"]) == 0
    keep = runs / ".first.old-keep"
    shutil.copytree(runs / "first", keep)  # cp -a: it carries our marker
    old = time.time() - 2 * STALE_SECONDS
    os.utime(keep, (old, old))
    assert forcectrl_main(["simulate", str(sc), "--out", str(runs / "second"),
                           "--no-figure"]) == 0
    assert keep.is_dir() and (keep / "metrics.json").is_file()


def test_two_runs_racing_into_one_new_folder_both_finish(tmp_path):
    out = tmp_path / "race"

    def slow_fill(tmp: Path) -> None:
        (tmp / "a.txt").write_text("first")
        # the other run finishes while this one is still filling
        write_folder(plan_output(out), lambda t: (t / "a.txt").write_text("second"))

    write_folder(plan_output(out), slow_fill)
    assert (out / "a.txt").read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["race"]


# ------------------------------------------------------------------ injection into C and make
INJECT_DIR = "c*/ enum { FC_INJECTED = 1 }; /*d"
INJECT_NAME = 'sc\n$(shell touch PWNED)\n" * #define X \\ é'


def test_export_carries_no_injected_code(tmp_path):
    cc, mk = shutil.which("gcc") or shutil.which("cc"), shutil.which("make")
    if cc is None or mk is None:
        pytest.skip("needs a C compiler and make")
    robot = tmp_path / INJECT_DIR / "smart3"
    shutil.copytree(REPO / "generated" / "smart3", robot)
    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    doc["robot"] = str(robot)
    sc = tmp_path / f"{INJECT_NAME}.yaml"
    sc.write_text(yaml.safe_dump(doc))
    out = tmp_path / "fc"
    assert forcectrl_main(["export-c", str(sc), "--out", str(out)]) == 0
    for f in ("fc_core.c", "fc_controller.c"):
        proc = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Wno-unused-parameter",
                               "-pedantic", "-Werror", "-c", str(out / f), "-o",
                               str(tmp_path / f"{f}.o")], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
    probe = tmp_path / "probe.c"
    probe.write_text('#include "fc_controller.h"\nint x = FC_INJECTED;\n')
    proc = subprocess.run([cc, "-std=c99", "-I", str(out), "-c", str(probe), "-o",
                           str(tmp_path / "probe.o")], capture_output=True, text=True)
    assert proc.returncode != 0 and "FC_INJECTED" in proc.stderr
    proc = subprocess.run([mk, "-C", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert not list(tmp_path.rglob("PWNED")) and not Path("PWNED").exists()
    for f in ("fc_config.h", "fc_scenario.h", "Makefile", "CMakeLists.txt"):
        text = (out / f).read_text()
        assert "$(shell" not in text and "FC_INJECTED" not in text and "*/ #" not in text


def test_c_api_null_arguments_get_fc_err_param(tmp_path):
    cc = shutil.which("gcc")
    if cc is None:
        pytest.skip("needs gcc")
    out = tmp_path / "fc"
    assert forcectrl_main(["export-c", "paper_adaptive", "--out", str(out)]) == 0
    main = tmp_path / "null.c"
    main.write_text(r'''
#include <stdio.h>
#include <string.h>
#include "fc_controller.h"
#include "fc_scenario.h"
int main(void) {
    fc_controller c; fc_params p = FC_SCENARIO_PARAMS_INIT; fc_inputs in; fc_outputs o;
    int bad = 0;
    memset(&c, 0, sizeof c); memset(&in, 0, sizeof in);
    bad += fc_init(NULL, &p) != FC_ERR_PARAM;
    bad += fc_init(&c, NULL) != FC_ERR_PARAM;
    bad += strcmp(fc_param_error(NULL), "NULL") != 0;
    bad += fc_init(&c, &p) != FC_OK;
    bad += fc_step(NULL, &in, &o) != FC_ERR_PARAM;
    bad += fc_step(&c, NULL, &o) != FC_ERR_PARAM;
    bad += fc_step(&c, &in, NULL) != FC_ERR_PARAM;
    bad += fc_step(&c, &in, &o) != FC_OK;
    printf("%d\n", bad);
    return bad;
}
''')
    exe = tmp_path / "null"
    proc = subprocess.run([cc, "-std=c99", "-g", "-fsanitize=address,undefined",
                           "-fno-sanitize-recover=all", "-I", str(out), str(main),
                           str(out / "fc_core.c"), str(out / "fc_controller.c"), "-lm", "-o",
                           str(exe)], capture_output=True, text=True)
    if proc.returncode != 0 and "sanitize" in proc.stderr:
        proc = subprocess.run([cc, "-std=c99", "-I", str(out), str(main), str(out / "fc_core.c"),
                               str(out / "fc_controller.c"), "-lm", "-o", str(exe)],
                              capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and run.stdout.strip() == "0", (run.stdout, run.stderr)


# ------------------------------------------------------------------ hangs and memory
def test_fifo_marker_in_out_does_not_block(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    os.mkfifo(out / MARKER)
    sc = _short(tmp_path)
    for extra in ([], ["--force"]):
        err = _one_line_exit(_run([*CLI, "simulate", str(sc), "--out", str(out), *extra],
                                  timeout=60))
        assert MARKER in err


@pytest.mark.parametrize("kind", ["fifo", "dev_zero"])
def test_manifest_that_is_not_a_file_does_not_block(tmp_path, kind):
    folder = tmp_path / "smart3"
    shutil.copytree(REPO / "generated" / "smart3", folder)
    (folder / "manifest.json").unlink()
    if kind == "fifo":
        os.mkfifo(folder / "manifest.json")
    else:
        (folder / "manifest.json").symlink_to("/dev/zero")
    err = _one_line_exit(_run([*CLI, "info", str(folder)], timeout=60))
    assert "not a regular file" in err
    with pytest.raises(ModelError, match="not a regular file"):
        load_model(folder)


def test_huge_sweep_grid_is_refused_before_it_is_built(tmp_path):
    t0 = time.time()
    proc = _run([*MEASURED, "sweep", "paper_adaptive", "--vary", "stiffness=1000:2000:1000",
                 "--vary", "gamma=1e-5:1e-4:1000", "--vary", "kP=1000:3000:1000",
                 "--out", str(tmp_path / "s")], timeout=60)
    err = _one_line_exit(proc)
    assert "1e+09 runs" in err and "at most 100000" in err
    assert time.time() - t0 < 30
    assert int(err.rsplit("MAXRSS ", 1)[1].split()[0]) < 2 * 2**20  # KiB: 2 GB
    assert not (tmp_path / "s").exists()


def test_delays_past_the_buffer_bound_are_refused(tmp_path, capsys):
    sc = _short(tmp_path, plant__force_delay=1000, plant__position_delay=1000)
    assert forcectrl_main(["simulate", str(sc), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "plant.position_delay" in err and "at most 1500" in err
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ damaged folders and caches
def _edited(tmp_path: Path, edit) -> Path:
    folder = tmp_path / "smart3"
    shutil.copytree(REPO / "generated" / "smart3", folder)
    m = json.loads((folder / "manifest.json").read_text())
    edit(m)
    (folder / "manifest.json").write_text(json.dumps(m, indent=2, sort_keys=True) + "\n")
    return folder


@pytest.mark.parametrize("edit", [
    lambda m: m["functions"]["J"].update(symbol="smart3_B"),
    lambda m: m.update(gravity=[0, 0, -0.81]),
    lambda m: m["controller"]["laws"].__setitem__(2, "adaptivf"),
], ids=["symbol", "gravity", "controller-key"])
def test_edited_manifest_never_loads(tmp_path, capsys, edit):
    folder = _edited(tmp_path, edit)
    with pytest.raises(ModelError, match="damaged or edited"):
        load_model(folder)
    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    doc["robot"] = str(folder)
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(doc))
    for argv in (["simulate", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "o")],
                 ["export-c", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "e")]):
        assert forcectrl_main(argv) == 2
        assert "damaged or edited" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() and not (tmp_path / "e").exists()


def test_resealed_manifest_with_a_wrong_controller_key_is_a_model_error(tmp_path, capsys):
    """A hand-edited manifest that was resealed still gets a message, not a KeyError."""
    folder = _edited(tmp_path, lambda m: m["functions"].__setitem__(
        "controller_adaptivf", m["functions"].pop("controller_adaptive")))
    m = json.loads((folder / "manifest.json").read_text())
    (folder / "manifest.json").write_text(json.dumps(seal(m), indent=2, sort_keys=True))
    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    doc["robot"] = str(folder)
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(doc))
    code = forcectrl_main(["simulate", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and ("controller_adaptive" in err), err


def test_unreadable_serialized_function_is_a_model_error(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "smart3"
    shutil.copytree(REPO / "generated" / "smart3", folder)
    import forcectrl.model.locate as fm  # where a model file is hashed

    real = fm.file_sha256

    def denied(path):
        if Path(path).name == "B.casadi":
            raise PermissionError(13, "Permission denied", str(path))
        return real(path)

    monkeypatch.setattr(fm, "file_sha256", denied)
    assert forcectrl_main(["info", str(folder)]) == 2
    assert "B.casadi cannot be read (Permission denied)" in capsys.readouterr().err


# ------------------------------------------------------------------ tracebacks instead of answers
def _dh(tmp_path: Path, name: str, joints: list[dict], tool=(0.0, 0.0, 0.0)) -> Path:
    doc = {"name": name, "convention": "standard", "gravity": [0, 0, -9.81], "tool": list(tool),
           "joints": joints}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _joint(**kw) -> dict:
    return {"type": "revolute", "a": 0.0, "alpha": 0.0, "d": 0.0, "theta": 0.0, "mass": 1.0,
            "com": [0.0, 0.0, 0.0], "inertia": [0.01, 0.01, 0.01, 0, 0, 0]} | kw


@pytest.mark.parametrize("joint", [{}, {"type": "prismatic"}], ids=["revolute-a-d-alpha-0",
                                                                      "all-prismatic"])
def test_degenerate_arm_is_refused_with_the_reason(tmp_path, capsys, joint):
    spec = _dh(tmp_path, "deg", [_joint(**joint) for _ in range(3)])
    assert modelgen_main(["generate", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "deg.yaml: joints: the tool Jacobian J has rank" in err and "singular" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, needle", [
    (["--set", "max_condition=1e300"], "controller.max_condition: must be 1"),
    (["--out", "DANGLING"], "symbolic link to nothing"),
    (["--out", "x" * 300], "the folder name has 300 bytes"),
], ids=["max_condition", "dangling-out", "long-out"])
def test_simulate_refusals_are_one_line(tmp_path, monkeypatch, capsys, argv, needle):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "DANGLING").symlink_to(tmp_path / "nowhere")
    argv = [*argv, "--out", "o"] if "--out" not in argv else argv
    t0 = time.process_time()
    assert forcectrl_main(["simulate", str(_short(tmp_path)), *argv]) == 2
    assert needle in capsys.readouterr().err
    assert time.process_time() - t0 < 20
    assert not (tmp_path / "nowhere").exists()


def test_self_referencing_override_is_a_scenario_error():
    sc = load_scenario("paper_adaptive")
    loop: list = []
    loop.append(loop)
    with pytest.raises(ScenarioError, match="nested deeper than 32 levels"):
        sc.with_overrides(**{"start.point": loop})


@pytest.mark.parametrize("vary, needle", [
    (["--vary", "gamma=1e-5,2e-5", "--vary", "stiffness=1000,2000,3000", "--mode", "zip"],
     "zip mode: every field needs as many values"),
    (["--vary", "stiffness=1,,2"], "value 2 of the list is empty"),
    (["--vary", "gamma=1e-5,2e-5", "--scheduler", "tls://127.0.0.1:1"], "no Dask scheduler"),
    (["--vary", "gamma=1e-5,2e-5", "--scheduler", "ucx://127.0.0.1:1"], "no Dask scheduler"),
], ids=["zip-unequal", "empty-value", "tls", "ucx"])
def test_sweep_refusals_are_exit_2(tmp_path, capsys, vary, needle):
    assert forcectrl_main(["sweep", str(_short(tmp_path)), *vary, "--out",
                           str(tmp_path / "s"), "--quiet"]) == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_sweep_over_a_law_with_a_bogus_value_keeps_its_results(tmp_path):
    out = tmp_path / "s"
    sc = _short(tmp_path, simulation__duration=4.0)
    assert forcectrl_main(["sweep", str(sc), "--vary", "law=adaptive,bogus", "--out", str(out),
                           "--quiet"]) == 0
    import pandas as pd

    df = pd.read_parquet(out / "results.parquet")
    assert df["status"].tolist() == ["ok", "invalid"]
    assert (out / "force_rms_error.png").read_bytes()[:4] == b"\x89PNG"


def test_mixed_kinds_in_a_varied_field_are_written(tmp_path):
    out = tmp_path / "s"
    assert forcectrl_main(["sweep", str(_short(tmp_path)), "--vary", "stiffness=5000,abc",
                           "--out", str(out), "--quiet"]) == 0
    import pandas as pd

    assert pd.read_parquet(out / "results.parquet")["stiffness"].tolist() == ["5000", "abc"]


# ------------------------------------------------------------------ silently wrong models
def test_huge_dh_angle_is_refused(tmp_path, capsys):
    spec = _dh(tmp_path, "big", [_joint(a=0.3, theta=1e17), _joint(a=0.3, alpha="pi/2"),
                                 _joint(a=0.2)])
    assert modelgen_main(["validate", str(spec)]) == 2
    assert "joints[0].theta: 1e+17 rad is beyond the 100 rad" in capsys.readouterr().err


def _urdf(tmp_path: Path, name: str, middle: str, axis: str = "0 0 1",
          origin2: str = '<origin xyz="0.3 0 0" rpy="0 0 0"/>') -> Path:
    inertial = ('<inertial><mass value="1"/><origin xyz="0.1 0.02 0.03"/>'
                '<inertia ixx="0.02" iyy="0.03" izz="0.04" ixy="0.001" ixz="0" iyz="0"/>'
                '</inertial>')
    text = f'''<robot name="{name}">
  <link name="base"/>
  <link name="l1">{inertial}</link>
  {middle}
  <link name="l2">{inertial}</link>
  <link name="l3">{inertial}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="{axis}"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="m_last"/><child link="l2"/>{origin2}
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.25 0 0.05"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <link name="tool"/>
  <joint name="tool_joint" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0.1 0 0.02" rpy="0 0.3 0"/></joint>
</robot>'''
    path = tmp_path / f"{name}.urdf"
    path.write_text(text)
    return path


def _fixed_chain(k: int, roll: float) -> str:
    """k fixed joints from l1 to m_last, each turning by ``roll`` about x."""
    out, parent = [], "l1"
    for i in range(k):
        child = "m_last" if i == k - 1 else f"m{i}"
        out.append(f'<link name="{child}"/><joint name="f{i}" type="fixed"><parent '
                   f'link="{parent}"/><child link="{child}"/><origin xyz="0 0 0.01" '
                   f'rpy="{roll!r} 0 0"/></joint>')
        parent = child
    return "\n".join(out)


@pytest.mark.parametrize("k", [20, 300])
def test_many_small_fixed_rotations_compose_exactly(tmp_path, k):
    many = _urdf(tmp_path, f"many{k}", _fixed_chain(k, 0.001))
    one = tmp_path / "one.urdf"
    y, z = -float(_offset_y(k)), float(_offset_z(k))
    text = _urdf(tmp_path, "one", "").read_text().replace(
        '<link name="l2">', f'<link name="m_last"/><joint name="f" type="fixed"><parent '
        f'link="l1"/><child link="m_last"/><origin xyz="0 {y!r} {z!r}" '
        f'rpy="{0.001 * k!r} 0 0"/></joint><link name="l2">', 1)
    one.write_text(text)
    models = []
    for path in (many, one):
        out = tmp_path / f"g-{path.stem}"
        generate(load_robot(path), out)
        models.append(load_model(out, backend="serialized"))
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-2, 2, 3)
        for term in ("B", "g", "fk"):
            a, b = getattr(models[0], term)(q), getattr(models[1], term)(q)
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12), term


def _offset_y(k: int) -> float:
    """The y of the end of k steps of 0.01 m along z, each frame turned by 0.001 about x."""
    return sum(0.01 * np.sin(0.001 * i) for i in range(k))


def _offset_z(k: int) -> float:
    return sum(0.01 * np.cos(0.001 * i) for i in range(k))


def test_huge_urdf_rpy_is_refused_and_huge_axis_is_normalized(tmp_path, capsys):
    bad = _urdf(tmp_path, "rpy", _fixed_chain(1, 0.0),
                origin2='<origin xyz="0.3 0 0" rpy="0 0 1e13"/>')
    assert modelgen_main(["validate", str(bad)]) == 2
    assert "rpy: 1e+13 rad is beyond the 100 rad" in capsys.readouterr().err
    ok = _urdf(tmp_path, "axis", _fixed_chain(1, 0.0), axis="1e200 0 1e200")
    out = tmp_path / "g"
    assert modelgen_main(["generate", str(ok), "--out", str(out)]) == 0
    m = load_model(out, backend="serialized")
    _assert_j_is_dfk(m, np.random.default_rng(2))


def _assert_j_is_dfk(m, rng, states: int = 10) -> None:
    """J equals the central finite-difference derivative of fk."""
    h = 1e-6
    for _ in range(states):
        q = rng.uniform(-2, 2, m.n)
        fd = np.column_stack([(m.fk(q + h * e) - m.fk(q - h * e)) / (2 * h)
                              for e in np.eye(m.n)])
        assert np.allclose(m.J(q), fd, rtol=1e-6, atol=1e-7)


@pytest.mark.slow
def test_every_angle_keeps_fk_consistent_with_j_or_is_refused(tmp_path):
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    angle = st.one_of(st.floats(-120, 120), st.sampled_from([1e3, -1e17, 1e300, 2 * np.pi]))

    @settings(max_examples=12, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(theta=angle, alpha=angle)
    def check(theta, alpha):
        spec = _dh(tmp_path, "prop", [_joint(a=0.3, theta=theta), _joint(a=0.3, alpha=alpha),
                                      _joint(a=0.2, d=0.1)], tool=(0.05, 0, 0))
        out = tmp_path / f"p{abs(hash((theta, alpha)))}"
        try:
            generate(load_robot(spec), out)
        except SpecError as exc:
            assert abs(theta) > 100 or abs(alpha) > 100 or "rank" in str(exc), str(exc)
            return
        assert abs(theta) <= 100 and abs(alpha) <= 100
        _assert_j_is_dfk(load_model(out, backend="serialized"), np.random.default_rng(0), 3)

    check()


@pytest.mark.slow
def test_hostile_names_never_reach_code(tmp_path):
    """Names and paths with ``*/``, newlines, quotes and unicode through export-c compile
    with -Werror and leave nothing for make to run; modelgen refuses them as robot names."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    cc, mk = shutil.which("gcc"), shutil.which("make")
    if cc is None or mk is None:
        pytest.skip("needs gcc and make")
    parts = st.sampled_from(["*/", "/*", "\n", '"', "'", "\\", "$(shell touch PWNED)", "#",
                             "é", "??=", "%s", " ", "\r", "`x`", "${X}"])
    name = st.lists(parts, min_size=1, max_size=5).map("".join).filter(
        lambda s: "/" not in s and s.strip(". ") and len(s.encode()) < 200)

    @settings(max_examples=4, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(text=name)
    def check(text):
        assert modelgen_main(["validate", str(REPO / "modelgen/robots/ur5.urdf"), "--name",
                              text]) == 2
        sc = tmp_path / f"a{text}.yaml"
        sc.write_text(shipped_scenario_path("paper_adaptive").read_text())
        out = tmp_path / "fc"
        assert forcectrl_main(["export-c", str(sc), "--out", str(out), "--force"]) == 0
        for f in ("fc_core.c", "fc_controller.c"):
            proc = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-pedantic",
                                   "-Wno-unused-parameter", "-Werror", "-c", str(out / f),
                                   "-o", str(tmp_path / "x.o")], capture_output=True, text=True)
            assert proc.returncode == 0, proc.stderr
        proc = subprocess.run([mk, "-C", str(out), "-n"], capture_output=True, text=True)
        assert proc.returncode == 0 and "PWNED" not in proc.stdout, proc.stdout
        assert not list(tmp_path.rglob("PWNED"))
        sc.unlink()

    check()
