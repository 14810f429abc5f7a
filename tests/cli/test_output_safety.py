"""Output safety: no --out of any command deletes, renames or hides a file it did not write."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import time

import pytest
import yaml

import forcectrl.cli.verbs as fverbs
from forcectrl.cli.commands import main as forcectrl_main
from forcectrl.closedloop.scenario import shipped_scenario_path
from forcectrl.io.outputs import MARKER, OutputError, plan_output, write_folder
from modelgen.cli import main as modelgen_main
from tests.helpers import REPO, spec_path

UNWRITABLE = "/proc/forcectrl-no-such-dir/out"  # mkdir fails there, even for root


@pytest.fixture
def short_scenario(tmp_path):
    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    doc["simulation"]["duration"] = 0.3
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _tree(folder):
    """Every file below ``folder`` with its bytes (hidden ones included)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_simulate_keeps_users_files(short_scenario, tmp_path, capsys):
    out = tmp_path / "scratch" / "s2"
    out.mkdir(parents=True)
    (out / "thesis.tex").write_text("\\chapter{Results}")
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "thesis.tex" in err and "--force" in err and str(out) in err
    assert _tree(out) == {"thesis.tex": b"\\chapter{Results}"}
    assert sorted(p.name for p in out.parent.iterdir()) == ["s2"]  # no hidden leftovers
    # --force writes beside the user's file and deletes nothing
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out), "--force"]) == 0
    files = _tree(out)
    assert files["thesis.tex"] == b"\\chapter{Results}"
    assert {"metrics.json", "trajectory.npz", "figure.png", MARKER} <= set(files)
    # the folder is still not all ours: a plain run is refused again, --force works again
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out)]) == 2
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out), "--force"]) == 0
    assert (out / "thesis.tex").read_text() == "\\chapter{Results}"


def test_modelgen_generate_keeps_users_files(tmp_path, capsys):
    out = tmp_path / "models"
    out.mkdir()
    (out / "notes.md").write_text("mine")
    assert modelgen_main(["generate", str(spec_path("planar2r")), "--out", str(out)]) == 2
    assert "notes.md" in capsys.readouterr().err
    assert _tree(out) == {"notes.md": b"mine"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["models"]


def test_current_folder_and_parents_are_never_replaced(short_scenario, tmp_path, monkeypatch,
                                                       capsys):
    work = tmp_path / "work"
    work.mkdir()
    (work / "important.c").write_text("int main(void) { return 0; }\n")
    mode = work.stat().st_mode
    monkeypatch.chdir(work)
    for out in (".", "..", str(work), str(tmp_path)):
        assert forcectrl_main(["export-c", str(short_scenario), "--out", out]) == 2
        assert "current folder" in capsys.readouterr().err
        assert forcectrl_main(["simulate", str(short_scenario), "--out", out, "--force"]) == 2
        assert modelgen_main(["generate", str(spec_path("planar2r")), "--out", out]) == 2
    assert os.getcwd() == str(work) and work.is_dir()
    assert _tree(work) == {"important.c": b"int main(void) { return 0; }\n"}
    assert work.stat().st_mode == mode


def test_existing_file_is_not_an_output_folder(short_scenario, tmp_path, capsys):
    report = tmp_path / "report.txt"
    report.write_text("draft")
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(report)]) == 2
    assert "existing file" in capsys.readouterr().err
    assert forcectrl_main(["export-c", str(short_scenario), "--out", str(report)]) == 2
    assert modelgen_main(["generate", str(spec_path("planar2r")), "--out", str(report)]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.txt", "short.yaml"]
    assert report.read_text() == "draft"


def test_link_to_a_users_folder_is_refused(short_scenario, tmp_path):
    target = tmp_path / "data"
    target.mkdir()
    (target / "raw.csv").write_text("1,2\n")
    link = tmp_path / "link"
    link.symlink_to(target)
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(link)]) == 2
    assert link.is_symlink() and _tree(target) == {"raw.csv": b"1,2\n"}


def test_own_folder_is_replaced_but_files_added_to_it_are_kept(short_scenario, tmp_path):
    out = tmp_path / "run"
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out)]) == 0
    first = _tree(out)
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out)]) == 0
    assert set(_tree(out)) == set(first)
    (out / "notes.txt").write_text("look at t = 0.2 s")
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out)]) == 2
    assert (out / "notes.txt").read_text() == "look at t = 0.2 s"
    (out / "notes.txt").unlink()
    (out / "empty").mkdir()  # an empty folder of the user's is kept too
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out)]) == 2
    assert (out / "empty").is_dir()
    (out / "empty").rmdir()
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "short.yaml"]


