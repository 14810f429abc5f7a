"""forcectrl.load_model refuses missing, corrupt and stale generated folders."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import forcectrl.model as fm
from forcectrl import ModelError, load_model
from tests.conftest import REPO


@pytest.fixture
def fake_repo(tmp_path, monkeypatch):
    """A copy of generated/smart3 and its spec in a temporary repository layout."""
    shutil.copytree(REPO / "generated" / "smart3", tmp_path / "generated" / "smart3")
    (tmp_path / "modelgen" / "robots").mkdir(parents=True)
    shutil.copy(REPO / "modelgen" / "robots" / "smart3.yaml", tmp_path / "modelgen" / "robots")
    monkeypatch.setattr(fm, "REPO_ROOT", tmp_path)
    monkeypatch.setenv("FORCECTRL_GENERATED", str(tmp_path / "generated"))
    monkeypatch.setenv("FORCECTRL_BUILD", str(tmp_path / "build"))
    return tmp_path


def test_loads_fresh_copy(fake_repo):
    m = load_model("smart3")
    assert m.n == 3 and m.name == "smart3"
    assert m.fk([0, 0, 0]).shape == (3,)
    if m.backend == "compiled":
        assert m.library.parent == fake_repo / "build" / "smart3"


def test_stale_spec_is_refused(fake_repo):
    spec = fake_repo / "modelgen" / "robots" / "smart3.yaml"
    spec.write_text(spec.read_text().replace("mass: 40.0", "mass: 41.0"))
    with pytest.raises(ModelError, match=r"stale.*modelgen generate modelgen/robots/smart3.yaml"):
        load_model("smart3")


def test_changed_generator_is_refused(fake_repo):
    for f in (REPO / "modelgen").glob("*.py"):
        shutil.copy(f, fake_repo / "modelgen")
    load_model("smart3")  # the same generator: fresh
    src = fake_repo / "modelgen" / "dynamics.py"
    src.write_text(src.read_text() + "\n# changed\n")
    with pytest.raises(ModelError, match=r"stale: modelgen/dynamics.py changed.*modelgen "
                                          r"generate modelgen/robots/smart3.yaml"):
        load_model("smart3")
    src.unlink()
    with pytest.raises(ModelError, match=r"stale: modelgen/dynamics.py"):
        load_model("smart3")


@pytest.mark.parametrize("victim", ["B.casadi", "smart3_model.c", "spec.yaml"])
def test_missing_or_corrupt_file_is_refused(fake_repo, victim):
    path = fake_repo / "generated" / "smart3" / victim
    path.write_bytes(path.read_bytes()[:-10] + b"0123456789")
    with pytest.raises(ModelError, match=f"{victim} is corrupt.*modelgen generate"):
        load_model("smart3")
    path.unlink()
    with pytest.raises(ModelError, match=f"{victim} is missing.*modelgen generate"):
        load_model("smart3")


def test_missing_or_broken_manifest(fake_repo):
    manifest = fake_repo / "generated" / "smart3" / "manifest.json"
    manifest.write_text("{not json")
    with pytest.raises(ModelError, match="unreadable.*modelgen generate"):
        load_model("smart3")
    manifest.unlink()
    with pytest.raises(ModelError, match="manifest.json is missing"):
        load_model("smart3")
    with pytest.raises(ModelError, match="no generated model"):
        load_model("nosuchrobot")


def test_other_casadi_version_is_refused(fake_repo):
    manifest = fake_repo / "generated" / "smart3" / "manifest.json"
    data = json.loads(manifest.read_text())
    data["casadi_version"] = "3.1.0"
    manifest.write_text(json.dumps(data))
    with pytest.raises(ModelError, match="CasADi 3.1.0"):
        load_model("smart3")


def test_changed_c_is_rebuilt(fake_repo):
    if fm._compiler() is None:
        pytest.skip("no C compiler")
    first = load_model("smart3", backend="compiled").library
    src = fake_repo / "generated" / "smart3" / "smart3_model.c"
    lib = fm.compile_library(src, "smart3")
    assert lib == first
    src.write_text(src.read_text() + "\n/* changed */\n")
    assert fm.compile_library(src, "smart3") != first


def test_serialized_backend_without_compiler(fake_repo, monkeypatch):
    monkeypatch.setattr(fm, "_compiler", lambda: None)
    m = load_model("smart3")
    assert m.backend == "serialized" and m.library is None
    with pytest.raises(ModelError, match="no C compiler"):
        load_model("smart3", backend="compiled")
    np.testing.assert_allclose(m.g([0.1, 0.2, 0.3]), load_model("smart3").g([0.1, 0.2, 0.3]))
