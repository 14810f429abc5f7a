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
from tests.helpers import REPO


def _env(tmp_path):
    return {**os.environ, "PYTHONPATH": str(REPO), "FORCECTRL_CACHE": str(tmp_path / "cache")}


def _slow_compiler(tmp_path):
    """A C compiler that says it started (a marker file) and then takes 60 s: a Ctrl-C sent
    once the marker exists lands inside the compile, whatever the machine's speed (the
    test raced a real compile: on a fast machine the signal could come after it)."""
    import shutil

    marker = tmp_path / "compiling"
    cc = tmp_path / "slowcc"
    real = shutil.which("cc") or shutil.which("gcc")
    cc.write_text(f"#!/bin/sh\ntouch {marker}\nsleep 60\nexec {real} \"$@\"\n")
    cc.chmod(0o755)
    return cc, marker


@pytest.mark.parametrize("group", [False, True])
def test_ctrl_c_is_one_line_and_status_130(tmp_path, group):
    """Ctrl-C during a compile: one line, status 130, nothing written, the build folder
    gone; sent to the process alone or, as a terminal does, to its whole group (the
    compiler dies of it too, and its failure must not be taken for a compile error)."""
    out = tmp_path / "res"
    cc, marker = _slow_compiler(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "forcectrl.cli", "paper", "--out",
                             str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**_env(tmp_path), "CC": str(cc)}, cwd=tmp_path,
                            start_new_session=group)
    builds = tmp_path / "cache" / "tmp"
    deadline = time.monotonic() + 120
    while not marker.exists():
        assert proc.poll() is None, "the run ended before it compiled anything"
        assert time.monotonic() < deadline, "no compilation started within 120 s"
        time.sleep(0.02)
    t0 = time.monotonic()
    if group:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert time.monotonic() - t0 < 30, "the interrupt waited for the compile to end"
    lines = [line for line in stderr.splitlines() if not line.startswith("forcectrl: warning:")]
    assert lines == ["forcectrl: interrupted; outputs of this run were not written"], stderr
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".res.")]
    assert not any(builds.iterdir()), "the interrupted compile left its build folder"


def test_a_swallowed_ctrl_c_still_keeps_the_outputs_out(tmp_path, monkeypatch, capsys):
    """Code on the way that swallows the KeyboardInterrupt (a library that catches it and
    goes on) cannot lose it: the outputs are not committed and the status is 130."""
    import forcectrl.cli.commands as commands
    import forcectrl.cli.verbs as verbs  # where the verb calls simulate

    real = verbs.simulate

    def swallowing(*a, **k):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.1)
        except KeyboardInterrupt:
            pass  # swallowed, as a careless library might
        return real(*a, **k)

    monkeypatch.setattr(verbs, "simulate", swallowing)
    out = tmp_path / "o"
    assert commands.main(["simulate", "paper_adaptive", "--set", "duration=0.05", "--out",
                          str(out), "--quiet"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists()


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