def test_empty_folder_is_used(short_scenario, tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out)]) == 0
    assert (out / "metrics.json").is_file()


_KILL_BETWEEN_RENAMES = """
import os, signal, sys
real = os.replace
def replace(src, dst):
    real(src, dst)
    if ".old-" in os.fspath(dst):  # the first of the two renames of the swap
        os.kill(os.getpid(), signal.SIGKILL)
os.replace = replace
from forcectrl.cli.commands import main
sys.exit(main(sys.argv[1:]))
"""


def test_run_killed_between_renames_is_recovered(short_scenario, tmp_path):
    out = tmp_path / "res"
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out)]) == 0
    before = _tree(out)
    proc = subprocess.run([sys.executable, "-c", _KILL_BETWEEN_RENAMES, "simulate",
                           str(short_scenario), "--out", str(out)], capture_output=True,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, check=False)
    assert proc.returncode == -9, proc.stderr.decode()[-2000:]
    assert not out.exists()
    assert [p.name for p in tmp_path.glob(".res.old-*")]  # the old copy is still there
    garbage = list(tmp_path.glob(".res.tmp-*"))
    assert len(garbage) == 1
    # the next run puts the old copy back, then replaces it as usual
    plan = plan_output(out)
    assert out.is_dir() and _tree(out) == before and not plan.merge
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out)]) == 0
    assert not list(tmp_path.glob(".res.old-*"))
    # the killed run's temporary folder is ours: removed once it is older than an hour
    lookalike = tmp_path / ".res.tmp-users"
    lookalike.mkdir()
    (lookalike / "keep").write_text("not ours")
    hours_ago = time.time() - 7200
    for p in (garbage[0], lookalike):
        os.utime(p, (hours_ago, hours_ago))
    assert forcectrl_main(["simulate", str(short_scenario), "--out", str(out)]) == 0
    assert not garbage[0].exists()
    assert (lookalike / "keep").read_text() == "not ours"


