"""The compiled cache: a damaged library is never loaded, an unusable cache never crashes.

Each case copies a good library into a fresh cache folder (a path never loaded in this
process), damages it there and loads it: the loader must notice, rebuild and give the
serialized functions' values, every time.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import forcectrl.model.cache as fcache
from forcectrl import load_model, simulate
from forcectrl.cli.commands import main as forcectrl_main
from forcectrl.model.cache import CacheWarning
from tests.helpers import REPO, random_states

pytestmark = pytest.mark.needs_cc


@pytest.fixture(scope="module")
def good_library(tmp_path_factory):
    """smart3's model library and its sha256 record, built in a process of its own."""
    root = tmp_path_factory.mktemp("good-cache")
    code = "from forcectrl import load_model; print(load_model('smart3').library)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "FORCECTRL_CACHE": str(root),
                              "PYTHONPATH": str(REPO)}, check=True, cwd=root)
    lib = Path(out.stdout.strip())
    assert lib.parent.parent == root / "models" and lib.name == fcache.LIBRARY
    assert lib.is_file() and fcache.record_path(lib).is_file()
    return lib


def _fresh_cache(tmp_path, monkeypatch, good_library):
    root = tmp_path / "cache"
    (root / "models").mkdir(parents=True)
    entry = root / "models" / good_library.parent.name
    shutil.copytree(good_library.parent, entry)
    monkeypatch.setenv("FORCECTRL_CACHE", str(root))
    return entry / fcache.LIBRARY


