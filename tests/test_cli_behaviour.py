"""The command lines as a shell sees them: Ctrl-C, a closed pipe, plain-text help."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from forcectrl.cli.commands import build_parser as forcectrl_parser
from modelgen.cli import build_parser as modelgen_parser
from tests.conftest import REPO


def _env(tmp_path):
    return {**os.environ, "PYTHONPATH": str(REPO), "FORCECTRL_CACHE": str(tmp_path / "cache")}


def test_ctrl_c_is_one_line_and_status_130(tmp_path):
    out = tmp_path / "res"
    # a fresh cache: the run compiles first; interrupt it once its build folder exists
    proc = subprocess.Popen([sys.executable, "-m", "forcectrl.cli", "paper", "--out",
    str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(tmp_path), cwd=tmp_path)
    builds = tmp_path / "cache" / "tmp"
    deadline = time.monotonic() + 120
    while not (builds.is_dir() and any(builds.iterdir())):
        assert proc.poll() is None, "the run ended before it compiled anything"
        assert time.monotonic() < deadline, "no compilation started within 120 s"
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    lines = [line for line in stderr.splitlines() if not line.startswith("forcectrl: warning:")]
    assert lines == ["forcectrl: interrupted; outputs of this run were not written"], stderr
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".res.")]
    assert not any(builds.iterdir()), "the interrupted compile left its build folder"


@pytest.mark.parametrize("argv", [["forcectrl.cli", "analyze", "paper_adaptive",
                                   "--no-figure"],
                                  ["forcectrl.cli", "info", "puma560"]])
def test_closed_pipe_exits_quietly(tmp_path, argv):
    proc = subprocess.Popen([sys.executable, "-m", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=_env(tmp_path), cwd=tmp_path)
    proc.stdout.close()  # the reader is gone, as with `| head -0`
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert proc.returncode == 141 and "Traceback" not in err, err


def test_help_is_plain_text():
    parsers = [forcectrl_parser(), modelgen_parser()]
    for parser in parsers:
        subs = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
        for text in [parser.format_help(), *(p.format_help() for p in subs.choices.values())]:
            assert "``" not in text and ":func:" not in text and ":mod:" not in text, text
