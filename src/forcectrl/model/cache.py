"""The per-user cache of compiled libraries: model C and closed-loop runs.

Where: ``$FORCECTRL_CACHE``, else the platform's user cache folder (platformdirs; on Linux
``~/.cache/forcectrl``). Never the source tree or the installed package.

Each entry is a folder ``<kind>/<name>-<key>/`` holding the library ``lib.so`` and its
record ``record.json``: the sha256 of the library's bytes and what it was built for (kind,
name and the whole key: the hash of the C source, flags, compiler and CasADi version). An
entry is built in a private working folder and put in place by **one** rename of that
folder, library and record together, so two processes building the same entry never pair
one's record with the other's library (the second rename finds the entry in place and
the second process uses it). Builds are reproducible (the compiler runs in the working
folder on relative file names, so no path of ours is compiled in), and so are the entries
of two processes. Before a library is loaded its bytes are hashed and compared with the
record, and the record's key with the key asked for; a mismatch (a damaged file, or an
entry renamed or swapped with another one, record and all), an empty or unloadable file or
a missing symbol means the entry is removed and rebuilt, with a one-line
:class:`CacheWarning`. A cache that cannot be written raises :class:`CacheError`, on which
the callers fall back to the serialized functions (or CasADi's virtual machine) with a
warning; a build that fails half-way (a full disk) leaves nothing behind.

The cache is bounded: after each build, the least recently used entries are removed until
the total is at most :func:`cache_limit` bytes (``$FORCECTRL_CACHE_MAX_MB``, default
:data:`DEFAULT_LIMIT_MB` MiB). Only entries the cache wrote (by their name pattern, and
the flat ``<name>-<key>.so`` files of earlier versions) are ever removed.

Examples
--------
>>> from forcectrl.model import cache
>>> info = cache.cache_info()
>>> sorted(info)
['bytes', 'entries', 'limit', 'root']
"""

from __future__ import annotations

import errno
import json
import math
import os
import re
import secrets
import shutil
import subprocess
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

from forcectrl.io.errors import ForcectrlError, ForcectrlWarning
from forcectrl.io.safeio import file_sha256, read_bounded

__all__ = [
    "DEFAULT_LIMIT_MB",
    "KINDS",
    "CacheEntry",
    "CacheError",
    "CacheWarning",
    "CompileError",
    "cache_clear",
    "cache_entries",
    "cache_info",
    "cache_limit",
    "cache_root",
    "compile_shared",
    "compiler",
    "file_sha256",
    "load_library",
    "record_path",
]

#: default size bound of the cache, MiB
DEFAULT_LIMIT_MB = 1024
#: sub-folders of the cache: model libraries, compiled closed-loop runs and the Python
#: extension of the direct model calls (:mod:`forcectrl.model.calls`)
KINDS = ("models", "runs", "ext")
#: an entry folder, ``<name>-<key[:20]>``
_ENTRY = re.compile(r"^[a-z0-9_]+-[0-9a-f]{20}$")
#: the flat library files of earlier versions (``<name>-<key[:20]>.so`` beside its
#: ``.so.sha256``): removed by the bound and by ``clear``, never loaded
_LEGACY = re.compile(r"^[a-z0-9_]+-[0-9a-f]{20}\.so$")
#: the library and its record inside an entry
LIBRARY, RECORD = "lib.so", "record.json"
_TMP_PREFIX = "build-"
_TRASH_PREFIX = "trash-"
_STALE_SECONDS = 3600.0


class CacheWarning(ForcectrlWarning):
    """A cache entry that was damaged and rebuilt, or a cache that cannot be used."""


class CacheError(OSError, ForcectrlError):
    """The cache folder cannot be created or written."""


class CompileError(ForcectrlError, RuntimeError):
    """No C compiler, or the compiler failed (the message carries its output)."""


def cache_root() -> Path:
    """``$FORCECTRL_CACHE``, else the user cache folder of ``forcectrl``."""
    env = os.environ.get("FORCECTRL_CACHE")
    if env:
        return Path(env).expanduser().absolute()
    import platformdirs

    return Path(platformdirs.user_cache_dir("forcectrl", appauthor=False))


