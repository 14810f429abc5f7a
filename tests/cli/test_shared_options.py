"""The shared options behave the same everywhere (issue 38), in the style of
python-control's ``kwargs_test.py``: every verb refuses an unknown option, the flags every
verb shares are one declaration, and every long call of the API takes the same
``progress`` protocol and refuses an unknown keyword."""

from __future__ import annotations

import argparse
import warnings

import pytest

import forcectrl
from forcectrl.cli.commands import build_parser, main
from forcectrl.cli.options import FORCE_HELP
from forcectrl.export import export_c
from forcectrl.io.errors import REMOVED_IN as REMOVAL

#: a valid value for each positional argument and required option, by destination
SAMPLE = {"scenario": ["paper_adaptive"], "robot": ["smart3"], "log": ["log.csv"],
          "action": ["info"], "vary": ["--vary", "gamma=1,2"],
          "point": ["--point", "0.5", "0", "0.5"], "out": ["--out", "x"]}


def _verbs() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _minimal(verb: str, parser: argparse.ArgumentParser) -> list[str]:
    args = [verb]
    for a in parser._actions:
        if not a.option_strings and a.dest != "help":
            args += SAMPLE[a.dest]
        elif a.required:
            args += SAMPLE[a.dest]
    return args


@pytest.mark.parametrize("verb", sorted(_verbs()))
def test_every_verb_refuses_an_unknown_option(verb, capsys):
    args = _minimal(verb, _verbs()[verb])
    with pytest.raises(SystemExit) as exc:
        main([*args, "--no-such-option", "1"])
    assert exc.value.code == 2
    assert "unrecognized arguments: --no-such-option" in capsys.readouterr().err


def _options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {s: a for a in parser._actions for s in a.option_strings}


def test_the_shared_flags_are_one_declaration():
    """``--force``, ``--set``, ``--quiet``, ``--out`` and ``--figure`` read the same on
    every verb that has them, and every verb that reads a scenario takes ``--set``."""
    seen = {flag: set() for flag in ("--force", "--set", "--quiet", "--figure")}
    for verb, parser in _verbs().items():
        opts = _options(parser)
        reads_scenario = any(a.dest == "scenario" for a in parser._actions) or verb == "paper"
        assert ("--set" in opts) == reads_scenario, verb
        if "--force" in opts:
            assert opts["--force"].help == FORCE_HELP, verb
            assert isinstance(opts["--force"], argparse._StoreTrueAction)
        if "--set" in opts:
            a = opts["--set"]
            assert isinstance(a, argparse._AppendAction) and a.metavar == "KEY=VALUE", verb
            assert "(short name or dotted YAML path; the value is YAML" in a.help, verb
        if "--quiet" in opts:
            assert isinstance(opts["--quiet"], argparse._StoreTrueAction), verb
        if "--figure" in opts:
            assert opts["--figure"].metavar == "FILE", verb
        if "--no-figure" in opts:
            assert isinstance(opts["--no-figure"], argparse._StoreTrueAction), verb
        for flag in seen:
            if flag in opts:
                seen[flag].add(verb)
    assert seen["--force"] >= {"simulate", "sweep", "paper", "analyze", "export-c", "show",
                               "excite", "identify"}
    assert seen["--figure"] == {"analyze", "show"}


@pytest.mark.parametrize("flag,bad,says", [("--log-every", "0", "must be >= 1"),
                                           ("--log-every", "2.5", "expected a whole number")])
def test_one_set_of_number_types(flag, bad, says, capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "paper_adaptive", flag, bad])
    assert says in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["pose", "smart3", "--point", "0.5", "0", "0.5", "--max", bad])
    assert says in capsys.readouterr().err


def test_the_old_spelling_of_a_flag_warns_and_names_its_removal(tmp_path, capsys):
    out = tmp_path / "start.png"
    assert main(["show", "paper_adaptive", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "--out is now --figure" in err and f"removed in forcectrl {REMOVAL}" in err
    assert out.is_file()


def _calls():
    """A call of each long API function with ``progress`` and an extra keyword."""
    m = forcectrl.load_model("planar2r")
    ex_opts = forcectrl.ExcitationOptions(harmonics=2, max_iterations=10, duration=2.0)
    return {
        "simulate": lambda **kw: forcectrl.simulate("paper_adaptive", duration=0.2, **kw),
        "sweep": lambda **kw: forcectrl.sweep("paper_adaptive", {"gamma": [1e-5, 2e-5]},
                                              duration=0.2, workers=1, **kw),
        "excite": lambda **kw: forcectrl.excite(m, ex_opts, **kw),
    }


@pytest.mark.parametrize("name", ["simulate", "sweep", "excite"])
def test_every_long_call_takes_the_progress_protocol(name):
    told = []
    _calls()[name](progress=lambda done, total, message="": told.append((done, total,
                                                                           message)))
    assert told and all(isinstance(d, int) and isinstance(t, int) and 0 <= d <= t
                        for d, t, _ in told), told
    assert told[-1][0] == told[-1][1]  # the last call says the work is done


def test_an_unknown_keyword_is_refused():
    m = forcectrl.load_model("planar2r")
    with pytest.raises(TypeError):
        forcectrl.excite(m, no_such_keyword=1)
    with pytest.raises(TypeError):
        forcectrl.identify(m, [], no_such_keyword=1)
    with pytest.raises(TypeError):
        export_c("paper_adaptive", "x", no_such_keyword=1)
    # simulate and sweep take overrides by keyword: an unknown one names the accepted ones
    with pytest.raises(forcectrl.ScenarioError, match="no_such_keyword"):
        forcectrl.simulate("paper_adaptive", no_such_keyword=1)
    with pytest.raises(forcectrl.ScenarioError, match="no_such_keyword"):
        forcectrl.sweep("paper_adaptive", {"gamma": [1.0]}, no_such_keyword=1)


def test_a_renamed_keyword_warns_and_names_its_removal():
    m = forcectrl.load_model("planar2r")
    opts = forcectrl.ExcitationOptions(harmonics=2, max_iterations=0, duration=2.0)
    with pytest.warns(DeprecationWarning, match=f"removed in forcectrl {REMOVAL}"):
        old = forcectrl.excite(m, opts=opts)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = forcectrl.excite(m, options=opts)
    assert (old.q == new.q).all()


def test_a_progress_callable_of_one_string_still_works_with_a_warning():
    m = forcectrl.load_model("planar2r")
    lines = []
    with pytest.warns(DeprecationWarning, match="one string"):
        forcectrl.excite(m, forcectrl.ExcitationOptions(harmonics=2, max_iterations=10,
                                                        duration=2.0), progress=lines.append)
    assert lines and lines[0].startswith("iteration 10")
