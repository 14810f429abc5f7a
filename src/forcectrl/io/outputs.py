"""Output folders and files that never lose a user's data.

Every command that writes results (``modelgen generate``, ``forcectrl simulate``,
``paper``, ``export-c``, ``analyze --figure``) goes through this module. Its rules:

* Nothing the tool did not write is ever deleted. A folder the tool wrote carries a marker
  file, :data:`MARKER`, listing every file written into it. An existing folder is replaced
  only when it is empty or holds nothing but the files of its marker; any other folder is
  refused (:class:`OutputError`), unless ``force`` is given, in which case the new files are
  written *into* it, beside the user's files, and nothing else is touched: a new file with
  the name of a file the tool did not write is refused, never written over it.
* The current working directory and its parents are never replaced, and an existing file is
  never taken as an output folder.
* Writability is checked before the work starts (:func:`plan_output`), so a long run does
  not end in a permission error.
* The replacement is atomic: the new content is built in a hidden sibling
  ``.<name>.tmp-*`` and renamed into place; the old folder is first renamed to
  ``.<name>.old-*`` and removed after the swap. A run killed between the two renames leaves
  the old copy, which the next run (or :func:`recover`) puts back. Hidden siblings of ours
  (named exactly ``.<name>.tmp-`` or ``.<name>.old-`` and 12 hex digits, and marked) that are
  older than :data:`STALE_SECONDS` are removed. Two runs racing into one new folder both
  finish; the later replaces the earlier one's folder.
* New folders follow the user's umask.

Examples
--------
>>> import tempfile, pathlib
>>> root = pathlib.Path(tempfile.mkdtemp())
>>> (root / "mine").mkdir(); _ = (root / "mine" / "thesis.tex").write_text("...")
>>> try:
...     plan_output(root / "mine")
... except OutputError as exc:
...     print(str(exc).split(": ", 1)[1][:59])
the folder holds files forcectrl did not write (thesis.tex)
>>> out = plan_output(root / "run")
>>> write_folder(out, lambda tmp: (tmp / "metrics.json").write_text("{}"))
['metrics.json']
"""

from __future__ import annotations

import errno
import json
import os
import re
import secrets
import shutil
import time
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from forcectrl.io import interrupt
from forcectrl.io.errors import InputError
from forcectrl.io.safeio import open_regular, read_bounded

__all__ = [
    "MARKER",
    "STALE_SECONDS",
    "FilePlan",
    "OutputError",
    "OutputPlan",
    "our_files",
    "plan_file",
    "plan_output",
    "recover",
    "write_file",
    "write_folder",
]

#: marker file of every folder written through this module: ``{"tool", "files"}``
MARKER = ".forcectrl-output.json"
#: hidden ``.tmp-*``/``.old-*`` siblings of ours older than this are garbage (s)
STALE_SECONDS = 3600.0
_TOOLS = ("forcectrl", "modelgen")
#: largest marker (or legacy manifest) read, bytes
_MARKER_MAX = 16 << 20
#: the hidden working folders of ours: ``.<name>.tmp-<12 hex>`` and ``.<name>.old-<12 hex>``
_WORK_NAME = re.compile(r"\.(?P<name>.+)\.(?P<kind>tmp|old)-[0-9a-f]{12}")
#: the suffix those names add to a folder's name, bytes
_WORK_SUFFIX = len(".") + len(".tmp-") + 12
_NAME_MAX = 255