def test_unwritable_output_fails_before_the_run(short_scenario, tmp_path, monkeypatch, capsys):
    def no_run(*_args, **_kwargs):
        raise AssertionError("the run started although its output cannot be written")

    monkeypatch.setattr(fverbs, "simulate", no_run)
    assert forcectrl_main(["simulate", str(short_scenario), "--out", UNWRITABLE]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert forcectrl_main(["paper", "--out", UNWRITABLE]) == 2
    assert forcectrl_main(["analyze", str(short_scenario), "--figure",
                           UNWRITABLE + "/spr.png"]) == 2
    assert "cannot write" in capsys.readouterr().err
    import forcectrl.export as fexport

    monkeypatch.setattr(fexport, "reference_controller_step", no_run)
    assert forcectrl_main(["export-c", str(short_scenario), "--out", UNWRITABLE]) == 2
    assert modelgen_main(["generate", str(spec_path("planar2r")), "--out", UNWRITABLE]) == 2


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_parent_fails_before_the_run(short_scenario, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert forcectrl_main(["simulate", str(short_scenario), "--out", str(ro / "x")]) == 2
    finally:
        ro.chmod(0o755)


def test_output_folders_follow_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        plan = plan_output(tmp_path / "a" / "b")
        write_folder(plan, lambda tmp: (tmp / "f.txt").write_text("x"))
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a" / "b").stat().st_mode) == 0o750
    assert stat.S_IMODE((tmp_path / "a" / "b" / "f.txt").stat().st_mode) == 0o640


def test_failed_fill_leaves_previous_output(tmp_path):
    out = tmp_path / "o"
    write_folder(plan_output(out), lambda tmp: (tmp / "v.txt").write_text("1"))

    def broken(tmp):
        (tmp / "v.txt").write_text("2")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        write_folder(plan_output(out), broken)
    assert (out / "v.txt").read_text() == "1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_analyze_figure_never_overwrites_a_users_file(tmp_path, capsys):
    mine = tmp_path / "spr.png"
    mine.write_bytes(b"my own figure")
    assert forcectrl_main(["analyze", "paper_adaptive", "--figure", str(mine)]) == 2
    assert "not written by forcectrl" in capsys.readouterr().err
    assert mine.read_bytes() == b"my own figure"
    ours = tmp_path / "fig" / "spr.png"
    assert forcectrl_main(["analyze", "paper_adaptive", "--figure", str(ours)]) == 0
    assert forcectrl_main(["analyze", "paper_adaptive", "--figure", str(ours)]) == 0  # ours
    assert ours.read_bytes()[:4] == b"\x89PNG"
    assert forcectrl_main(["analyze", "paper_adaptive", "--figure", str(mine), "--force"]) == 0
    assert mine.read_bytes()[:4] == b"\x89PNG"


def test_modelgen_writes_generated_in_the_current_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = _tree(REPO / "generated")
    assert modelgen_main(["generate", str(spec_path("planar2r"))]) == 0
    assert (tmp_path / "generated" / "planar2r" / "manifest.json").is_file()
    assert _tree(REPO / "generated") == before


def test_file_system_root_is_never_an_output():
    with pytest.raises(OutputError, match="never replaced"):
        plan_output("/")


def _disk_full(*_args, **_kw):
    raise OSError(28, "No space left on device")


def test_full_disk_at_the_start_leaves_no_working_folder(tmp_path, monkeypatch):
    """The working folder's marker cannot be written (ENOSPC): a clear OutputError, and no
    hidden ``.<out>.tmp-*`` folder with an empty marker is left behind, never to be swept."""
    import forcectrl.io.outputs as fout

    plan = plan_output(tmp_path / "run")
    monkeypatch.setattr(fout, "_write_marker", _disk_full)
    with pytest.raises(OutputError, match=r"run: the disk is full .*nothing was written"):
        write_folder(plan, lambda tmp: (tmp / "metrics.json").write_text("{}"))
    assert list(tmp_path.iterdir()) == []


def test_full_disk_while_writing_leaves_nothing(tmp_path):
    plan = plan_output(tmp_path / "run")

    def fill(tmp):
        (tmp / "trajectory.npz").write_bytes(b"half")
        _disk_full()

    with pytest.raises(OutputError, match="the disk is full"):
        write_folder(plan, fill)
    assert list(tmp_path.iterdir()) == []


def test_stale_working_folder_with_an_empty_marker_is_swept(tmp_path):
    """An older version left ``.run.tmp-<hex>/`` holding a 0-byte marker on a full disk: it
    is ours by its exact name and content, and an hour later the next run removes it. A
    folder of the same shape that holds anything else is never touched."""
    stale = tmp_path / f".run.tmp-{'a' * 12}"
    stale.mkdir()
    (stale / MARKER).write_bytes(b"")
    users = tmp_path / f".run.tmp-{'b' * 12}"
    users.mkdir()
    (users / MARKER).write_bytes(b"")
    (users / "notes.txt").write_text("mine")
    old = time.time() - 7200
    for p in (stale, users):
        os.utime(p, (old, old))
    write_folder(plan_output(tmp_path / "run"), lambda tmp: (tmp / "a.txt").write_text("x"))
    assert not stale.exists() and (users / "notes.txt").read_text() == "mine"


@pytest.fixture(scope="module")
def excited(tmp_path_factory):
    """An excite folder of smart3 with its simulated log (tiny: no optimisation)."""
    out = tmp_path_factory.mktemp("exc") / "exc"
    assert forcectrl_main(["excite", "smart3", "--simulate", "smart3", "--iterations", "0",
                           "--duration", "3", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("case", ["identify-log", "identify-validate", "generate-spec",
                                  "simulate-scenario", "sweep-scenario", "show-scenario",
                                  "analyze-scenario", "export-scenario", "simulate-model",
                                  "excite-model"])
def test_no_command_writes_over_its_own_input(case, excited, tmp_path, capsys):
    """An --out that is, or holds, a file or folder the same command reads (the log, the
    --validate log, the spec, the scenario, the model folder) is refused even with --force,
    naming it, and the input is left as it was (issue 27: identify --out <its excite
    folder> --force deleted the log it had just read)."""
    import shutil

    work = tmp_path / "work"
    shutil.copytree(excited, work)
    scen = work / "scen.yaml"
    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    doc["simulation"]["duration"] = 0.2
    scen.write_text(yaml.safe_dump(doc))
    model = tmp_path / "model"
    shutil.copytree(REPO / "generated" / "smart3", model)
    log = str(work / "log.csv")
    argv, reads = {
        "identify-log": (["identify", "smart3", log, "--out", str(work)], log),
        "identify-validate": (["identify", "smart3", str(excited / "log.csv"), "--validate",
                               log, "--out", str(work)], log),
        "generate-spec": (None, None),
        "simulate-scenario": (["simulate", str(scen), "--out", str(work)], str(scen)),
        "sweep-scenario": (["sweep", str(scen), "--vary", "gamma=1e-5,2e-5", "--out",
                            str(work)], str(scen)),
        "show-scenario": (["show", str(scen), "--figure", str(scen)], str(scen)),
        "analyze-scenario": (["analyze", str(scen), "--figure", str(scen)], str(scen)),
        "export-scenario": (["export-c", str(scen), "--out", str(work)], str(scen)),
        "simulate-model": (["simulate", str(scen), "--set", f"robot={model}", "--out",
                            str(model)], str(model)),
        "excite-model": (["excite", str(model), "--iterations", "0", "--out", str(model)],
                         str(model)),
    }[case]
    before = {**_tree(work), **{f"model/{k}": v for k, v in _tree(model).items()}}
    if case == "generate-spec":
        spec = work / "arm.yaml"
        spec.write_bytes(spec_path("planar2r").read_bytes())
        assert modelgen_main(["generate", str(spec), "--out", str(work), "--force"]) == 2
        reads = str(spec)
        before = {**_tree(work), **{f"model/{k}": v for k, v in _tree(model).items()}}
    else:
        assert forcectrl_main([*argv, "--force"]) == 2, case
    err = capsys.readouterr().err
    assert f"{reads}, which this command reads" in err and "even with --force" in err, err
    assert {**_tree(work), **{f"model/{k}": v for k, v in _tree(model).items()}} == before


def test_show_twice_into_a_folder_of_someone_else(tmp_path, monkeypatch, capsys):
    """``show --out a.png`` in a folder that is not the tool's, run twice: the second run
    replaces the figure it wrote (a PNG carries the tool's chunk), while a PNG of someone
    else's of that name is still refused without --force."""
    monkeypatch.chdir(tmp_path)
    assert forcectrl_main(["show", "paper_adaptive", "--figure", "a.png"]) == 0
    first = (tmp_path / "a.png").read_bytes()
    assert first.startswith(b"\x89PNG") and b"forcectrl-output" in first[:4096]
    assert forcectrl_main(["show", "paper_adaptive", "--figure", "a.png"]) == 0
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.figure()
    plt.savefig(tmp_path / "mine.png")
    plt.close("all")
    mine = (tmp_path / "mine.png").read_bytes()
    capsys.readouterr()
    assert forcectrl_main(["show", "paper_adaptive", "--figure", "mine.png"]) == 2
    assert "was not written by forcectrl" in capsys.readouterr().err
    assert (tmp_path / "mine.png").read_bytes() == mine


def test_a_figure_never_replaces_a_file_the_tool_wrote_for_something_else(excited, tmp_path,
                                                                          capsys):
    """``analyze --figure exc/log.csv``: the log is the tool's (the excite folder's marker
    lists it) but no figure; a figure is a PNG and replaces only a PNG the tool wrote."""
    import shutil

    work = tmp_path / "exc"
    shutil.copytree(excited, work)
    before = (work / "log.csv").read_bytes()
    assert forcectrl_main(["analyze", "paper_adaptive", "--figure", str(work / "log.csv")]) == 2
    assert "a figure is written as PNG" in capsys.readouterr().err
    (work / "excitation.csv").rename(work / "fake.png")  # a file of ours named .png
    data = (work / "fake.png").read_bytes()
    assert forcectrl_main(["analyze", "paper_adaptive", "--figure", str(work / "fake.png")]) == 2
    assert "was not written by forcectrl" in capsys.readouterr().err
    assert (work / "log.csv").read_bytes() == before and (work / "fake.png").read_bytes() == data
    # its own figure in the excite folder is replaced
    assert forcectrl_main(["analyze", "paper_adaptive", "--figure",
                           str(work / "excitation.png")]) == 0
