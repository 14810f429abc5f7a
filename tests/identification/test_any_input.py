"""Identification on any input (issue 27): the torques' unit does not change the fit, a
solver failure or torques of nothing are one clear line, damaged and odd files are named,
the identified spec keeps the tool, and a long log fits in a fixed memory budget.

References: the unscaled fit (a scaled problem must give the same relative residual to
1e-6 and c times the parameters), the nominal model's fk, R and J (the regenerated
identified model's must equal them to 1e-12), the file formats' own definitions (zip, npy)."""

from __future__ import annotations

import importlib
import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from forcectrl import load_model
from forcectrl.cli.commands import main
from forcectrl.identification.excitation import ExcitationOptions, excite, simulate_log, write_csv
from forcectrl.identification.identified import identified_name
from forcectrl.identification.identify import Log, LogError, identify
from forcectrl.identification.logfile import read_log
from modelgen.cli import main as modelgen_main
from tests.helpers import REPO


@pytest.fixture(scope="module")
def smart3_noisy():
    m = load_model("smart3")
    ex = excite(m, ExcitationOptions(max_iterations=3, duration=6.0))
    _, noisy = simulate_log(m, ex, 0.01, 0)
    return m, ex, noisy


@pytest.mark.parametrize("factor", [1e-4, 1e-3, 0.37, 3.7, 1e3, 1e4])
def test_lmi_fit_does_not_depend_on_the_torques_unit(smart3_noisy, factor):
    """Torques in N cm (x 100), N mm (x 1e3), kN m (x 1e-3) ...: the LMI's relative residual
    is the unscaled one to 1e-6, theta is `factor` times it, Clarabel stays optimal, the OLS
    realisability is the same (issue 27: x 1e4 gave 0.62 against 0.0018, x 1e3 a
    SolverError traceback)."""
    m, ex, noisy = smart3_noisy
    ref = identify(m, Log(ex.t, ex.q, noisy))
    res = identify(m, Log(ex.t, ex.q, noisy * factor))
    assert res.relative_error == pytest.approx(ref.relative_error, rel=1e-6)
    np.testing.assert_allclose(res.theta / factor, ref.theta, rtol=0,
                               atol=1e-6 * np.abs(ref.theta).max())
    assert res.solver_status == "optimal" and res.ols_realisable == ref.ols_realisable
    assert res.torque_scale == pytest.approx(factor * ref.torque_scale, rel=1e-9)
    assert bool(res.warnings) == (not 0.2 <= factor <= 5)  # a unit far from N m is said


@pytest.mark.parametrize("method", ["ols", "wls"])
def test_linear_fits_scale_with_the_unit(smart3_noisy, method):
    m, ex, noisy = smart3_noisy
    ref = identify(m, Log(ex.t, ex.q, noisy), method=method, check_realisable=False)
    res = identify(m, Log(ex.t, ex.q, noisy * 1e4), method=method, check_realisable=False)
    np.testing.assert_allclose(res.beta / 1e4, ref.beta, rtol=1e-9,
                               atol=1e-9 * np.abs(ref.beta).max())
    assert res.relative_error == pytest.approx(ref.relative_error, rel=1e-9)


@pytest.mark.parametrize("factor, message", [(0.0, "the torques are all zero"),
                                             (1e-8, "the torques are near zero")])
