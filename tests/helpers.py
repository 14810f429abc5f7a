"""Shared helpers of the tests: the repository's paths, the shipped and test robots, a
scenario refused as the CLI refuses it, vendor URDFs, random states, spec variants."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from modelgen.spec import shipped_spec_path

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
