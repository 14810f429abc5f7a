"""The third hostile round (issue 27): values that passed validation and failed later,
arguments that misbehaved, and hints that pointed at the wrong place. Each is refused with
exit 2 and a line naming the field and the reason, or gives the right answer."""

from __future__ import annotations

import pytest
import yaml

from forcectrl.cli.commands import main
from forcectrl.closedloop.scenario import ScenarioError, load_scenario
from forcectrl.sweeps import parse_range


@pytest.mark.parametrize("key, value, field, reason", [
    ("motion.displacement", [1e300, 0, 0], "motion.displacement[0]", "beyond the 10000 m"),
    ("start.point", [0.8, 2e4, 0.8], "start.point[1]", "beyond the 10000 m"),
    ("environment.rest_point", [0, 0, -1e300], "environment.rest_point[2]", "10000 m"),
    ("start.rpy", [1e300, 0, 0], "start.rpy[0]", "beyond the 100 rad"),
    ("start.seed", [1e300, 0.9, -0.6], "start.seed[0]", "beyond the 100 rad"),
    ("environment.stiffness", 1e300, "environment.stiffness", "beyond the 1e+15 N/m"),
    ("force.peak", [0, 0, -1e300], "force.peak[2]", "beyond the 1e+08 N"),
    ("force.contact_threshold", 1e20, "force.contact_threshold", "beyond the 1e+08 N"),
    ("force.rise", 1e300, "force.rise", "beyond the 1e+06 s"),
    ("force.hold", 1e-9, "force.hold", "shorter than 1e-06 s"),
    ("motion.duration", 1e-300, "motion.duration", "shorter than 1e-06 s"),
    ("plant.payload", {"mass": 1.0, "com": [1e300, 0, 0]}, "plant.payload.com[0]", "10000 m"),
    ("plant.torque_limit", 1e300, "plant.torque_limit", "beyond the 1e+10 N m"),
    ("plant.force_noise_std", 1e300, "plant.force_noise_std", "beyond the 1e+08 N"),
])
def test_magnitudes_are_bounded_as_an_arms(key, value, field, reason, tmp_path, capsys):
    """A value no arm's task has (issue 27: displacement [1e300, 0, 0] passed validation and
    show failed in matplotlib; start.rpy [1e300, 0, 0] was accepted) is refused naming its
    field, in simulate and in show."""
    for verb in ("simulate", "show"):
        out = tmp_path / f"{verb}.png"
        text = yaml.safe_dump(value, default_flow_style=True).strip()
        assert main([verb, "paper_adaptive", "--set", f"{key}={text}", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f": {field}: " in err and reason in err, err
        assert not out.exists()


def test_the_shipped_scenarios_stay_within_the_bounds():
    for name in ("paper_adaptive", "paper_known_stiffness", "puma560_adaptive",
                 "puma560_known_stiffness", "panda_adaptive", "ur5_adaptive"):
        load_scenario(name)


@pytest.mark.parametrize("argv, needle", [
    (["--rpy", "1e300", "0", "0"], "--rpy: 1e+300 rad is beyond the 100 rad"),
    (["--rpy", "nan", "0", "0"], "--rpy: every value must be finite"),
    (["--max", "0"], "argument --max: must be >= 1"),
    (["--max", "-1"], "argument --max: must be >= 1"),
    (["--max", "2.5"], "argument --max: expected a whole number"),
])
def test_pose_arguments(argv, needle, capsys):
    argv = ["pose", "puma560", "--point", "0.5", "0", "0.3", *argv]
    if "--max" in argv:  # refused by the argument parser
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
    else:
        assert main(argv) == 2
    assert needle in capsys.readouterr().err


def test_a_folder_that_is_not_a_model_gets_no_hint_to_write_into_it(tmp_path, capsys):
    """``forcectrl info /etc`` suggested ``modelgen generate etc.yaml --out /etc``."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("...")
    assert main(["info", str(mine)]) == 2
    err = capsys.readouterr().err
    assert "is not a generated model (it has no manifest.json)" in err
    assert f"--out {mine}" not in err


def test_a_point_is_one_value_of_a_sweep():
    """``--vary start.point=[0.8,-0.125,0.8]`` was split at its commas into three invalid
    runs: a bracketed value is YAML, one value; commas outside brackets separate values."""
    assert parse_range("[0.8,-0.125,0.8]") == [[0.8, -0.125, 0.8]]
    assert parse_range("[0.8,-0.1,0.8],[0.8,-0.2,0.8]") == [[0.8, -0.1, 0.8],
                                                             [0.8, -0.2, 0.8]]
    assert parse_range("1,2.5,abc") == [1, 2.5, "abc"]
    with pytest.raises(ValueError, match="value 2 of the list is empty"):
        parse_range("[1,2,3],")


def test_a_field_varied_twice_is_refused(tmp_path, capsys):
    """A repeated --vary key silently kept the last (issue 27); a short name and its
    dotted path are the same field."""
    for second in ("gamma=3e-5", "controller.gamma=3e-5"):
        assert main(["sweep", "paper_adaptive", "--vary", "gamma=1e-5,2e-5", "--vary", second,
                     "--out", str(tmp_path / "sw")]) == 2
        assert "--vary names controller.gamma twice" in capsys.readouterr().err
    assert not (tmp_path / "sw").exists()


def test_sweep_over_points_runs_each_point(tmp_path):
    out = tmp_path / "sw"
    assert main(["sweep", "paper_adaptive", "--vary",
                 "start.point=[0.8,-0.125,0.8],[0.8,-0.1,0.8]", "--set", "duration=0.2",
                 "--out", str(out), "--quiet"]) == 0
    import pandas as pd

    df = pd.read_csv(out / "results.csv")
    assert len(df) == 2 and set(df["status"]) == {"no_contact"}


def test_overrides_keep_the_bounds():
    sc = load_scenario("paper_adaptive")
    with pytest.raises(ScenarioError, match=r"start.rpy\[0\]: .* beyond the 100 rad"):
        sc.with_overrides(**{"start.rpy": [200.0, 0.0, 0.0]})
