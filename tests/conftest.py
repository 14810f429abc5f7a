"""Shared fixtures: specs, derived models and random states."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from modelgen.spec import load_spec, shipped_spec_path

# compiled libraries of the test session go to a cache of its own, never the user's (set
# before forcectrl is used; notebooks run in kernels that inherit the environment)
# FORCECTRL_TEST_CACHE=DIR opts into a persistent one for local runs (a second run then
# compiles nothing); CI leaves it unset and starts from nothing
_KEEP = os.environ.get("FORCECTRL_TEST_CACHE")
_CACHE = _KEEP or tempfile.mkdtemp(prefix="forcectrl-test-cache-")
os.environ["FORCECTRL_CACHE"] = _CACHE
if not _KEEP:
    atexit.register(shutil.rmtree, _CACHE, True)

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
SHIPPED = ["panda", "planar2r", "puma3", "puma560", "smart3", "ur5"]
#: the shipped robots given by a URDF (their spec names it; load them with load_robot)
SHIPPED_URDF = ["ur5"]
TEST_SPECS = {"rprr_modified": TESTS / "specs" / "rprr_modified.yaml",
              "arm7_standard": TESTS / "specs" / "arm7_standard.yaml",
              "so101_like": TESTS / "specs" / "so101_like.yaml",
              **{f"dense{n}": TESTS / "specs" / f"dense{n}.yaml" for n in (3, 5, 6, 7)}}


def assert_scenario_refused(doc: dict, field: str, reason: str, tmp_path: Path,
                            capsys: pytest.CaptureFixture) -> None:
    """``forcectrl simulate`` of the scenario ``doc`` exits 2 naming the file, ``field`` and
    ``reason``, and writes nothing."""
    import yaml

    from forcectrl.cli.commands import main

    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    assert main(["simulate", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"bad.yaml: {field}: " in err and reason in err, err
    assert not out.exists()


def example_robot_data(rel: str) -> Path:
    """A file of the example-robot-data package's robots/ folder (a test dependency), e.g.
    ``ur_description/urdf/ur5_robot.urdf``."""
    import importlib.metadata

    dist = importlib.metadata.distribution("example-robot-data")
    for f in dist.files or ():
        if str(f).replace("\\", "/").endswith("robots/" + rel):
            return Path(dist.locate_file(f))
    raise FileNotFoundError(f"example-robot-data has no robots/{rel}")


def spec_path(name: str) -> Path:
    """Path of a shipped or test robot spec."""
    return TEST_SPECS[name] if name in TEST_SPECS else shipped_spec_path(name)


def random_states(n: int, count: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """(q, qd) pairs: angles over the full circle, velocities up to 3 rad/s."""
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-np.pi, np.pi, n), rng.uniform(-3, 3, n)) for _ in range(count)]


@pytest.fixture(scope="session")
def test_arms(tmp_path_factory):
    """Generated folders of the test arms (TEST_SPECS), made on first use, shared by the
    session."""
    from modelgen.emit import generate
    from modelgen.robot import load_robot

    made: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in made:
            out = tmp_path_factory.mktemp(name) / name
            generate(load_robot(spec_path(name)), out)
            made[name] = out
        return made[name]

    return get


@pytest.fixture(scope="session")
def specs():
    return {name: load_spec(spec_path(name)) for name in [*SHIPPED, *TEST_SPECS]
            if name not in SHIPPED_URDF}


def smart3_variant(root: Path, name: str, edit, duration: float) -> Path:
    """A scenario file running the paper's task on smart3 with its spec edited by
    ``edit(doc)``, generated as ``name`` into ``root``."""
    import yaml

    from forcectrl.closedloop.scenario import shipped_scenario_path
    from modelgen.emit import generate
    from modelgen.robot import load_robot

    doc = yaml.safe_load(shipped_spec_path("smart3").read_text())
    doc["name"] = name
    edit(doc)
    spec = root / f"{name}.yaml"
    spec.write_text(yaml.safe_dump(doc))
    generate(load_robot(spec), root / name)
    sc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    sc["robot"] = str(root / name)
    sc["simulation"]["duration"] = duration
    path = root / "sc.yaml"
    path.write_text(yaml.safe_dump(sc))
    return path


def _missing(marker: str) -> str | None:
    """Why the tests marked ``marker`` cannot run here, or None when they can."""
    import importlib.util
    import shutil

    if marker == "needs_cc":
        return None if (shutil.which("cc") or shutil.which("gcc")) else "no C compiler (gcc)"
    if marker == "needs_arm":
        tools = ("arm-none-eabi-gcc", "qemu-system-arm")
        gone = [t for t in tools if shutil.which(t) is None]
        return (f"{', '.join(gone)} missing: apt-get install gcc-arm-none-eabi "
                f"libnewlib-arm-none-eabi qemu-system-arm") if gone else None
    if marker == "needs_mujoco":
        return None if importlib.util.find_spec("mujoco") else "the mujoco wheel is missing"
    return None


def pytest_collection_modifyitems(config, items):
    """Tests marked ``needs_cc``, ``needs_arm`` or ``needs_mujoco`` skip, saying why, where
    the tool is missing."""
    for item in items:
        for name in ("needs_cc", "needs_arm", "needs_mujoco"):
            if item.get_closest_marker(name) is not None:
                why = _missing(name)
                if why is not None:
                    item.add_marker(pytest.mark.skip(reason=why))