def test_torques_of_nothing_are_refused_as_such(smart3_noisy, tmp_path, capsys, factor,
                                                message):
    """All-zero torques, or 1e-8 of what the model predicts, are no measurement (issue 27:
    called "infeasible" on a feasible problem)."""
    _, ex, noisy = smart3_noisy
    log = tmp_path / "log.csv"
    write_csv(log, ["t", "q1", "q2", "q3", "tau1", "tau2", "tau3"], [ex.t, ex.q, noisy * factor])
    out = tmp_path / "out"
    assert main(["identify", "smart3", str(log), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{log}: {message}" in err and "Traceback" not in err
    assert not out.exists()


def test_solver_failure_is_one_line_naming_the_log(smart3_noisy, tmp_path, capsys,
                                                    monkeypatch):
    import cvxpy

    m, ex, noisy = smart3_noisy
    log = tmp_path / "log.csv"
    write_csv(log, ["t", "q1", "q2", "q3", "tau1", "tau2", "tau3"], [ex.t, ex.q, noisy])

    def fail(self, *a, **kw):
        raise cvxpy.error.SolverError("Solver 'CLARABEL' failed. Try another solver.")

    monkeypatch.setattr(cvxpy.Problem, "solve", fail)
    with pytest.raises(LogError, match=r"log.csv: the physically consistent \(LMI\) fit failed"):
        identify(m, read_log(log, 3))
    out = tmp_path / "out"
    assert main(["identify", "smart3", str(log), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Clarabel found no solution" in err and "Traceback" not in err
    assert not out.exists()


# --------------------------------------------------------------------------- files
def _npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _damaged(kind: str, t, q, tau) -> bytes:
    good = _npz_bytes(t=t, q=q, tau=tau)
    if kind == "directory":  # the central directory cut off
        return good[: good.rfind(b"PK\x01\x02") + 10]
    if kind == "deflate":  # a byte of the compressed data flipped
        data = bytearray(good)
        data[200] ^= 0xFF
        return bytes(data)
    if kind == "complex":
        return _npz_bytes(t=t, q=q + 1j, tau=tau)
    if kind == "structured":
        rec = np.zeros(t.size, dtype=[("a", float), ("b", float)])
        return _npz_bytes(t=t, q=q, tau=rec)
    if kind == "object":
        buf = io.BytesIO()
        np.savez(buf, t=t, q=q, tau=np.array([object()] * t.size))
        return buf.getvalue()
    if kind == "npy":
        buf = io.BytesIO()
        np.save(buf, q)
        return buf.getvalue()
    if kind == "bomb":  # a tiny member declaring (and inflating to) far more than its header
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for name, arr in (("t", t), ("q", q)):
                z.writestr(f"{name}.npy", _npy(arr))
            z.writestr("tau.npy", _npy(tau) + bytes(300 << 20))
        return buf.getvalue()
    raise AssertionError(kind)


def _npy(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


@pytest.mark.parametrize("kind, message", [
    ("directory", "not a readable NPZ (a damaged zip"),
    ("deflate", "cannot be read (a damaged zip member"),
    ("complex", "array 'q' is complex"),
    ("structured", "array 'tau' has dtype"),
    ("object", "array 'tau' has dtype object"),
    ("npy", "a .npy file holds one array"),
    ("bomb", "array 'tau' declares"),
])
def test_damaged_or_odd_npz_is_named(kind, message, smart3_noisy, tmp_path, capsys):
    """Each is one line naming the file and exit 2 (issue 27: BadZipFile and zlib.error
    tracebacks, a complex log silently real, a 3 MB zip inflated to 3.2 GB)."""
    _, ex, noisy = smart3_noisy
    path = tmp_path / "log.npz"
    path.write_bytes(_damaged(kind, ex.t, ex.q, noisy))
    out = tmp_path / "out"
    assert main(["identify", "smart3", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: " in err and message in err and "Traceback" not in err, err
    assert not out.exists()


def _csv(t, q, tau, newline="\n", bom=False) -> bytes:
    lines = ["t,q1,q2,q3,tau1,tau2,tau3"] + [
        ",".join(repr(float(x)) for x in (ti, *qi, *ti_)) for ti, qi, ti_ in zip(t, q, tau,
                                                                               strict=True)]
    return (b"\xef\xbb\xbf" if bom else b"") + newline.join(lines).encode() + newline.encode()


@pytest.mark.parametrize("newline, bom", [("\n", True), ("\r", False), ("\r\n", False),
                                          ("\r\n", True)])
def test_csv_as_spreadsheets_write_it_is_read(newline, bom, smart3_noisy, tmp_path,
                                              monkeypatch):
    """A byte-order mark, CR-only or CRLF line ends, blank lines, read in small blocks (a
    CRLF cut in two between blocks): the same numbers as the plain file."""
    import forcectrl.identification.logfile as lf

    _, ex, noisy = smart3_noisy
    monkeypatch.setattr(lf, "_BLOCK", 4099)  # many blocks, cuts everywhere
    data = _csv(ex.t[:3000], ex.q[:3000], noisy[:3000], newline, bom)
    data = data.replace(newline.encode() * 1, (newline * 2).encode(), 5)  # blank lines
    path = tmp_path / "log.csv"
    path.write_bytes(data)
    log = read_log(path, 3)
    np.testing.assert_array_equal(log.t, ex.t[:3000])
    np.testing.assert_array_equal(log.tau, noisy[:3000])


@pytest.mark.parametrize("content, message", [
    (b"t,q1,q2,q3,tau1,tau2,tau3\n", "no samples, only the header"),
    (b"t,q1,q2,q3,tau1,tau2,tau3\r", "no samples, only the header"),
    (b"", "empty file"),
    (b"t,q1,q2,q3,tau1,tau2,tau3\n0,1,2,3,4,5,6\n0.1,1,2,x,4,5,6\n",
     "line 3, column 4: not a row of 7"),
    (b"t,q1,q2,q3,tau1,tau2,tau3\n0,1,2,3,4,5\n", "line 2: 6 values, the header names 7"),
    (b"\x80\x04\x95pickle", "not UTF-8 text"),
])
def test_bad_csv_lines_are_named(content, message, tmp_path, capsys):
    path = tmp_path / "log.csv"
    path.write_bytes(content)
    assert main(["identify", "smart3", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{path}: {message}" in err and "Traceback" not in err and "Warning" not in err, err


def test_excite_and_identify_agree_on_the_longest_log(tmp_path, monkeypatch, capsys):
    """excite refuses a trajectory longer than identify reads back, and identify reads the
    longest one excite writes (issue 27: excite accepted 5e6 samples, identify refused its
    own 579 MB log)."""
    import forcectrl.identification.logfile as lf

    monkeypatch.setattr(lf, "MAX_SAMPLES", 3000)
    assert lf.max_samples(3) == 3000
    out = tmp_path / "e"
    assert main(["excite", "smart3", "--iterations", "0", "--duration", "3.001",
                 "--out", str(out), "--quiet"]) == 2
    assert "at most 3000 samples" in capsys.readouterr().err
    assert main(["excite", "smart3", "--iterations", "0", "--duration", "3", "--simulate",
                 "smart3", "--out", str(out), "--quiet"]) == 0
    assert read_log(out / "log.csv", 3).t.size == 3000


def test_period_too_short_is_refused(tmp_path, capsys):
    """excite --period 1e-6 (issue 27: OverflowError: math range error)."""
    assert main(["excite", "smart3", "--period", "1e-6", "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err
    assert "samples; at least 2" in err or "quarter of the sample rate" in err, err
    assert "OverflowError" not in err


def test_identified_names_fit_and_never_take_the_robots_own():
    """63 characters gave a name ending in '_', 64 the robot's own name (issue 27)."""
    from modelgen.spec import name_problem

    for robot in ["smart3", "a" * 52 + "_b", "a" * 63, "a" * 64, "a" * 53 + "_identified",
                  "a" * 52 + "_" + "b" * 11]:
        name = identified_name(robot)
        assert name_problem(name) is None and name != robot and len(name) <= 64, (robot, name)
    assert identified_name("smart3") == "smart3_identified"


# --------------------------------------------------------------------------- the tool kept
def _regenerated(tmp_path: Path, robot_args: list[str]) -> tuple:
    """A model generated with ``robot_args``, identified from a noise-free log, and its
    identified spec regenerated."""
    gen, exc, idf, again = (tmp_path / k for k in ("gen", "exc", "idf", "again"))
    assert modelgen_main(["generate", *robot_args, "--out", str(gen)]) == 0
    assert main(["excite", str(gen), "--iterations", "0", "--harmonics", "3", "--duration",
                 "6", "--simulate", str(gen), "--noise", "0", "--out", str(exc),
                 "--quiet"]) == 0
    assert main(["identify", str(gen), str(exc / "log.csv"), "--out", str(idf),
                 "--quiet"]) == 0
    assert modelgen_main(["generate", str(idf / "identified.yaml"), "--out", str(again)]) == 0
    return load_model(gen), load_model(again)


def _same_kinematics(a, b) -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, a.n)
        for f in ("fk", "R", "J", "Jg"):
            x, y = getattr(a, f)(q), getattr(b, f)(q)
            assert np.abs(x - y).max() <= 1e-12 * max(1.0, np.abs(x).max()), f


@pytest.mark.slow
def test_identified_spec_of_a_urdf_file_keeps_the_tool(tmp_path):
    """A URDF file generated with --tool and --tool-rpy: the identified spec carries both
    (and the tip), so the regenerated model's fk, R and J are the nominal's to 1e-12 (issue
    27: the tool point moved by 0.10 m and R by 0.36)."""
    urdf = REPO / "modelgen" / "robots" / "ur5.urdf"
    nominal, again = _regenerated(tmp_path, [str(urdf), "--tip", "tool0", "--tool", "0.01",
                                             "-0.02", "0.1", "--tool-rpy", "0.3",
                                             "1.5707963267948966", "-0.2"])
    _same_kinematics(nominal, again)
    doc = (tmp_path / "idf" / "identified.yaml").read_text()
    assert "tool:" in doc and "tool_rpy:" in doc and "tip: tool0" in doc


def test_identified_spec_of_a_dh_spec_keeps_the_tool_frame(tmp_path):
    spec = tmp_path / "arm.yaml"
    text = (REPO / "modelgen" / "robots" / "smart3.yaml").read_text()
    text = text.replace("name: smart3", "name: tooled")
    assert "tool_rpy" not in text
    text = text.replace("\njoints:", "\ntool_rpy: [0.2, -0.4, 1.1]\njoints:", 1)
    spec.write_text(text)
    nominal, again = _regenerated(tmp_path, [str(spec)])
    _same_kinematics(nominal, again)


# --------------------------------------------------------------------------- memory
_LONG = """
import resource, sys, numpy as np
resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
from forcectrl.cli.commands import main
sys.exit(main(["identify", "smart3", sys.argv[1], "--out", sys.argv[2], "--quiet"]))
"""


@pytest.mark.slow
def test_long_log_identifies_in_a_fixed_memory_budget(tmp_path):
    """1.5e6 samples of a 3-joint arm identify under a 3 GiB address-space limit (issue 27:
    3.1 GB per million samples; MemoryError at 1.5e6): the stack is reduced block by block to
    R factors, so the memory is the log's and one block's."""
    m = load_model("smart3")
    ex = excite(m, ExcitationOptions(max_iterations=0, period=10.0, duration=1500.0))
    assert ex.t.size == 1_500_000
    tau, _ = simulate_log(m, ex, 0.0, 0)
    log = tmp_path / "long.npz"
    np.savez(log, t=ex.t, q=ex.q, tau=tau)
    del ex, tau
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-c", _LONG, str(log), str(tmp_path / "out")],
                          capture_output=True, text=True, env=env, cwd=tmp_path, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    # the filter's settling at each end (forcectrl.identification.logprep.edge) is all that is
    # dropped
    assert rep["samples"] > 1_498_000 and rep["relative_error"] < 1e-4


def test_blocks_give_the_rows_of_the_whole_log(smart3_noisy):
    """The stack built in many small blocks (each filtered over its transient) equals the
    one-block stack to 1e-12: the same estimate."""
    prepare = importlib.import_module("forcectrl.identification.logprep").prepare
    stack = importlib.import_module("forcectrl.identification.stacking").stack
    m, ex, noisy = smart3_noisy
    prep = prepare(Log(ex.t, ex.q, noisy), cutoff=20.0)  # a short transient: many blocks
    whole = stack(m, prep)
    small = stack(m, prep, block_bytes=1)  # blocks of max(4 transients, 1024) samples
    assert len(list(prep.blocks(m, 1))) > 1
    np.testing.assert_allclose(np.abs(small.R), np.abs(whole.R), rtol=0,
                               atol=1e-11 * np.abs(whole.R).max())


def test_semicolons_tabs_and_other_files(smart3_noisy, tmp_path, capsys):
    """A CSV as a spreadsheet writes it in some locales (semicolons, tabs) reads the same;
    a gzip, a spreadsheet (a zip without arrays) and decimal commas are named as such."""
    _, ex, noisy = smart3_noisy
    plain = _csv(ex.t[:500], ex.q[:500], noisy[:500]).decode()
    for sep in (";", "\t"):
        path = tmp_path / "sep.csv"
        path.write_text(plain.replace(",", sep))
        np.testing.assert_array_equal(read_log(path, 3).tau, noisy[:500])
    path = tmp_path / "comma.csv"
    path.write_text("t;q1;q2;q3;tau1;tau2;tau3\n0;1;2;3;4;5;6\n0,1;1;2;3;4;5;6\n")
    with pytest.raises(LogError, match=r"line 3, column 1: .*decimal commas"):
        read_log(path, 3)
    import gzip

    (tmp_path / "log.csv.gz").write_bytes(gzip.compress(plain.encode()))
    with pytest.raises(LogError, match="gzip-compressed; decompress it first"):
        read_log(tmp_path / "log.csv.gz", 3)
    with zipfile.ZipFile(tmp_path / "log.xlsx", "w") as z:
        z.writestr("[Content_Types].xml", "<Types/>")
    with pytest.raises(LogError, match="a zip archive, but not an NPZ.*Export it as CSV"):
        read_log(tmp_path / "log.xlsx", 3)


def test_time_in_milliseconds_and_angles_in_degrees_are_warned_of(smart3_noisy):
    from forcectrl.identification.identify import log_warnings

    m, ex, noisy = smart3_noisy
    assert log_warnings(m, Log(ex.t, ex.q, noisy)) == []
    assert "is t in seconds" in log_warnings(m, Log(ex.t * 1000, ex.q, noisy))[0]
    deg = log_warnings(m, Log(ex.t, np.degrees(ex.q) * 3, noisy))
    assert deg and all("is q in radians (not degrees)" in w for w in deg)


@pytest.mark.parametrize("bad, message", [
    (lambda t, q, tau: Log(t, q[:, :2], tau), r"q has shape \(6000, 2\), expected \(6000, 3\)"),
    (lambda t, q, tau: Log(t[:, None], q, tau), r"t has shape \(6000, 1\), expected \(N,\)"),
    (lambda t, q, tau: Log(t, q + 0j, tau), "q holds complex128 values"),
    (lambda t, q, tau: Log(t, q, tau.astype(str)), "tau holds <U32 values"),
])
def test_a_log_made_in_python_is_checked(smart3_noisy, bad, message):
    m, ex, noisy = smart3_noisy
    with pytest.raises(LogError, match=message):
        identify(m, bad(ex.t, ex.q, noisy))


def test_no_figure_goes_into_a_model_folder(tmp_path, capsys):
    """An output file inside a folder the command reads (the model's) is refused, even
    with --force: ``show --out generated/<robot>/manifest.json --force`` would overwrite
    the model's manifest."""
    import shutil

    model = tmp_path / "model"
    shutil.copytree(REPO / "generated" / "smart3", model)
    before = (model / "manifest.json").read_bytes()
    assert main(["show", "paper_adaptive", "--set", f"robot={model}", "--figure",
                 str(model / "manifest.json"), "--force"]) == 2
    assert "lies inside" in capsys.readouterr().err
    assert (model / "manifest.json").read_bytes() == before


@pytest.mark.parametrize("flag, value", [("--velocity-limit", "1e300"),
                                         ("--acceleration-limit", "1e300"),
                                         ("--position-range", "1e5"), ("--rate", "1e9")])
def test_excite_options_are_bounded_as_an_arms(flag, value, tmp_path, capsys):
    try:
        rc = main(["excite", "smart3", flag, value, "--out", str(tmp_path / "e")])
    except SystemExit as exc:  # refused by the argument parser
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert "beyond the" in err or "must be in (0" in err, err
    assert not (tmp_path / "e").exists()
