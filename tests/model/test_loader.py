"""forcectrl.load_model: lookup order; missing, corrupt, damaged and stale folders refused."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest

import forcectrl.model.cache as fcache
import forcectrl.model.loader as fm
import forcectrl.model.locate as fl
from forcectrl import ModelError, load_model
from forcectrl.cli.commands import main as forcectrl_main
from forcectrl.io.integrity import seal
from forcectrl.model.loader import StaleSpecWarning
from modelgen.cli import main as modelgen_main
from tests.helpers import REPO


@pytest.fixture
def fake_repo(tmp_path, monkeypatch):
    """A copy of generated/smart3, its spec and the generator in a temporary shipped layout."""
    shutil.copytree(REPO / "generated" / "smart3", tmp_path / "generated" / "smart3")
    (tmp_path / "modelgen" / "robots").mkdir(parents=True)
    shutil.copy(REPO / "modelgen" / "robots" / "smart3.yaml", tmp_path / "modelgen" / "robots")
    for f in (REPO / "modelgen").glob("*.py"):
        shutil.copy(f, tmp_path / "modelgen")
    for mod in (fm, fl):  # the loader uses them, and the lookup and staleness checks
        monkeypatch.setattr(mod, "shipped_root", lambda: tmp_path / "generated")
        monkeypatch.setattr(mod, "_modelgen_dir", lambda: tmp_path / "modelgen")
    shutil.copytree(REPO / "src" / "forcectrl", tmp_path / "forcectrl",
                    ignore=shutil.ignore_patterns("__pycache__", "scenarios", "embedded"))
    for mod in (fm, fl):
        monkeypatch.setattr(mod, "_runtime_dir", lambda: tmp_path / "forcectrl")
    monkeypatch.delenv("FORCECTRL_GENERATED", raising=False)
    monkeypatch.setenv("FORCECTRL_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path / "modelgen")  # no ./generated here
    return tmp_path


def _manifest(folder):
    return json.loads((folder / "manifest.json").read_text())


def test_loads_fresh_copy(fake_repo):
    m = load_model("smart3")
    assert m.n == 3 and m.name == "smart3"
    assert m.folder == fake_repo / "generated" / "smart3"
    assert m.fk([0, 0, 0]).shape == (3,)
    if m.backend == "compiled":
        assert m.library.parent.parent == fake_repo / "cache" / "models"
        assert (m.library.parent / "record.json").is_file()  # the entry: library and record


def test_a_change_to_a_runtime_module_generation_runs_marks_shipped_folders_stale(fake_repo):
    """forcectrl.symbolic.linalg (spd_solve) shapes the generated B solve: a change there is
    a stale model, as a change to modelgen is; a runtime module generation never runs (the
    plant, the loader, the sweeps) is not."""
    load_model("smart3", backend="serialized")
    sources = _manifest(fake_repo / "generated" / "smart3")["generator"]["sources"]
    assert {"forcectrl/symbolic/linalg.py", "forcectrl/symbolic/layout.py",
            "forcectrl/symbolic/orientation.py"} <= set(sources)
    for free in ("sweeps.py", "closedloop/plant.py", "closedloop/controller.py",
                 "model/loader.py"):
        assert f"forcectrl/{free}" not in sources
        edited = fake_repo / "forcectrl" / free
        edited.write_text(edited.read_text() + "\n# edited\n")
        load_model("smart3", backend="serialized")
    linalg = fake_repo / "forcectrl" / "symbolic" / "linalg.py"
    linalg.write_text(linalg.read_text() + "\n# edited\n")
    with pytest.raises(ModelError, match=r"stale: forcectrl/symbolic/linalg.py changed since "
                                         r"it was generated \(generation runs it\).*modelgen "
                                         r"generate"):
        load_model("smart3", backend="serialized")


def test_stale_shipped_spec_is_refused(fake_repo):
    spec = fake_repo / "modelgen" / "robots" / "smart3.yaml"
    spec.write_text(spec.read_text().replace("mass: 40.0", "mass: 41.0"))
    with pytest.raises(ModelError, match=r"stale.*modelgen generate \S*smart3.yaml"):
        load_model("smart3")


def test_changed_generator_is_refused(fake_repo):
    load_model("smart3")  # the same generator: fresh
    src = fake_repo / "modelgen" / "dynamics.py"
    src.write_text(src.read_text() + "\n# changed\n")
    with pytest.raises(ModelError, match=r"stale: modelgen/dynamics.py changed.*modelgen "
                                          r"generate \S*smart3.yaml"):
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
    with pytest.raises(ModelError, match="not JSON.*modelgen generate"):
        load_model("smart3")
    manifest.unlink()
    with pytest.raises(ModelError, match="manifest.json is missing"):
        load_model("smart3")
    with pytest.raises(ModelError, match=r"no generated model 'nosuchrobot' in .*generate it"):
        load_model("nosuchrobot")


#: (field path, value or DELETE): every one must be refused naming the field
DELETE = object()
_DAMAGE = [
    ("robot", DELETE), ("robot", 3), ("robot", "Bad Name"),
    ("n", DELETE), ("n", 2), ("n", "3"), ("n", True), ("n", 10**9),
    ("functions", DELETE), ("functions", []), ("functions", {}),
    ("functions.B", DELETE), ("functions.B.symbol", DELETE), ("functions.B.symbol", 7),
    ("functions.B.serialized", "../../etc/passwd"), ("functions.B.inputs", [[3, 1]]),
    ("functions.B.outputs", [{"name": "B", "shape": [2, 2]}]), ("functions.C.op_count", -1),
    ("spec", "x"), ("spec", DELETE), ("spec.sha256", "abc"), ("spec.path", DELETE),
    ("files", DELETE), ("files", []), ("files", {}), ("files.B.casadi", DELETE),
    ("files.smart3_model.c", DELETE), ("files.spec.yaml", 5),
    ("c", DELETE), ("c.source", "/etc/hostname"), ("generator", DELETE),
    ("generator.sources", "x"), ("casadi_version", DELETE), ("controller", DELETE),
    ("controller", {"laws": 1}),
]


def _set(doc, path, value):
    keys = path.split(".")
    # file names contain dots: join the tail back for the 'files' mapping
    if keys[0] == "files" and len(keys) > 1:
        keys = ["files", ".".join(keys[1:])]
    node = doc
    for k in keys[:-1]:
        node = node[k]
    if value is DELETE:
        node.pop(keys[-1], None)
    else:
        node[keys[-1]] = value


@pytest.mark.parametrize(("field", "value"), _DAMAGE, ids=[
    f"{f}={'DELETE' if v is DELETE else repr(v)}"[:40] for f, v in _DAMAGE])
def test_damaged_manifest_field_is_named(fake_repo, field, value):
    folder = fake_repo / "generated" / "smart3"
    doc = _manifest(folder)
    _set(doc, field, value)
    # resealed, as a hand edit that recomputed the hash would be: the field itself is named
    (folder / "manifest.json").write_text(json.dumps(seal(doc)))
    with pytest.raises(ModelError) as err:
        load_model("smart3")
    msg = str(err.value)
    named = field.split(".")[0] if field.startswith("files.") is False else "files"
    assert "manifest.json" in msg and named in msg and "modelgen generate" in msg, msg


def test_lookup_order_env_then_cwd_then_shipped(fake_repo, monkeypatch, tmp_path):
    shipped = fake_repo / "generated" / "smart3"
    assert load_model("smart3", backend="serialized").folder == shipped
    work = tmp_path / "work"
    shutil.copytree(shipped, work / "generated" / "smart3")
    monkeypatch.chdir(work)
    assert load_model("smart3", backend="serialized").folder == work / "generated" / "smart3"
    env = tmp_path / "env"
    shutil.copytree(shipped, env / "smart3")
    monkeypatch.setenv("FORCECTRL_GENERATED", str(env))
    assert load_model("smart3", backend="serialized").folder == env / "smart3"
    # an explicit path beats them all
    assert load_model(str(shipped), backend="serialized").folder == shipped
    assert load_model("./generated/smart3", backend="serialized").folder == (
        work / "generated" / "smart3")


def test_killed_replacement_is_restored_on_load(fake_repo):
    folder = fake_repo / "generated" / "smart3"
    old = folder.parent / ".smart3.old-0123456789ab"
    folder.rename(old)  # what a kill between the two renames leaves
    m = load_model("smart3", backend="serialized")
    assert m.folder == folder and folder.is_dir() and not old.exists()


def test_changed_c_gets_a_new_library(fake_repo):
    if fcache.compiler() is None:
        pytest.skip("no C compiler")
    first = load_model("smart3", backend="compiled").library
    folder = fake_repo / "generated" / "smart3"
    doc = _manifest(folder)
    src = folder / "smart3_model.c"
    src.write_text(src.read_text() + "\n/* changed */\n")
    doc["files"]["smart3_model.c"] = fl._sha256(src)
    (folder / "manifest.json").write_text(json.dumps(seal(doc)))
    second = load_model("smart3", backend="compiled").library
    assert second != first and second.is_file() and first.is_file()


def test_serialized_backend_without_compiler(fake_repo, monkeypatch):
    monkeypatch.setattr(fm, "compiler", lambda: None)
    monkeypatch.setattr(fcache, "compiler", lambda: None)
    m = load_model("smart3")
    assert m.backend == "serialized" and m.library is None
    with pytest.raises(ModelError, match="no C compiler"):
        load_model("smart3", backend="compiled")
    monkeypatch.undo()


def test_wrong_size_input_names_expected_size():
    m = load_model("smart3", backend="serialized")
    with pytest.raises(ValueError, match=r"smart3.B: q must have 3 entries, or shape "
                                         r"\(\.\.\., 3\) for a batch; got shape \(2,\)"):
        m.B([0.1, 0.2])
    with pytest.raises(ValueError, match=r"qd must have 3 entries"):
        m.C([0, 0, 0], [1, 2, 3, 4])


@pytest.fixture
def user_robot(tmp_path, monkeypatch):
    """A user's own spec generated with ``modelgen generate`` in their folder."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("FORCECTRL_GENERATED", raising=False)
    text = (REPO / "modelgen" / "robots" / "smart3.yaml").read_text()
    spec = tmp_path / "specs" / "myarm.yaml"
    spec.parent.mkdir()
    spec.write_text(text.replace("name: smart3", "name: myarm"))
    assert modelgen_main(["generate", "specs/myarm.yaml"]) == 0
    assert (tmp_path / "generated" / "myarm" / "manifest.json").is_file()
    return spec


