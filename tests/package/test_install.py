"""A normal install: a wheel built from the checkout, installed into a fresh virtual
environment in a folder outside the clone, runs the main job and a user's own robot."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest
import yaml

from tests.helpers import REPO


def _run(cmd, cwd, env, ok=True):
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True,
                          text=True, check=False)
    if ok:
        assert proc.returncode == 0, f"{cmd}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.mark.slow
def test_wheel_in_fresh_venv_outside_the_clone(tmp_path):
    # build from a copy of the sources: setuptools writes its build tree beside them, and
    # nothing may land in the checkout
    src = tmp_path / "src"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "out", "__pycache__", "*.egg-info", ".pytest_cache",
        ".ruff_cache"))
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "build", "--wheel", "--outdir", dist, src], tmp_path,
         dict(os.environ))
    (wheel,) = dist.glob("forcectrl-*.whl")
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    bindir = env_dir / "bin"
    home, work = tmp_path / "home", tmp_path / "work"
    home.mkdir()
    work.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("FORCECTRL_CACHE", "FORCECTRL_GENERATED", "PYTHONPATH", "VIRTUAL_ENV",
                        "XDG_CACHE_HOME")}
    env.update(HOME=str(home), PATH=f"{bindir}{os.pathsep}{env['PATH']}", MPLBACKEND="Agg")
    _run([bindir / "pip", "install", "-q", wheel], work, env)
    site = Path(_run([bindir / "python", "-c", "import forcectrl, sys; "
                      "print(forcectrl.__file__)"], work, env).stdout.strip()).parent
    assert (site / "generated" / "smart3" / "manifest.json").is_file()  # shipped inside
    before = sorted(p.relative_to(site.parent) for p in site.parent.rglob("*"))

    # the main job on the shipped defaults
    _run([bindir / "forcectrl", "paper"], work, env)
    assert (work / "out" / "paper" / "paper_comparison.png").is_file()
    assert list((home / ".cache" / "forcectrl" / "models").glob("smart3-*/lib.so"))

    # a user's own robot: generated into ./generated, then simulated
    text = (REPO / "modelgen" / "robots" / "smart3.yaml").read_text()
    (work / "myarm.yaml").write_text(text.replace("name: smart3", "name: myarm"))
    _run([bindir / "modelgen", "generate", "myarm.yaml"], work, env)
    assert (work / "generated" / "myarm" / "manifest.json").is_file()
    doc = yaml.safe_load((REPO / "src" / "forcectrl" / "scenarios" / "paper_adaptive.yaml")
                         .read_text())
    doc["robot"] = "myarm"
    doc["simulation"]["duration"] = 0.5
    (work / "mine.yaml").write_text(yaml.safe_dump(doc))
    sim = _run([bindir / "forcectrl", "simulate", "mine.yaml", "--out", "res"], work, env)
    assert (work / "res" / "metrics.json").is_file(), sim.stdout
    # identification with the installed tool: excite, a simulated log, identify (cvxpy and
    # Clarabel came with the package), and the identified spec regenerates
    _run([bindir / "forcectrl", "excite", "myarm", "--iterations", "2", "--period", "4",
          "--simulate", "smart3", "--out", "exc"], work, env)
    _run([bindir / "forcectrl", "identify", "myarm", "exc/log.csv", "--out", "idf"], work, env)
    _run([bindir / "modelgen", "generate", "idf/identified.yaml"], work, env)
    assert (work / "generated" / "myarm_identified" / "manifest.json").is_file()
    # a changed spec: the run says the model is older than its spec, and how to fix it
    (work / "myarm.yaml").write_text(text.replace("name: smart3", "name: myarm")
                                     .replace("mass: 40.0", "mass: 41.0"))
    sim = _run([bindir / "forcectrl", "simulate", "mine.yaml", "--out", "res"], work, env)
    assert "older than its spec" in sim.stderr and "modelgen generate myarm.yaml" in sim.stderr

    # nothing was written into the installation
    assert sorted(p.relative_to(site.parent) for p in site.parent.rglob("*")
                  if "__pycache__" not in p.parts) == [
        p for p in before if "__pycache__" not in p.parts]