def cache_limit() -> int:
    """Size bound in bytes: ``$FORCECTRL_CACHE_MAX_MB`` MiB, default :data:`DEFAULT_LIMIT_MB`."""
    raw = os.environ.get("FORCECTRL_CACHE_MAX_MB", "")
    try:
        mb = float(raw) if raw else float(DEFAULT_LIMIT_MB)
    except ValueError:
        mb = float(DEFAULT_LIMIT_MB)
    if not math.isfinite(mb) or mb < 0 or mb > 2**40:  # a typo never disables the bound
        mb = float(DEFAULT_LIMIT_MB)
    return int(mb * 2**20)


def compiler() -> str | None:
    """The C compiler: ``$CC`` (default ``cc``), else ``gcc``; None if there is none.

    Looked up on ``PATH`` once per value of ``$CC`` and ``$PATH`` (every run and model
    lookup asks), as long as the file found is still there."""
    key = (os.environ.get("CC", "cc"), os.environ.get("PATH"))
    found = _COMPILERS.get(key)
    if found is None or (found[0] is not None and not os.path.isfile(found[0])):
        found = _COMPILERS[key] = (shutil.which(key[0]) or shutil.which("gcc"),)
    return found[0]


#: the compiler found per ($CC, $PATH) (:func:`compiler`)
_COMPILERS: dict[tuple, tuple[str | None]] = {}


def compile_shared(source: Path, target: Path, flag_sets: Sequence[Sequence[str]]) -> Path:
    """Compile C ``source`` into the shared library ``target``, trying ``flag_sets`` in order
    (a flag ``-lNAME`` of a set links that library, after the source).

    The compiler runs in ``source``'s folder on relative names, so that no path of the
    build (a random working folder) ends up in the library (``__FILE__`` in a header, a
    debug string): two builds of the same source give the same bytes.

    Raises
    ------
    CompileError
        Without a C compiler, or when every flag set fails (with the compiler's message).
    """
    cc = compiler()
    if cc is None:
        raise CompileError("no C compiler found (set CC or install gcc)")
    here = source.parent
    out = os.path.relpath(target, here)
    err = ""
    for flags in flag_sets:
        libs = [f for f in flags if f.startswith("-l")]  # after the source, as linkers want
        opts = [f for f in flags if not f.startswith("-l")]
        proc = subprocess.run([cc, *opts, source.name, "-o", out, *libs, "-lm"], cwd=here,
                              capture_output=True, text=True, check=False)
        if proc.returncode == 0:
            return target
        err = proc.stderr.strip()
    raise CompileError(f"compiling {source} failed:\n{err[-2000:]}")


def record_path(lib: Path) -> Path:
    """The record of the library ``lib`` of an entry (``record.json`` beside it)."""
    return lib.with_name(RECORD)


def _record(digest: str, kind: str, name: str, key: str) -> str:
    """The record stored beside a library: its sha256 and what it was built for."""
    return json.dumps({"sha256": digest, "kind": kind, "name": name, "key": key},
                      sort_keys=True) + "\n"


def _damage(lib: Path, kind: str, name: str, key: str) -> str | None:
    """Why the entry of library ``lib`` must not be loaded for ``kind/name/key``, or None
    when its bytes match its record and the record says it was built for exactly that key
    (an entry renamed or swapped with another one, record and all, is not taken)."""
    entry = lib.parent
    if entry.is_symlink() or not entry.is_dir():
        return "is not a folder of the cache"
    try:
        size = lib.stat().st_size
    except FileNotFoundError:
        return "has no library"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    try:
        raw = read_bounded(record_path(lib), 4096)
    except FileNotFoundError:
        return "has no recorded sha256"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if size == 0:
        return "is empty"
    try:
        record = json.loads(raw.decode("ascii"))
    except (UnicodeError, ValueError):
        return "has a damaged record"
    if not (isinstance(record, dict) and isinstance(record.get("sha256"), str)
            and re.fullmatch(r"[0-9a-f]{64}", record["sha256"])):
        return "has a damaged record"
    if (record.get("kind"), record.get("name"), record.get("key")) != (kind, name, key):
        return (f"was built for {_show_key(record)}, not for {kind}/{name} {key[:20]}... "
                f"(moved or swapped)")
    try:
        got = file_sha256(lib)
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    return None if got == record["sha256"] else "does not match its sha256 (damaged)"