class OutputError(InputError):
    """An output location that cannot be used as asked (the message names it and says why)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _entries(folder: Path) -> Iterator[list[str]]:
    """Relative paths (posix) of the entries below ``folder``, one list per folder walked:
    files, links to folders (entries of their own, never followed) and empty folders."""
    for dirpath, dirnames, filenames in os.walk(folder):
        rel = Path(dirpath).relative_to(folder)
        names = [(rel / f).as_posix() for f in filenames]
        names += [(rel / d).as_posix() for d in dirnames if (Path(dirpath) / d).is_symlink()]
        if not filenames and not dirnames and rel != Path("."):
            names.append(rel.as_posix() + "/")  # an empty folder is an entry too
        yield names


def _files_under(folder: Path) -> set[str]:
    """Every entry below ``folder`` (see :func:`_entries`)."""
    return {name for names in _entries(folder) for name in names}


def our_files(folder: Path) -> set[str] | None:
    """The files the tool wrote into ``folder`` (from its marker), or None if none is ours.

    Folders written by older versions of ``modelgen`` carry no marker; their ``manifest.json``
    (with ``generator.name == "modelgen"`` and the ``files`` it hashed) counts as one.
    """
    try:
        data = json.loads(read_bounded(folder / MARKER, _MARKER_MAX).decode("utf-8"))
        if (isinstance(data, dict) and data.get("tool") in _TOOLS
                and isinstance(data.get("files"), list)
                and all(isinstance(f, str) for f in data["files"])):
            return {*data["files"], MARKER}
    except (OSError, ValueError, RecursionError):
        pass
    try:
        data = json.loads(read_bounded(folder / "manifest.json", _MARKER_MAX).decode("utf-8"))
        if (isinstance(data, dict) and isinstance(data.get("generator"), dict)
                and data["generator"].get("name") == "modelgen"
                and isinstance(data.get("files"), dict)):
            return {*data["files"], "manifest.json"}
    except (OSError, ValueError, RecursionError):
        pass
    return None


def _foreign(folder: Path, limit: int = 100) -> list[str]:
    """Entries below ``folder`` that the tool did not write (sorted; at most about ``limit``).

    A folder without our marker is foreign as a whole: its top-level entries are listed
    without walking it (a home folder would take minutes). A folder of ours is walked, and
    the walk stops once ``limit`` foreign entries are found.
    """
    ours = our_files(folder)
    if ours is None:
        out = []
        with os.scandir(folder) as entries:
            for entry in entries:
                out.append(entry.name + ("/" if entry.is_dir(follow_symlinks=False) else ""))
                if len(out) >= limit:
                    break
        return sorted(out)
    found: list[str] = []
    for names in _entries(folder):
        found += [x for x in names if x not in ours]
        if len(found) >= limit:
            break
    return sorted(found)


def _write_marker(folder: Path, tool: str, files: set[str] | None = None) -> None:
    files = _files_under(folder) - {MARKER} if files is None else files
    (folder / MARKER).write_text(json.dumps({"tool": tool, "files": sorted(files)}, indent=1)
                                 + "\n", encoding="utf-8")


def _siblings(target: Path) -> list[Path]:
    """Hidden ``.<name>.tmp-*`` / ``.<name>.old-*`` siblings of ``target`` that are ours."""
    try:
        entries = list(target.parent.iterdir())
    except OSError:
        return []
    return [p for p in entries if _is_work(p, target.name) and p.is_dir() and not p.is_symlink()
            and our_files(p) is not None]


def _is_work(p: Path, name: str | None = None) -> bool:
    """Whether ``p`` is named as a working folder of ours (of the folder ``name``, if
    given): ``.<name>.tmp-`` or ``.<name>.old-`` and 12 hex digits, nothing else (a user's
    ``.first.old-keep`` is not ours, whatever it holds)."""
    m = _WORK_NAME.fullmatch(p.name)
    return m is not None and (name is None or m["name"] == name)


def _sweep_stale(parent: Path) -> None:
    """Remove our hidden ``.*.tmp-*`` / ``.*.old-*`` folders older than an hour."""
    try:
        entries = list(parent.iterdir())
    except OSError:
        return
    now = time.time()
    for p in entries:
        if not _is_work(p):
            continue
        try:
            old = now - p.lstat().st_mtime > STALE_SECONDS
        except OSError:
            continue
        if old and p.is_dir() and not p.is_symlink() and (our_files(p) is not None
                                                          or _empty_work(p)):
            shutil.rmtree(p, ignore_errors=True)


def recover(target: str | os.PathLike) -> bool:
    """Put back a folder of ours that a killed replacement left only as ``.<name>.old-*``.

    Returns True when ``target`` was restored. Only a missing ``target`` is restored, from the
    newest ``.old-*`` sibling that carries our marker.
    """
    target = Path(target)
    if target.exists() or target.is_symlink():
        return False
    olds = [p for p in _siblings(target) if ".old-" in p.name]
    if not olds:
        return False
    newest = max(olds, key=lambda p: p.stat().st_mtime)
    try:
        os.replace(newest, target)
    except OSError:
        return False
    return True


@dataclass(frozen=True)
class OutputPlan:
    """A checked output folder (see :func:`plan_output`)."""

    path: Path
    """The folder, absolute."""
    merge: bool
    """True when the folder holds files of someone else's and ``force`` was given: new files
    are written into it beside them instead of replacing the folder."""
    tool: str
    """``forcectrl`` or ``modelgen``, recorded in the marker."""


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists():
        p = p.parent
    return p


def _probe_writable(folder: Path, what: Path) -> None:
    """Create and remove a hidden folder in ``folder`` (the real test of writability)."""
    if not folder.is_dir():
        raise OutputError(f"{what}: {folder} is not a folder")
    probe = folder / f".forcectrl-probe-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        probe.mkdir()
        probe.rmdir()
    except OSError as exc:
        raise OutputError(f"{what}: cannot write to {folder} ({exc.strerror or exc})") from None


def plan_output(out: str | os.PathLike, *, force: bool = False,
                tool: str = "forcectrl", expect: Iterable[str] = (),
                inputs: Iterable[str | os.PathLike | None] = ()) -> OutputPlan:
    """Check an output folder before any work is done.

    Parameters
    ----------
    out : path
        The folder to write (created, or replaced as a whole).
    force : bool
        Write into a non-empty folder that is not ours, beside its files. Nothing is
        deleted or replaced: a file of the same name that the tool did not write is refused
        (here for the names in ``expect``, and for every name when the files are moved in).
    tool : str
        Recorded in the marker.
    expect : iterable of str
        The files the work will write (relative paths), where known: a clash with a file
        of someone else's is then refused before the work starts.
    inputs : iterable of paths
        The files and folders the command reads (a log, a spec, a scenario, a model
        folder; None entries are skipped): ``out`` that is one of them or holds one is
        refused, even with ``force``, since replacing it would delete the command's own
        input.

    Raises
    ------
    OutputError
        If ``out`` is an existing file, a link to nothing, a name too long for the file
        system, the current folder or one of its parents, a folder holding files the tool
        did not write (without ``force``; with it, one of the same name as a file to be
        written), a folder holding one of ``inputs``, or cannot be written.
    """
    raw = Path(out)
    path = Path(os.path.abspath(raw))
    _check_name(path, raw)
    if path.is_symlink() and not path.exists():
        raise OutputError(f"{raw}: is a symbolic link to nothing ({os.readlink(path)}); "
                          f"remove it or choose another --out")
    if path.is_symlink() and path.is_dir():
        path = path.resolve()
        _check_name(path, raw)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{raw}: is an existing file, not a folder; choose another --out")
    cwd = Path.cwd().resolve()
    real = path.resolve()
    if real == cwd or real in cwd.parents:
        raise OutputError(f"{raw}: is the current folder or one of its parents, which is never "
                          f"replaced; choose a new or empty subfolder as --out")
    if real == Path(real.anchor):
        raise OutputError(f"{raw}: the file-system root is never an output folder")
    _check_inputs(real, raw, inputs)
    recover(path)
    merge = False
    if path.is_dir():
        foreign = _foreign(path)
        if foreign and not force:
            more = len(foreign) - 5
            shown = ", ".join(foreign[:5]) + (f" and {more}{'+' if len(foreign) >= 100 else ''}"
                                              f" more" if more > 0 else "")
            raise OutputError(f"{raw}: the folder holds files {tool} did not write ({shown}); "
                              f"choose another --out, or pass --force to write into it beside "
                              f"them")
        merge = bool(foreign)
        if merge:
            _check_merge(path, raw, expect)
    _probe_writable(path if merge else _nearest_existing(path.parent), raw)
    if not merge and path.is_dir():  # replacing it renames it: that needs the folder itself
        _probe_writable(path, raw)
    return OutputPlan(path, merge, tool)


def _check_inputs(real: Path, raw: Path, inputs: Iterable[str | os.PathLike | None]) -> None:
    """Refuse an output (folder or file, resolved) that is one of the command's inputs,
    holds one, or lies inside an input folder (a model folder's files are its input)."""
    for given in inputs:
        if given is None:
            continue
        inp = Path(os.path.abspath(given)).resolve()
        what = ("is" if inp == real else "holds" if real in inp.parents else
                "lies inside" if inp in real.parents else None)
        if what is not None:
            raise OutputError(f"{raw}: {what} {given}, which this command reads; a command "
                              f"never writes over or into its own input, even with --force: "
                              f"choose another output")


def _check_name(path: Path, raw: Path) -> None:
    """Refuse a folder name the file system cannot take with our working suffix."""
    name = os.fsencode(path.name)
    if len(name) + _WORK_SUFFIX > _NAME_MAX:
        raise OutputError(f"{_show(raw)}: the folder name has {len(name)} bytes; at most "
                          f"{_NAME_MAX - _WORK_SUFFIX} can be used (the file system takes "
                          f"{_NAME_MAX}, and the tool's working copy adds {_WORK_SUFFIX})")
    if len(os.fsencode(str(path))) + _WORK_SUFFIX >= 4096:
        raise OutputError(f"{_show(raw)}: the path is too long for the file system")


def _show(path: Path | str, limit: int = 120) -> str:
    """A path for a message, cut to ``limit`` characters."""
    text = str(path)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _check_merge(path: Path, raw: Path, names: Iterable[str]) -> None:
    """Refuse a ``--force`` write into ``path`` that would replace a file of someone else's
    (one of ``names``), or whose marker name is taken by a file that is not our marker."""
    ours, marker = our_files(path), path / MARKER
    if ours is None and (marker.exists() or marker.is_symlink()):
        raise OutputError(f"{raw}: {MARKER} in it is not a marker forcectrl wrote; nothing "
                          f"is written into this folder, even with --force")
    ours = ours or set()
    clash = sorted(n for n in names if n not in ours
                   and ((path / n).exists() or (path / n).is_symlink()))
    if clash:
        one = len(clash) == 1
        raise OutputError(f"{raw}: {', '.join(clash[:5])} in it {'is' if one else 'are'} not "
                          f"forcectrl's and would be replaced; --force writes only beside a "
                          f"user's files, never over them: move {'it' if one else 'them'} or "
                          f"choose another --out")


#: errors of a file system that is full
_FULL = (errno.ENOSPC, errno.EDQUOT)


def _full_disk(path: Path, exc: OSError) -> OutputError:
    return OutputError(f"{path}: the disk is full ({exc.strerror or exc}); nothing was "
                       f"written")


def _mkdtemp(parent: Path, prefix: str, tool: str) -> Path:
    """A fresh hidden folder with our marker (so that a kill leaves recognisable garbage);
    nothing is left when it cannot be made whole (a full disk)."""
    tmp = parent / f"{prefix}{secrets.token_hex(6)}"
    tmp.mkdir(mode=0o777)
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        _write_marker(tmp, tool, set())
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return tmp


def _empty_work(p: Path) -> bool:
    """Whether ``p`` holds nothing but an empty or unreadable marker: a working folder
    whose creation failed half-way in an older version (a full disk)."""
    try:
        entries = list(p.iterdir())
    except OSError:
        return False
    return [e.name for e in entries] == [MARKER] and (p / MARKER).is_file() and (
        our_files(p) is None) and (p / MARKER).stat().st_size < 64


def _merge_into(src: Path, dst: Path) -> None:
    """Move every file of ``src`` into ``dst`` (same names replaced, nothing else touched;
    the caller has refused names that are not ours)."""
    for entry in sorted(src.iterdir()):
        target = dst / entry.name
        if entry.is_dir() and not entry.is_symlink():
            if target.is_dir() and not target.is_symlink():
                _merge_into(entry, target)
                continue
            if target.exists() or target.is_symlink():
                raise OutputError(f"{dst}: {entry.name} exists and is not a folder; "
                                  f"not replaced")
        elif target.is_dir() and not target.is_symlink():
            raise OutputError(f"{dst}: {entry.name} is a folder; not replaced by a file")
        os.replace(entry, target)


#: how often a replacement is tried again when another run put the folder in place first
_RACE_TRIES = 5


def _swap_in(tmp: Path, path: Path) -> None:
    """Put the finished folder ``tmp`` at ``path``: renamed into place, a previous folder
    of ours first renamed to ``.<name>.old-*`` and removed after. Another run that puts a
    folder of ours there in between is replaced in turn; one of someone else's is never."""
    for _ in range(_RACE_TRIES):
        recover(path)
        if path.is_dir():
            foreign = _foreign(path)
            if foreign:  # appeared while we worked: never replace them
                raise OutputError(f"{path}: files appeared that forcectrl did not write "
                                  f"({', '.join(foreign[:5])}); nothing was replaced")
            old = path.parent / f".{path.name}.old-{secrets.token_hex(6)}"
            try:
                os.replace(path, old)
            except FileNotFoundError:
                continue  # the other run moved it away itself: try again
            try:
                os.replace(tmp, path)
            except OSError:
                os.replace(old, path)
                continue
            shutil.rmtree(old, ignore_errors=True)
            return
        try:
            os.replace(tmp, path)
            return
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST, errno.EISDIR):
                raise OutputError(f"{path}: cannot be written ({exc.strerror or exc})") from None
    raise OutputError(f"{path}: other runs kept replacing it; nothing was replaced (run again)")


