"""Measured logs of joint positions and torques: reading and checking CSV and NPZ files.

A log is ``t, q1..qn, tau1..taun`` (optionally ``qd*`` and ``qdd*``), a CSV with that header
or an NPZ with arrays ``t`` (N,), ``q``, ``tau`` (and ``qd``, ``qdd``) of shape (N, n).
Every file is read as a user's input, bounded before it is held in memory:

* at most :func:`max_samples` samples for n joints (:data:`MAX_SAMPLES`, fewer for arms
  of more than 7 joints: :data:`MAX_VALUES` values in all), the bound ``forcectrl excite``
  keeps too, so that every log it writes is read back; a file larger than
  :func:`max_file_bytes` is refused before it is read;
* a CSV is read in blocks of lines (UTF-8, a byte-order mark as spreadsheets write it
  skipped, ``\\n``, ``\\r\\n`` or ``\\r`` line ends, blank lines skipped, values separated by
  commas, or by semicolons or tabs as the header is), the sample bound checked as it goes,
  each bad line named;
* an NPZ's members are checked from the zip directory and each array's ``.npy`` header
  (name, dtype, shape, declared size) before anything is inflated: real numbers only
  (complex, structured and object arrays are refused), no pickles, a zip member whose
  declared size does not fit its header refused, a damaged zip or deflate stream one line.

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "log.csv").write_bytes(b"\\xef\\xbb\\xbft,q1,tau1\\r0,0.1,1\\r0.01,0.2,2\\r")
>>> log = read_log(d / "log.csv", 1)
>>> log.t.tolist(), log.tau[:, 0].tolist()
([0.0, 0.01], [1.0, 2.0])
"""

from __future__ import annotations

import csv
import io
import math
import re
import warnings
import zipfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from forcectrl.io.errors import InputError
from forcectrl.io.safeio import open_regular

__all__ = ["MAX_SAMPLES", "MAX_VALUES", "Log", "LogError", "check_log", "joint_side",
           "log_columns", "max_file_bytes", "max_samples", "motor_side", "read_log"]

#: most samples of a log (``forcectrl excite`` writes at most as many)
MAX_SAMPLES = 5_000_000
#: most values of a log's columns t, q, qd, qdd, tau together (1.2 GB of float64)
MAX_VALUES = 150_000_000
#: bytes a CSV value may take on average (``%.17g`` of a negative number with an exponent
#: takes 24, with its separator 25)
_VALUE_BYTES = 32
#: the longest line of a CSV log
_MAX_LINE = 1 << 20
#: bytes read at a time
_BLOCK = 1 << 24


class LogError(InputError):
    """A log that cannot be used: the message names the file, column or sample."""


@dataclass(frozen=True)
class Log:
    """Measured samples: t (N,), q and tau (N, n), optionally qd and qdd (N, n)."""

    t: np.ndarray
    """Sample times (s), increasing (evenly spaced once
    :func:`forcectrl.identification.logprep.regularize`
    has been applied)."""
    q: np.ndarray
    """Joint positions."""
    tau: np.ndarray
    """Joint torques (forces for prismatic joints)."""
    qd: np.ndarray | None = None
    """Joint velocities, if measured."""
    qdd: np.ndarray | None = None
    """Joint accelerations, if measured."""
    source: str = "log"
    """Where it came from, for messages."""


def joint_side(log: Log, R: np.ndarray) -> Log:
    """A motor-side log (motor angles ``q_m``, motor torques ``tau_m``, as a drive records
    them) on the joint side of a transmission ``q_m = R q``
    (:mod:`modelgen.transmission`): ``q = R^-1 q_m`` (and its rates), ``tau = R^T tau_m``
    (power balance: ``tau^T qd = tau_m^T qd_m``)."""
    R = np.asarray(R, dtype=float)

    def back(x: np.ndarray | None) -> np.ndarray | None:
        return None if x is None else np.linalg.solve(R, np.asarray(x).T).T

    return Log(log.t, back(log.q), np.asarray(log.tau) @ R, back(log.qd), back(log.qdd),
               log.source)


def motor_side(log: Log, R: np.ndarray) -> Log:
    """A joint-side log as a drive behind the transmission ``q_m = R q`` records it, the
    inverse of :func:`joint_side`: ``q_m = R q`` (and its rates), ``tau_m = R^-T tau``."""
    R = np.asarray(R, dtype=float)

    def forth(x: np.ndarray | None) -> np.ndarray | None:
        return None if x is None else np.asarray(x) @ R.T

    return Log(log.t, forth(log.q), np.linalg.solve(R.T, np.asarray(log.tau).T).T,
               forth(log.qd), forth(log.qdd), log.source)