def _show_key(record: dict) -> str:
    """``kind/name key...`` of a cache record, for messages."""
    key = record.get("key")
    return (f"{record.get('kind')}/{record.get('name')} "
            f"{key[:20] if isinstance(key, str) else key}...")


def _remove(path: Path) -> None:
    """Remove an entry: its folder (renamed away in one step, then deleted), or a legacy
    flat library and its record."""
    if _LEGACY.match(path.name) or not _ENTRY.match(path.name):
        for p in (path, path.with_name(path.name + ".sha256")):
            try:
                p.unlink()
            except FileNotFoundError:
                pass
        return
    if path.is_symlink() or not path.is_dir():
        try:
            path.unlink()
        except FileNotFoundError:
            pass
        return
    if not _ours(path):
        raise CacheError(f"{path} holds files the cache did not write; it is left alone")
    trash = path.parent.parent / "tmp" / f"{_TRASH_PREFIX}{os.getpid()}-{secrets.token_hex(6)}"
    trash.parent.mkdir(exist_ok=True)
    try:
        os.rename(path, trash)
    except FileNotFoundError:
        return  # another process removed it
    shutil.rmtree(trash, ignore_errors=True)


def _build(root: Path, entry: Path, build: Callable[[Path], Path],
           record: Callable[[str], str]) -> None:
    """Run ``build(workdir) -> built .so`` in a private folder and put the entry (library
    and record) in place with one rename; an entry another process put there first is
    kept (it is verified when loaded). Nothing is left behind on failure."""
    work = None
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        (root / "tmp").mkdir(exist_ok=True)
        work = root / "tmp" / f"{_TMP_PREFIX}{os.getpid()}-{secrets.token_hex(6)}"
        work.mkdir()
        built = build(work)
        staged = work / "entry"
        staged.mkdir()
        os.replace(built, staged / LIBRARY)
        (staged / RECORD).write_text(record(file_sha256(staged / LIBRARY)), encoding="ascii")
        try:
            os.rename(staged, entry)
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST) or not entry.is_dir():
                raise
    except OSError as exc:
        raise CacheError(f"the cache {root} cannot be written ({exc.strerror or exc})") from None
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)