def write_folder(plan: OutputPlan, fill: Callable[[Path], None]) -> list[str]:
    """Call ``fill(tmp)`` on a fresh folder, then put its content at ``plan.path``.

    If ``fill`` raises, nothing at ``plan.path`` changes; with ``plan.merge``, nothing
    changes either when a file to be written has the name of a file the tool did not write
    there (refused). Returns the files written (relative paths, sorted, the marker
    excluded).
    """
    path = plan.path
    path.parent.mkdir(parents=True, exist_ok=True)
    _sweep_stale(path.parent)
    if plan.merge:
        _sweep_stale(path)
    try:
        tmp = (_mkdtemp(path, ".forcectrl.tmp-", plan.tool) if plan.merge else
               _mkdtemp(path.parent, f".{path.name}.tmp-", plan.tool))
    except OSError as exc:
        if exc.errno in _FULL:
            raise _full_disk(path, exc) from None
        raise
    try:
        fill(tmp)
        interrupt.check()  # a Ctrl-C swallowed on the way still keeps the outputs out
        (tmp / MARKER).unlink()
        files = _files_under(tmp)
        if plan.merge:
            _check_merge(path, path, files)
            previous = (our_files(path) or set()) - {MARKER}
            _merge_into(tmp, path)
            _write_marker(path, plan.tool, previous | files)
            tmp.rmdir()
            return sorted(files)
        _write_marker(tmp, plan.tool, files)
        _swap_in(tmp, path)
        return sorted(files)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if exc.errno in _FULL:
            raise _full_disk(path, exc) from None
        raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