def _assert_values_right(m):
    ref = load_model("smart3", backend="serialized")
    for q, qd in random_states(3, 5, seed=3):
        np.testing.assert_allclose(m.C(q, qd), ref.C(q, qd), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(m.B(q), ref.B(q), rtol=1e-12, atol=1e-12)


def _truncate(data: bytes) -> bytes:
    return data[: len(data) // 2]


def _zero_block(data: bytes) -> bytes:
    return data[:4096] + bytes(4096) + data[8192:]


@pytest.mark.parametrize("damage", [_truncate, _zero_block, lambda d: b"",
                                    lambda d: d[:1000] + bytes([d[1000] ^ 0x10]) + d[1001:]],
                         ids=["truncated", "zeroed-4k", "empty", "bit-flip"])
def test_damaged_model_library_is_rebuilt(tmp_path, monkeypatch, good_library, damage):
    lib = _fresh_cache(tmp_path, monkeypatch, good_library)
    lib.write_bytes(damage(lib.read_bytes()))
    with pytest.warns(CacheWarning, match=r"cache entry .*smart3-[0-9a-f]{20} .*rebuilding"):
        m = load_model("smart3")
    assert m.backend == "compiled" and m.library == lib
    assert lib.read_bytes() == good_library.read_bytes() or fcache._damage(lib) is None
    _assert_values_right(m)


def test_forty_bit_flips_never_load(tmp_path, monkeypatch, good_library):
    """40 single-bit flips all over the library: each is noticed before it is loaded."""
    rng = np.random.default_rng(7)
    data = good_library.read_bytes()
    side = fcache.record_path(good_library).read_text()

    def rebuild(work):
        shutil.copy(good_library, work / "lib.so")  # the known-good bytes, as a compile would
        return work / "lib.so"

    for i, pos in enumerate(rng.integers(0, len(data), 40)):
        root = tmp_path / f"c{i}"
        lib = root / "models" / good_library.parent.name / fcache.LIBRARY
        lib.parent.mkdir(parents=True)
        flipped = bytearray(data)
        flipped[pos] ^= 1 << int(rng.integers(0, 8))
        lib.write_bytes(bytes(flipped))
        fcache.record_path(lib).write_text(side)
        monkeypatch.setenv("FORCECTRL_CACHE", str(root))
        key = json.loads(side)["key"]  # the record says what the entry was built for
        with pytest.warns(CacheWarning, match="does not match its sha256"):
            got, funcs = fcache.load_library("models", "smart3", key, rebuild, ["smart3_g"])
        assert got == lib and lib.read_bytes() == data
        q = [0.1 * i, -0.2, 0.3]
        np.testing.assert_allclose(np.array(funcs["smart3_g"](q)).ravel(),
                                   load_model("smart3", backend="serialized").g(q), rtol=1e-13)


def test_damaged_record_or_missing_symbol_means_rebuild(tmp_path, monkeypatch, good_library):
    lib = _fresh_cache(tmp_path, monkeypatch, good_library)
    fcache.record_path(lib).write_text("not a digest")
    with pytest.warns(CacheWarning, match="damaged record"):
        _assert_values_right(load_model("smart3"))
    fcache.record_path(lib).unlink()
    with pytest.warns(CacheWarning, match="no recorded sha256"):
        load_model("smart3")

    def rebuild(work):
        shutil.copy(good_library, work / "lib.so")
        return work / "lib.so"

    key = json.loads(fcache.record_path(good_library).read_text())["key"]
    with pytest.raises(fcache.CompileError, match="cannot be loaded"), \
            pytest.warns(CacheWarning, match="cannot be loaded"):
        fcache.load_library("models", "smart3", key, rebuild, ["smart3_no_such_symbol"])


@pytest.mark.parametrize("where", ["unwritable", "a-file"])
def test_unusable_cache_falls_back_with_a_warning(tmp_path, monkeypatch, where):
    root = "/proc/forcectrl-no-cache" if where == "unwritable" else tmp_path / "file"
    if where == "a-file":
        root.write_text("someone's file")
    monkeypatch.setenv("FORCECTRL_CACHE", str(root))
    with pytest.warns(CacheWarning, match="using the serialized functions: the cache .* "
                                          "cannot be written"):
        m = load_model("smart3")
    assert m.backend == "serialized"
    with pytest.warns(CacheWarning, match="virtual machine"):
        r = simulate("paper_adaptive", duration=0.2)
    ref = simulate("paper_adaptive", duration=0.2, engine="loop")
    np.testing.assert_allclose(r.f, ref.f, rtol=1e-12, atol=1e-9)
    if where == "a-file":
        assert root.read_text() == "someone's file"


def test_damaged_closed_loop_library_is_rebuilt(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    env = {**os.environ, "FORCECTRL_CACHE": str(root), "PYTHONPATH": str(REPO)}
    code = "import forcectrl; forcectrl.simulate('paper_adaptive', duration=0.4)"
    subprocess.run([sys.executable, "-c", code], env=env, check=True, cwd=tmp_path)
    (run,) = (root / "runs").glob("run-*/lib.so")
    data = bytearray(run.read_bytes())
    data[len(data) // 3] ^= 0x04
    run.write_bytes(bytes(data))
    monkeypatch.setenv("FORCECTRL_CACHE", str(root))
    with pytest.warns(CacheWarning, match=r"runs/run-[0-9a-f]{20} does not match its sha256"):
        r = simulate("paper_adaptive", duration=0.4)
    ref = simulate("paper_adaptive", duration=0.4, engine="loop")
    for k, v in ref.metrics.items():
        if isinstance(v, float):
            assert r.metrics[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k


def test_cache_is_bounded_least_recently_used_first(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    monkeypatch.setenv("FORCECTRL_CACHE", str(root))
    monkeypatch.setenv("FORCECTRL_CACHE_MAX_MB", "1")
    (root / "runs").mkdir(parents=True)
    now = time.time()
    libs = []
    for i in range(4):  # 4 x 400 KiB, used at t - 4h, t - 3h, ...
        lib = root / "runs" / f"run-{i:020x}" / fcache.LIBRARY
        lib.parent.mkdir()
        lib.write_bytes(bytes(400 * 1024))
        fcache.record_path(lib).write_text("0" * 64)
        os.utime(lib, (now - (4 - i) * 3600,) * 2)
        libs.append(lib)
    legacy = root / "runs" / f"run-{9:020x}.so"  # a flat entry of an earlier version
    legacy.write_bytes(bytes(400 * 1024))
    os.utime(legacy, (now - 5 * 3600,) * 2)
    users = root / "runs" / "notes.txt"
    users.write_text("not a cache entry")
    freed = fcache.prune(keep=libs[0])
    assert freed > 0
    assert not legacy.exists()  # the oldest of all
    # kept, the 2 oldest entries gone with their folders, the newest kept
    assert [lib.parent.exists() for lib in libs] == [True, False, False, True]
    assert users.read_text() == "not a cache entry"
    assert sum(e.size for e in fcache.cache_entries()) <= fcache.cache_limit()


def test_cache_info_and_clear(tmp_path, monkeypatch, capsys, good_library):
    lib = _fresh_cache(tmp_path, monkeypatch, good_library)
    root = lib.parent.parent.parent
    users = root / "README.txt"
    users.write_text("mine")
    assert forcectrl_main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert str(root) in out and "entries: 1 (models 1, runs 0, ext 0)" in out
    assert forcectrl_main(["cache", "clear"]) == 0
    assert "removed 1 compiled libraries" in capsys.readouterr().out
    assert not lib.parent.exists() and users.read_text() == "mine"
    assert fcache.cache_info()["entries"] == {"models": 0, "runs": 0, "ext": 0}


def test_default_cache_is_the_user_cache_folder(monkeypatch, tmp_path):
    monkeypatch.delenv("FORCECTRL_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert fcache.cache_root() == tmp_path / "xdg" / "forcectrl"
    for bad in ("lots", "nan", "inf", "-3"):
        monkeypatch.setenv("FORCECTRL_CACHE_MAX_MB", bad)
        assert fcache.cache_limit() == fcache.DEFAULT_LIMIT_MB * 2**20


def test_swapped_entries_with_their_records_are_rebuilt(tmp_path, monkeypatch, good_library):
    """Two entries swapped together with their records (bytes untouched) pass the sha256
    check, but each record names the key it was built for: both are rebuilt, never loaded
    for the other key."""
    root = tmp_path / "c"
    (root / "models").mkdir(parents=True)
    monkeypatch.setenv("FORCECTRL_CACHE", str(root))
    record = json.loads(fcache.record_path(good_library).read_text())
    other = "f" * 64
    a = root / "models" / good_library.parent.name / fcache.LIBRARY
    b = root / "models" / f"smart3-{other[:20]}" / fcache.LIBRARY
    for lib, key in ((a, record["key"]), (b, other)):
        lib.parent.mkdir()
        shutil.copy(good_library, lib)
        fcache.record_path(lib).write_text(json.dumps({**record, "key": key}))
    # swap the two entries, records and all
    tmp = root / "models" / "x"
    os.replace(a.parent, tmp)
    os.replace(b.parent, a.parent)
    os.replace(tmp, b.parent)
    built = []

    def rebuild(work):
        built.append(work)
        shutil.copy(good_library, work / "lib.so")
        return work / "lib.so"

    for lib, key in ((a, record["key"]), (b, other)):
        with pytest.warns(CacheWarning, match="moved or swapped"):
            got, _ = fcache.load_library("models", "smart3", key, rebuild, ["smart3_g"])
        assert got == lib
        assert json.loads(fcache.record_path(lib).read_text())["key"] == key
    assert len(built) == 2


def test_entry_goes_in_place_in_one_step_and_a_racing_build_keeps_the_first(
        tmp_path, monkeypatch, good_library):
    """Library and record are renamed into place together (one folder): a second build of
    the same entry that finishes later (another process) finds it in place and uses it,
    so no record is ever paired with another build's library."""
    root = tmp_path / "c"
    monkeypatch.setenv("FORCECTRL_CACHE", str(root))
    key = json.loads(fcache.record_path(good_library).read_text())["key"]
    inner = []

    def first(work):
        shutil.copy(good_library, work / "lib.so")
        return work / "lib.so"

    def racing(work):  # while we build, "another process" stores the entry first
        inner.append(fcache.load_library("models", "smart3", key, first, ["smart3_g"])[0])
        (work / "lib.so").write_bytes(good_library.read_bytes() + b"other build")
        return work / "lib.so"

    with warnings.catch_warnings():
        warnings.simplefilter("error", CacheWarning)  # nothing to heal: no warning
        lib, _ = fcache.load_library("models", "smart3", key, racing, ["smart3_g"])
    assert inner == [lib] and lib.read_bytes() == good_library.read_bytes()
    assert fcache._damage(lib, "models", "smart3", key) is None
    assert sorted(p.name for p in lib.parent.iterdir()) == ["lib.so", "record.json"]
    assert list((root / "tmp").iterdir()) == []  # the losing build left nothing


def test_builds_are_byte_for_byte_reproducible(tmp_path, monkeypatch):
    """The same library built in two caches (two random working folders) has the same
    bytes: no path of a build is compiled in (the extension's numpy headers use
    __FILE__)."""
    from forcectrl.model import calls as fastcall

    got = {}
    for name in ("a", "b"):
        monkeypatch.setenv("FORCECTRL_CACHE", str(tmp_path / name))
        fastcall._build_extension()
        load_model("smart3")
        got[name] = {p.relative_to(tmp_path / name): p.read_bytes()
                     for p in (tmp_path / name).glob("*/*/lib.so")}
    assert len(got["a"]) == 2 and got["a"] == got["b"]


def test_a_build_that_fails_half_way_leaves_nothing(tmp_path, monkeypatch, good_library):
    """A full disk in the middle of a build: CacheError (the callers fall back), no entry,
    no working folder left."""
    root = tmp_path / "c"
    monkeypatch.setenv("FORCECTRL_CACHE", str(root))

    def full(work):
        (work / "lib.so").write_bytes(b"half a library")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(fcache.CacheError, match="No space left on device"):
        fcache.load_library("models", "smart3", "0" * 64, full, ["smart3_g"])
    assert list((root / "tmp").iterdir()) == [] and list((root / "models").iterdir()) == []


def test_a_folder_like_an_entry_that_holds_other_files_is_never_removed(tmp_path, monkeypatch):
    """``FORCECTRL_CACHE`` pointed at a folder of someone's: a sub-folder named like an entry
    but holding other files is neither counted, pruned nor cleared."""
    root = tmp_path / "cache"
    mine = root / "models" / f"notes-{'a' * 20}"
    mine.mkdir(parents=True)
    (mine / "thesis.tex").write_text("mine")
    monkeypatch.setenv("FORCECTRL_CACHE", str(root))
    monkeypatch.setenv("FORCECTRL_CACHE_MAX_MB", "0")
    assert fcache.cache_entries() == []
    fcache.prune()
    assert fcache.cache_clear() == (0, 0)
    assert (mine / "thesis.tex").read_text() == "mine"


#: forcectrl modules that run while a closed-loop step is built without shaping its
#: expression: the loader of the generated functions and the validation of the scenario
_LOADING = {"model/loader", "model/locate", "model/manifest", "model/cache",
            "io/integrity", "io/safeio", "io/safeyaml",
            "closedloop/scenario", "model/parameters", "closedloop/pose", "io/outputs",
            "model/calls", "model/arguments", "model/methods", "model/lanes", "io/textsafe"}


@pytest.mark.parametrize("overrides", [{}, {"controller.force_axes": "estimated",
                                            "environment.friction": {"coefficient": 0.5,
                                                                     "slip_velocity": 0.001}}])
def test_the_compiled_run_key_covers_every_module_that_builds_it(overrides):
    """A compiled run is found again by a digest of the sources that build it
    (forcectrl.closedloop.runs._RUN_SOURCES): every forcectrl module whose code runs while the
    closed-loop step is built must be among them, or editing it would serve a stale run."""
    from forcectrl import load_scenario
    from forcectrl.closedloop.runs import _RUN_SOURCES
    from forcectrl.closedloop.sample import closed_loop_step

    sc = load_scenario("ur5_adaptive").with_overrides(**overrides)
    model = load_model(sc.robot)
    ran: set[str] = set()
    pkg = Path(fcache.__file__).resolve().parents[1]  # forcectrl/

    def trace(frame, event, arg):
        where = Path(frame.f_code.co_filename)
        if event == "call" and where.is_relative_to(pkg) and where.name != "__init__.py":
            ran.add(where.relative_to(pkg).with_suffix("").as_posix())
        return None

    sys.settrace(trace)
    try:
        closed_loop_step(model, sc)
    finally:
        sys.settrace(None)
    assert "closedloop/surface" in ran or not overrides
    assert ran - _LOADING <= set(_RUN_SOURCES), ran - _LOADING - set(_RUN_SOURCES)
