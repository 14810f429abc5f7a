"""Small things a new user meets in the first hour (issue 20, item 6)."""

from __future__ import annotations

import numpy as np
import pytest

from forcectrl import load_model, load_scenario, simulate
from forcectrl.cli.commands import main as forcectrl_main
from modelgen.cli import main as modelgen_main
from modelgen.robot import load_robot
from tests.helpers import REPO


@pytest.mark.parametrize("main, name", [(forcectrl_main, "forcectrl"), (modelgen_main, "modelgen")])
def test_version(main, name, capsys):
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{name} 0.1.0 (CasADi 3.8")


def test_robot_model_repr_is_short():
    text = repr(load_model("smart3", backend="serialized"))
    assert text.startswith("RobotModel('smart3', n=3, backend='serialized', folder=")
    assert len(text) < 300


def test_unknown_scenario_lists_the_shipped_ones(capsys):
    assert forcectrl_main(["simulate", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert "not a shipped scenario either" in err and "paper_adaptive" in err


def test_notes_name_the_file_once(capsys, tmp_path):
    urdf = REPO / "modelgen" / "robots" / "ur5.urdf"
    assert modelgen_main(["validate", str(urdf), "--tip", "tool0"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert sum(str(urdf.name) in line for line in err) == 1
    assert err[1].startswith("  note: ")


def test_tool_rpy_on_the_command_line_turns_the_tool_frame():
    urdf = REPO / "modelgen" / "robots" / "ur5.urdf"
    plain = load_robot(urdf, tip="tool0")
    turned = load_robot(urdf, tip="tool0", tool_rpy=(0.0, 0.0, np.pi / 2))
    assert "--tool-rpy" in turned.info["options"]
    assert len(turned.tool) == len(plain.tool) + 1


def test_analyze_prints_a_double_pole_as_real():
    from forcectrl.analysis import analyze
    from forcectrl.closedloop.scenario import load_scenario

    sc = load_scenario("paper_adaptive", {"kP": 2025.0})  # s^2 + 90 s + 2025 = (s + 45)^2
    text = analyze(sc).to_markdown()
    row = next(line for line in text.splitlines() if line.startswith("| position"))
    assert "| -45, -45 |" in row, row


def test_info_columns_align(capsys):
    assert forcectrl_main(["info", "smart3"]) == 0
    rows = capsys.readouterr().out.splitlines()[1:]
    assert len({row.index(" ops") for row in rows}) == 1


def test_theta_final_k_is_one_at_the_true_stiffness():
    m = simulate("paper_adaptive", duration=4.0).metrics
    assert m["theta_final_k"] == pytest.approx(m["theta_final"] * 5000, rel=1e-15)


def test_spr_plot_has_no_symlog_kink():
    """The SPR figure's y axes are linear (symlog bent the curve near 770 rad/s, where it
    crossed its linear threshold); the not-SPR lobe of the paper's gains gets its own panel
    whose limits hold its minimum."""
    from forcectrl.analysis import analyze
    from forcectrl.analysis.passivity import re_G
    from forcectrl.plots import plot_spr

    spr = analyze(load_scenario("paper_adaptive")).spr
    fig = plot_spr(spr)
    assert [ax.get_yscale() for ax in fig.axes] == ["linear", "linear"]
    w = np.logspace(-2, 4, 2000)
    low = re_G(w, spr.lambda1, spr.lambda2, spr.lambda3, spr.k).min()
    lo, hi = fig.axes[1].get_ylim()
    assert low < 0 and lo < low < 0 < hi < 2 * abs(low)
    ok = analyze(load_scenario("paper_adaptive", {"lambda3": 20})).spr
    assert len(plot_spr(ok).axes) == 1  # SPR: no lobe, one panel