#: the PNG chunk that marks a figure the tool wrote: ``tEXt`` keyword and value
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_TAG = b"forcectrl-output\x00written by forcectrl"


def _tag_png(path: Path) -> None:
    """Insert our ``tEXt`` chunk after the header of the PNG at ``path`` (anything else is
    left as it is), so that a figure written into a folder that is not ours (``show --out
    a.png``) is recognised as ours the next time."""
    data = path.read_bytes()
    if not data.startswith(_PNG_SIGNATURE) or len(data) < 33 or data[12:16] != b"IHDR":
        return
    end = 8 + 12 + int.from_bytes(data[8:12], "big")  # signature, IHDR with length and CRC
    body = b"tEXt" + _PNG_TAG
    chunk = len(_PNG_TAG).to_bytes(4, "big") + body + zlib.crc32(body).to_bytes(4, "big")
    path.write_bytes(data[:end] + chunk + data[end:])


def _tagged_png(path: Path) -> bool:
    """Whether ``path`` is a PNG carrying our chunk (:func:`_tag_png`)."""
    try:
        with open_regular(path) as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return head.startswith(_PNG_SIGNATURE) and b"tEXt" + _PNG_TAG in head


def _registered(path: Path) -> bool:
    """Whether ``path`` is a figure the tool wrote: a PNG that its folder's marker lists or
    that carries our PNG chunk (a log or a spec the tool wrote is no figure to replace)."""
    try:
        with open_regular(path) as fh:
            png = fh.read(8) == _PNG_SIGNATURE
    except OSError:
        return False
    ours = our_files(path.parent)
    return png and ((ours is not None and path.name in ours) or _tagged_png(path))