def load_library(kind: str, name: str, key: str, build: Callable[[Path], Path],
                 symbols: Sequence[str], loader: Callable[[Path], Any] | None = None
                 ) -> tuple[Path, Any]:
    """The verified library ``<kind>/<name>-<key[:20]>.so`` with ``symbols`` loaded.

    Built with ``build(workdir)`` (which returns the path of the compiled library inside
    ``workdir``) when absent or damaged. ``loader(path)`` loads it (default: the
    ``symbols`` as ``casadi.external`` functions, by symbol); a loader that raises
    ``RuntimeError``, ``ImportError`` or ``OSError`` marks the entry as damaged.

    Raises
    ------
    CacheError
        If the library must be built and the cache cannot be written.
    CompileError
        If building fails, or a freshly built library cannot be loaded.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    root = cache_root()
    entry = root / kind / f"{name}-{key[:20]}"
    lib = entry / LIBRARY
    for attempt in range(2):
        if entry.exists() or entry.is_symlink():
            reason = _damage(lib, kind, name, key)
            if reason is None:
                try:
                    funcs = (loader(lib) if loader is not None else
                             {s: ca.external(s, str(lib)) for s in symbols})
                except (RuntimeError, ImportError, OSError) as exc:
                    first = str(exc).strip().splitlines()
                    reason = f"cannot be loaded ({first[-1] if first else exc})"
                else:
                    try:
                        os.utime(lib)  # last use, for the LRU bound
                    except OSError:
                        pass
                    return lib, funcs
            if attempt:
                raise CompileError(f"the library built for {name} {reason}")
            warnings.warn(f"cache entry {entry} {reason}; rebuilding", CacheWarning,
                          stacklevel=3)
            try:
                _remove(entry)
            except OSError as exc:
                raise CacheError(f"the damaged cache entry {entry} cannot be removed "
                                 f"({exc.strerror or exc})") from None
        elif attempt:
            raise CompileError(f"the library built for {name} vanished from {entry.parent}")
        _build(root, entry, build, lambda digest: _record(digest, kind, name, key))
        prune(keep=lib)
    raise AssertionError("unreachable")


@dataclass(frozen=True)
class CacheEntry:
    """One compiled library in the cache."""

    path: Path
    """The library."""
    kind: str
    """``models``, ``runs`` or ``ext``."""
    size: int
    """Bytes, with its sha256 record."""
    last_used: float
    """Time of last use (the library's mtime), seconds since the epoch."""


def cache_entries() -> list[CacheEntry]:
    """Every library of ours in the cache, least recently used first."""
    root = cache_root()
    out = []
    for kind in KINDS:
        try:
            found = list((root / kind).iterdir())
        except OSError:
            continue
        for path in found:
            if path.is_symlink():
                continue
            if _ENTRY.match(path.name) and path.is_dir():
                if not _ours(path):
                    continue  # a folder of someone else's that looks like an entry
                lib, parts = path / LIBRARY, [path / LIBRARY, path / RECORD]
            elif _LEGACY.match(path.name) and path.is_file():
                lib, parts = path, [path, path.with_name(path.name + ".sha256")]
            else:
                continue
            try:
                used = lib.stat().st_mtime if lib.is_file() else path.stat().st_mtime
                size = sum(p.stat().st_size for p in parts if p.is_file())
            except OSError:
                continue
            out.append(CacheEntry(lib, kind, size, used))
    return sorted(out, key=lambda e: e.last_used)


def _ours(entry: Path) -> bool:
    """Whether the folder ``entry`` holds nothing but a library and its record (what the
    cache writes): only such folders are ever removed."""
    try:
        return {p.name for p in entry.iterdir()} <= {LIBRARY, RECORD}
    except OSError:
        return False


def _entry_of(e: CacheEntry) -> Path:
    """What removing ``e`` removes: its folder, or a legacy flat library."""
    return e.path if _LEGACY.match(e.path.name) else e.path.parent


def _sweep_tmp(root: Path, everything: bool = False) -> None:
    try:
        work = [p for p in (root / "tmp").iterdir()
                if p.name.startswith((_TMP_PREFIX, _TRASH_PREFIX))]
    except OSError:
        return
    now = time.time()
    for p in work:
        try:
            if everything or now - p.lstat().st_mtime > _STALE_SECONDS:
                shutil.rmtree(p, ignore_errors=True)
        except OSError:
            pass


def prune(keep: Path | None = None) -> int:
    """Remove least recently used entries until the cache fits :func:`cache_limit`.

    ``keep`` (the entry just built) is never removed. Returns the bytes freed.
    """
    _sweep_tmp(cache_root())
    entries = cache_entries()
    total, limit, freed = sum(e.size for e in entries), cache_limit(), 0
    for e in entries:
        if total <= limit:
            break
        if keep is not None and e.path == keep:
            continue
        try:
            _remove(_entry_of(e))
        except OSError:
            continue
        total -= e.size
        freed += e.size
    return freed


def cache_info() -> dict:
    """``root``, ``limit`` (bytes), ``entries`` (count per kind) and ``bytes`` in use."""
    entries = cache_entries()
    return {"root": str(cache_root()), "limit": cache_limit(),
            "entries": {k: sum(e.kind == k for e in entries) for k in KINDS},
            "bytes": sum(e.size for e in entries)}


def cache_clear() -> tuple[int, int]:
    """Remove every library of ours and every build folder; returns (entries, bytes)."""
    entries = cache_entries()
    count = freed = 0
    for e in entries:
        try:
            _remove(_entry_of(e))
        except OSError:
            continue
        count += 1
        freed += e.size
    _sweep_tmp(cache_root(), everything=True)
    return count, freed
