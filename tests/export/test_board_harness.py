"""The board harness of an export (issue 31): the scenario's simulated run replayed through
the exported ``fc_step`` (``export-c --check``, ``make replay``) against the simulation's
torques, on the host for every shipped scenario in both precisions and on an emulated
Cortex-M4F (``make qemu``, from the export folder alone); a tampered export is caught;
``--set`` and ``--board none``. A file of its own so that xdist runs it beside
``test_embedded.py``."""

from __future__ import annotations

import subprocess

import pytest

from forcectrl.cli.commands import main
from forcectrl.export import REALS, check_export, export_c
from tests.export.test_board_c_vs_python import _cross


@pytest.mark.slow
@pytest.mark.parametrize("real", REALS)
def test_export_check_passes_for_every_shipped_scenario(real, tmp_path, capsys):
    """``export-c --check``: the scenario's simulated run through the exported fc_step on the
    host, against the simulation's torques, within 1e-9 (double) and 3e-4 (float) of the
    run's largest torque, for every shipped scenario."""
    from forcectrl.closedloop.scenario import SCENARIOS_DIR

    for name in sorted(p.stem for p in SCENARIOS_DIR.glob("*.yaml")):
        out = tmp_path / f"{name}-{real}"
        assert main(["export-c", name, "--out", str(out), "--real", real, "--board", "none",
                     "--check"]) == 0, name
        text = capsys.readouterr().out
        assert "10000 samples of the simulated run through fc_step" in text, name
        assert text.rstrip().endswith(": ok"), text[-300:]


def test_check_fails_on_a_tampered_export(tmp_path, capsys, monkeypatch):
    """A gain changed in the exported parameters (or in the generated step) is caught: the
    replay's torques leave the simulation's, check_export says so, and --check exits 1."""
    folder = export_c("paper_adaptive", tmp_path / "fc", board="none").out
    assert check_export(folder).ok
    init = folder / "fc_scenario.h"
    init.write_text(init.read_text().replace(".kP = ", ".kP = 1.001 * ", 1))
    bad = check_export(folder)
    assert not bad.ok and bad.worst > 100 * bad.tolerance and "BEYOND TOLERANCE" in bad.line
    import forcectrl.export as fexport

    real_init = fexport._scenario_init
    monkeypatch.setattr(fexport, "_scenario_init", lambda *a: real_init(*a).replace(
        ".kD = ", ".kD = 1.001 * ", 1))
    assert main(["export-c", "paper_adaptive", "--out", str(tmp_path / "t"), "--board",
                 "none", "--check"]) == 1
    assert "FAILED" in capsys.readouterr().out


def test_export_set_overrides_the_scenario_and_replays_it(tmp_path, capsys):
    """``export-c --set`` exports the overridden scenario: its parameters, and a replay of
    its own simulated run that the check passes; ``--board none`` writes no board/ and
    ``make qemu`` says why."""
    out = tmp_path / "fc"
    assert main(["export-c", "paper_adaptive", "--out", str(out), "--set", "kP=3000",
                 "--set", "stiffness=8000", "--board", "none", "--check"]) == 0
    assert capsys.readouterr().out.rstrip().endswith(": ok")
    assert ".kP = 3000.0" in (out / "fc_scenario.h").read_text()
    assert not (out / "board").exists()
    make = subprocess.run(["make", "-C", str(out), "qemu"], capture_output=True, text=True)
    assert make.returncode != 0 and "--board none" in make.stdout
    assert main(["export-c", "paper_adaptive", "--out", str(tmp_path / "x"), "--set",
                 "kP=-1"]) == 2


@pytest.mark.needs_arm
@pytest.mark.slow
def test_make_qemu_runs_the_replay_from_the_export_folder_alone(tmp_path):
    """``export-c --board mps2-an386`` then ``make qemu`` in a copy of the folder alone
    (nothing from the repository): the float replay on an emulated Cortex-M4F, within its
    tolerance."""
    _cross()
    import shutil as sh

    out = tmp_path / "fc"
    export_c("paper_adaptive", out, real="float", board="mps2-an386")
    alone = tmp_path / "elsewhere" / "fc"
    sh.copytree(out, alone)
    run = subprocess.run(["make", "-C", str(alone), "qemu"], capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    line = (alone / "board" / "qemu.log").read_text().strip()
    assert line.startswith("fc_replay: 10000 samples") and "within tolerance" in line


def test_a_run_that_stops_is_exported_without_a_replay(tmp_path, capsys):
    """Gains whose sampled loop diverges still export (the board engineer may run them at
    another Ts), without a replay, saying why; ``--check`` then exits 1 naming it."""
    out = tmp_path / "fc"
    assert main(["export-c", "paper_adaptive", "--out", str(out), "--set", "kP=1e30",
                 "--board", "none"]) == 0
    assert not (out / "fc_replay.c").exists()
    assert "no replay: the simulation diverged at t = 0.001 s" in (out / "README.md").read_text()
    make = subprocess.run(["make", "-C", str(out), "replay"], capture_output=True, text=True)
    assert make.returncode != 0 and "holds no replay" in make.stdout
    capsys.readouterr()
    assert main(["export-c", "paper_adaptive", "--out", str(tmp_path / "c"), "--set",
                 "kP=1e30", "--board", "none", "--check"]) == 1
    assert "holds no replay" in capsys.readouterr().err