def test_user_spec_changed_since_generation_warns(user_robot, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("error", StaleSpecWarning)
        load_model("myarm", backend="serialized")  # fresh: no warning
    user_robot.write_text(user_robot.read_text().replace("mass: 40.0", "mass: 41.0"))
    with pytest.warns(StaleSpecWarning, match=r"older than its spec .*myarm.yaml.*"
                                              r"modelgen generate specs/myarm.yaml"):
        load_model("myarm", backend="serialized")
    capsys.readouterr()
    assert forcectrl_main(["info", "myarm"]) == 0
    err = capsys.readouterr().err
    assert err.count("forcectrl: warning:") == 1 and "older than its spec" in err


def test_hint_names_the_users_spec(user_robot, tmp_path):
    (tmp_path / "generated" / "myarm" / "B.casadi").write_bytes(b"junk")
    with pytest.raises(ModelError, match=r"B.casadi is corrupt.*regenerate it with: modelgen "
                                          r"generate specs/myarm.yaml$"):
        load_model("myarm")
    moved = tmp_path / "elsewhere" / "myarm"
    (tmp_path / "generated" / "myarm").rename(moved.parent.mkdir() or moved)
    with pytest.raises(ModelError, match=r"generate specs/myarm.yaml --out .*elsewhere/myarm"):
        load_model(str(moved))


def test_generated_folder_records_spec_path_relative():
    for robot in ("smart3", "puma560"):
        spec = _manifest(REPO / "generated" / robot)["spec"]
        assert spec["path"] == f"../../modelgen/robots/{robot}.yaml"
        assert (REPO / "generated" / robot / spec["path"]).resolve().is_file()


def test_shipped_models_resolve_in_checkout():
    assert fm.shipped_root() == REPO / "generated"
    assert np.isfinite(load_model("planar2r", backend="serialized").g([0.1, 0.2])).all()