def log_columns(n: int) -> int:
    """The most columns a log of n joints has: t, q, qd, qdd, tau."""
    return 1 + 4 * n


def max_samples(n: int) -> int:
    """The most samples of a log of n joints: :data:`MAX_SAMPLES`, or fewer where every
    column together would pass :data:`MAX_VALUES`."""
    return min(MAX_SAMPLES, MAX_VALUES // log_columns(n))


def max_file_bytes(n: int) -> int:
    """The largest log file read for n joints: :func:`max_samples` rows of every column at
    :data:`_VALUE_BYTES` bytes a value (an NPZ of float64 arrays is smaller)."""
    return max_samples(n) * log_columns(n) * _VALUE_BYTES + (1 << 20)


def _columns(header: list[str], n: int, source: str, timed: bool = True
             ) -> dict[str, list[int]]:
    names = [h.strip() for h in header]
    if not timed and "t" in names:
        raise LogError(f"{source}: has a time column t; a sample rate (--rate) is for a log "
                       f"without one")
    want = {"t": ["t"], "q": [f"q{i + 1}" for i in range(n)],
            "tau": [f"tau{i + 1}" for i in range(n)]}
    if not timed:
        del want["t"]
    elif "t" not in names:
        raise LogError(f"{source}: column t is missing (a log without a time column takes its "
                       f"sample rate: --rate HZ)")
    opt = {"qd": [f"qd{i + 1}" for i in range(n)], "qdd": [f"qdd{i + 1}" for i in range(n)]}
    known = {c for cols in (*want.values(), *opt.values()) for c in cols}
    extra = [c for c in names if c not in known]
    if extra:
        raise LogError(f"{source}: column {extra[0]!r} is not one of t, q1..q{n}, tau1..tau{n}, "
                       f"qd1..qd{n}, qdd1..qdd{n} (the model has n = {n} joints)")
    if len(set(names)) != len(names):
        raise LogError(f"{source}: a column name appears twice")
    out = {}
    for key, cols in want.items():
        missing = [c for c in cols if c not in names]
        if missing:
            raise LogError(f"{source}: column {missing[0]} is missing (the model has n = {n} "
                           f"joints: t, q1..q{n}, tau1..tau{n})")
        out[key] = [names.index(c) for c in cols]
    for key, cols in opt.items():
        present = [c for c in cols if c in names]
        if present and len(present) != n:
            raise LogError(f"{source}: {key} columns must be all of {cols[0]}..{cols[-1]} or none")
        if present:
            out[key] = [names.index(c) for c in cols]
    return out


def _line_blocks(fh, source: str) -> Iterator[tuple[int, list[str]]]:
    """The file's lines in blocks, each with the number of its first line (from 1): cut at
    line ends only (never inside a UTF-8 sequence or a ``\\r\\n``): at the last ``\\n``,
    or in a file of ``\\r`` line ends at the last ``\\r``."""
    pending, first = b"", 1
    while True:
        data = fh.read(_BLOCK)
        if not data:
            if pending:
                yield first, _decode(pending, source, first).splitlines()
            return
        data = pending + data
        cut = data.rfind(b"\n") + 1 or data.rfind(b"\r") + 1
        pending = data[cut:]
        if len(pending) > _MAX_LINE:
            raise LogError(f"{source}: line {first}: longer than {_MAX_LINE} bytes: not a log")
        if cut:
            lines = _decode(data[:cut], source, first).splitlines()
            yield first, lines
            first += len(lines)


def _decode(data: bytes, source: str, first: int) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = first + data[:exc.start].count(b"\n")
        raise LogError(f"{source}: not UTF-8 text near line {line} (a CSV with a header "
                       f"t, q1..qn, tau1..taun, or an NPZ, is expected)") from None


#: where numpy's loadtxt says a row went wrong (0-based for a value it cannot convert,
#: 1-based for a change of the number of columns), and the column (1-based)
_ROW = re.compile(r"\s*at row (\d+)(?:, column (\d+))?\.?")


def _parse_rows(lines: list[str], numbers: list[int], width: int, source: str,
                delimiter: str = ",") -> np.ndarray:
    """The rows of numbers of ``lines`` (file line ``numbers``), each of ``width`` values."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            arr = np.loadtxt(lines, delimiter=delimiter, ndmin=2, dtype=float)
    except ValueError as exc:
        detail = str(exc).splitlines()[0]
        m = _ROW.search(detail)
        convert = detail.startswith("could not convert")
        k = (int(m[1]) - (0 if convert else 1)) if m else -1
        if not 0 <= k < len(lines):
            raise LogError(f"{source}: lines {numbers[0]}..{numbers[-1]}: not rows of "
                           f"{width} numbers ({detail})") from None
        if not convert:
            got = len(lines[k].split(delimiter))
            raise LogError(f"{source}: line {numbers[k]}: {got} values, the header names "
                           f"{width} columns") from None
        comma = (", decimal commas? write decimal points" if delimiter != "," and "," in
                 lines[k] else "")
        raise LogError(f"{source}: line {numbers[k]}, column {m[2]}: not a row of {width} "
                       f"numbers ({_ROW.sub('', detail).strip(' ,.')}{comma})") from None
    if arr.shape[1] != width:
        raise LogError(f"{source}: line {numbers[0]}: {arr.shape[1]} values, the header names "
                       f"{width} columns")
    return arr


def _delimiter(header: str) -> str:
    """The header's separator: a comma, or a semicolon or a tab as spreadsheets write them
    in some locales."""
    for d in (",", ";", "\t"):
        if d in header:
            return d
    return ","


def _read_csv(fh, n: int, source: str, timed: bool = True) -> dict[str, np.ndarray]:
    header: list[str] | None = None
    parts: list[np.ndarray] = []
    rows = 0
    for first, lines in _line_blocks(fh, source):
        numbers = [first + i for i, line in enumerate(lines) if line.strip()]
        body = [lines[k - first] for k in numbers]
        if header is None:
            if not body:
                continue
            head = body.pop(0).lstrip("\ufeff")  # a spreadsheet's byte-order mark
            numbers.pop(0)
            delimiter = _delimiter(head)
            header = next(csv.reader([head], delimiter=delimiter))
            cols = _columns(header, n, source, timed)
        if not body:
            continue
        if rows + len(body) > max_samples(n):
            raise LogError(f"{source}: more than {max_samples(n)} samples (line "
                           f"{numbers[-1]}): the most a log of {n} joints may hold; split it")
        parts.append(_parse_rows(body, numbers, len(header), source, delimiter))
        rows += len(body)
    if header is None:
        raise LogError(f"{source}: empty file")
    if not rows:
        raise LogError(f"{source}: no samples, only the header")
    arr = np.concatenate(parts) if len(parts) > 1 else parts[0]
    del parts
    return {k: arr[:, idx] if k != "t" else arr[:, idx[0]] for k, idx in cols.items()}


_ARRAYS = ("t", "q", "tau", "qd", "qdd")


def _npy_header(member, name: str, source: str) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype from a ``.npy`` member's header (nothing of the data is read)."""
    try:
        version = np.lib.format.read_magic(member)
        read = {(1, 0): np.lib.format.read_array_header_1_0,
                (2, 0): np.lib.format.read_array_header_2_0}.get(version)
        if read is None:
            raise ValueError(f"npy format version {version}")
        shape, _, dtype = read(member)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise LogError(f"{source}: array {name!r} has no readable .npy header "
                       f"({str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__})"
                       ) from None
    return tuple(shape), dtype


def _check_member(info: zipfile.ZipInfo, shape: tuple[int, ...], dtype: np.dtype, n: int,
                  N: int | None, source: str) -> None:
    """Refuse a member whose dtype, shape (N samples, from ``t``) or declared size does not
    make it a log's array."""
    name = info.filename[:-4]
    if dtype.hasobject or dtype.fields is not None:
        raise LogError(f"{source}: array {name!r} has dtype {dtype} (objects or records); "
                       f"joint data are real numbers")
    if dtype.kind == "c":
        raise LogError(f"{source}: array {name!r} is complex ({dtype}); joint data are real "
                       f"numbers")
    if dtype.kind not in "fiu":
        raise LogError(f"{source}: array {name!r} has dtype {dtype}; joint data are real "
                       f"numbers")
    rows = "N" if N is None else N
    expected = (rows,) if name == "t" else (rows, n)
    if len(shape) != len(expected) or shape[1:] != expected[1:] or (
            N is not None and shape[0] != N):
        raise LogError(f"{source}: {name} has shape {shape}, expected "
                       f"({', '.join(map(str, expected))}{',' if len(expected) == 1 else ''}) "
                       f"(n = {n})")
    if shape[0] > max_samples(n):
        raise LogError(f"{source}: {shape[0]} samples, more than the {max_samples(n)} a log of "
                       f"{n} joints may hold")
    need = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if info.file_size > need + 65536:
        raise LogError(f"{source}: array {name!r} declares {info.file_size} bytes in the "
                       f"zip, its header {shape} {dtype} needs {need}: not a log")


_BAD_ZIP = (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError)


def _members(zf: zipfile.ZipFile, n: int, source: str, timed: bool = True
             ) -> dict[str, zipfile.ZipInfo]:
    """The log's members by array name, each checked from its ``.npy`` header before any
    data is inflated."""
    infos: dict[str, zipfile.ZipInfo] = {}
    headers = {}
    if not any(i.filename.endswith(".npy") for i in zf.infolist()):
        held = ", ".join(i.filename for i in zf.infolist()[:3])
        raise LogError(f"{source}: a zip archive, but not an NPZ of t, q, tau (it holds "
                       f"{held or 'nothing'}): a spreadsheet? Export it as CSV")
    for info in zf.infolist():
        name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
        if name not in _ARRAYS or not info.filename.endswith(".npy"):
            raise LogError(f"{source}: array {name!r} is not one of t, q, tau, qd, qdd")
        if name in infos:
            raise LogError(f"{source}: array {name!r} appears twice")
        try:
            with zf.open(info) as member:
                headers[name] = _npy_header(member, name, source)
        except _BAD_ZIP as exc:
            raise LogError(f"{source}: array {name!r} cannot be read (a damaged zip member: "
                           f"{str(exc)[:120] or type(exc).__name__})") from None
        infos[name] = info
    if not timed and "t" in infos:
        raise LogError(f"{source}: has a time array t; a sample rate (--rate) is for a log "
                       f"without one")
    for k in ("t", "q", "tau") if timed else ("q", "tau"):
        if k not in infos:
            raise LogError(f"{source}: array {k!r} is missing (t, q, tau; optionally qd, qdd"
                           + ("; a log without t takes its sample rate: --rate HZ)"
                              if k == "t" else ")"))
    first = "t" if timed else "q"
    _check_member(infos[first], *headers[first], n, None, source)
    N = headers[first][0][0]
    for name, info in infos.items():
        _check_member(info, *headers[name], n, N, source)
    return infos


def _read_npz(fh, n: int, source: str, timed: bool = True) -> dict[str, np.ndarray]:
    try:
        zf = zipfile.ZipFile(fh)
    except _BAD_ZIP as exc:
        raise LogError(f"{source}: not a readable NPZ (a damaged zip: {exc})") from None
    got: dict[str, np.ndarray] = {}
    with zf:
        for name, info in _members(zf, n, source, timed).items():
            try:
                with zf.open(info) as member:
                    got[name] = np.asarray(np.lib.format.read_array(member, allow_pickle=False),
                                           dtype=float)
            except _BAD_ZIP as exc:
                raise LogError(f"{source}: array {name!r} cannot be read (a damaged zip "
                               f"member: {str(exc)[:120] or type(exc).__name__})") from None
    return got


def read_log(path: str | Path, n: int, rate: float | None = None) -> Log:
    """Read a CSV (header ``t, q1..qn, tau1..taun``, optionally ``qd*``, ``qdd*``) or NPZ
    (``t, q, tau``, optionally ``qd, qdd``) log of an n-joint arm, checked.

    Parameters
    ----------
    path : str or Path
        The file.
    n : int
        The arm's joints.
    rate : float, optional
        The sample rate (Hz) of a log without a time column, as a drive's recorder writes
        them: sample k is at ``t = k / rate``. A log with a time column is refused with it.

    Raises
    ------
    LogError
        Wrong columns or arrays for n, a bad line, non-finite values, t going back, more
        than :data:`MAX_SAMPLES` samples, a damaged or non-log file, a rate that is not a
        positive frequency.
    """
    path = Path(path)
    source = str(path)
    if rate is not None and not (isinstance(rate, int | float) and not isinstance(rate, bool)
                                 and math.isfinite(rate) and 0 < rate <= 1e6):
        raise LogError(f"{source}: the sample rate must be a frequency in (0, 1e6] Hz, got "
                       f"{rate!r}")
    try:
        with open_regular(path) as fh:
            size = fh.seek(0, io.SEEK_END)
            fh.seek(0)
            if size > max_file_bytes(n):
                raise LogError(f"{source}: {size} bytes, larger than the {max_file_bytes(n)} "
                               f"bytes of {max_samples(n)} samples of {n} joints")
            magic = fh.read(6)
            fh.seek(0)
            if magic.startswith(b"\x1f\x8b"):
                raise LogError(f"{source}: gzip-compressed; decompress it first (a CSV or an "
                               f"NPZ is read)")
            if magic.startswith(b"\x93NUMPY"):
                raise LogError(f"{source}: a .npy file holds one array; a log is an NPZ (t, q, "
                               f"tau[, qd, qdd]) or a CSV")
            got = (_read_npz(fh, n, source, rate is None) if magic.startswith(b"PK\x03\x04")
                   else _read_csv(fh, n, source, rate is None))
    except OSError as exc:  # unreadable, not a regular file
        raise LogError(f"{source}: cannot be read ({exc.strerror or exc})") from None
    if rate is not None:
        got["t"] = np.arange(got["q"].shape[0]) / float(rate)
    log = Log(got["t"], got["q"], got["tau"], got.get("qd"), got.get("qdd"), source)
    check_log(log, even=False)  # as recorded: forcectrl.identification.logprep evens the clock
    return log


def _check_arrays(log: Log, n: int | None) -> None:
    """Refuse arrays of the wrong kind or shape (a :class:`Log` made in Python)."""
    t = np.asarray(log.t)
    if t.ndim != 1:
        raise LogError(f"{log.source}: t has shape {t.shape}, expected (N,)")
    n = n if n is not None else (np.shape(log.q)[1] if np.ndim(log.q) == 2 else None)
    for k in ("t", "q", "tau", "qd", "qdd"):
        v = getattr(log, k)
        if v is None:
            continue
        kind = np.asarray(v).dtype.kind
        if kind not in "fiu":
            raise LogError(f"{log.source}: {k} holds {np.asarray(v).dtype} values; joint data "
                           f"are real numbers")
        if k != "t" and np.shape(v) != (t.size, n):
            raise LogError(f"{log.source}: {k} has shape {np.shape(v)}, expected "
                           f"({t.size}, {n}) (n = {n})")


def check_log(log: Log, n: int | None = None, even: bool = True) -> None:
    """Raise LogError for arrays of the wrong kind or shape (n joints, if given), NaN or
    inf, or t that is not increasing and (``even``) evenly spaced; with ``even=False`` (a
    log as recorded, :func:`forcectrl.identification.logprep.regularize`) t may repeat a stamp and
    step
    unevenly, but never go back."""
    _check_arrays(log, n)
    for k in ("t", "q", "tau", "qd", "qdd"):
        v = getattr(log, k)
        if v is None:
            continue
        bad = np.argwhere(~np.isfinite(v))
        if bad.size:
            row = int(bad[0][0])
            raise LogError(f"{log.source}: {k} is not finite at sample {row} "
                           f"(t = {log.t[row] if np.isfinite(log.t[row]) else 'nan'})")
    if log.t.size < 2:
        raise LogError(f"{log.source}: {log.t.size} samples")
    if log.t.size > max_samples(log.q.shape[1] if log.q.ndim == 2 else 1):
        raise LogError(f"{log.source}: {log.t.size} samples, more than the "
                       f"{max_samples(log.q.shape[1] if log.q.ndim == 2 else 1)} a log holds")
    dt = np.diff(log.t)
    back = dt < 0 if not even else dt <= 0
    if np.any(back):
        k = int(np.argmax(back))
        raise LogError(f"{log.source}: t is not increasing at sample {k + 1} "
                       f"(t = {log.t[k + 1]:g} after {log.t[k]:g})")
    if not even:
        return
    h = float(np.median(dt))
    if np.max(np.abs(dt - h)) > 1e-3 * h:
        k = int(np.argmax(np.abs(dt - h)))
        raise LogError(f"{log.source}: t is unevenly spaced at sample {k + 1} (step "
                       f"{dt[k]:g} s, the median step is {h:g} s); resample the log first")