@dataclass(frozen=True)
class FilePlan:
    """A checked output file (see :func:`plan_file`)."""

    path: Path
    """The file, absolute."""
    tool: str
    """``forcectrl`` or ``modelgen``, recorded in the folder's marker."""


def plan_file(path: str | os.PathLike, *, force: bool = False,
              tool: str = "forcectrl",
              inputs: Iterable[str | os.PathLike | None] = ()) -> FilePlan:
    """Check an output figure (a PNG) before any work is done.

    An existing file may be replaced only when it is a figure the tool wrote (a PNG the
    marker of its folder lists, or that carries the tool's PNG chunk) or with ``force``;
    never when it is one of ``inputs``.

    Raises
    ------
    OutputError
        If ``path`` is a folder, one of ``inputs``, an existing file the tool did not write
        (without ``force``), or its folder cannot be written.
    """
    raw = Path(path)
    path = Path(os.path.abspath(raw))
    if path.is_dir():
        raise OutputError(f"{raw}: is a folder; give a file name")
    _check_inputs(path.resolve(), raw, inputs)
    if path.suffix.lower() != ".png":
        raise OutputError(f"{raw}: a figure is written as PNG; give a name ending in .png")
    if (path.exists() or path.is_symlink()) and not force and not _registered(path):
        raise OutputError(f"{raw}: exists and was not written by {tool}; choose another name, "
                          f"or pass --force to overwrite it")
    _probe_writable(_nearest_existing(path.parent), raw)
    return FilePlan(path, tool)


def write_file(plan: FilePlan, write: Callable[[Path], None]) -> Path:
    """Write one file atomically: ``write(tmp_path)``, then a rename onto ``plan.path``.

    A new folder is created as ours; the file is recorded in the marker of a folder that is
    ours, so that a later :func:`write_folder` on that folder may replace it.
    """
    path = plan.path
    if not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        os.chmod(path.parent, 0o777 & ~_umask())
        _write_marker(path.parent, plan.tool, set())
    tmp = path.parent / f".{path.name}.tmp-{secrets.token_hex(6)}{path.suffix}"
    try:
        write(tmp)
        _tag_png(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        interrupt.check()  # a Ctrl-C swallowed on the way still keeps the file out
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    ours = our_files(path.parent)
    if ours is not None and (path.parent / MARKER).is_file():
        _write_marker(path.parent, plan.tool, (ours - {MARKER}) | {path.name})
    return path
