"""The per-user cache of compiled libraries: model C and closed-loop runs.

Where: ``$FORCECTRL_CACHE``, else the platform's user cache folder (platformdirs; on Linux
``~/.cache/forcectrl``). Never the source tree or the installed package.

Each library ``<kind>/<name>-<key>.so`` is stored with ``<...>.so.sha256``, its record:
the sha256 of its bytes and what it was built for (kind, name and the whole key: the hash
of the C source, flags, compiler and CasADi version), written after a successful compile.
Before a library is loaded its bytes are hashed and compared with the record, and the
record's key with the key asked for; a mismatch (a damaged file, or an entry renamed or
swapped with another one, record and all), an empty or unloadable file or a missing symbol
means the entry is removed and rebuilt, with a one-line :class:`CacheWarning`. A cache that
cannot be written raises :class:`CacheError`, on which the callers fall back to the
serialized functions (or CasADi's virtual machine) with a warning.

The cache is bounded: after each build, the least recently used entries are removed until
the total is at most :func:`cache_limit` bytes (``$FORCECTRL_CACHE_MAX_MB``, default
:data:`DEFAULT_LIMIT_MB` MiB). Only files the cache wrote (by their name pattern) are ever
removed.

Examples
--------
>>> from forcectrl import cache
>>> info = cache.cache_info()
>>> sorted(info)
['bytes', 'entries', 'limit', 'root']
"""

from __future__ import annotations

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

from forcectrl.safeio import file_sha256, read_bounded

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
]

#: default size bound of the cache, MiB
DEFAULT_LIMIT_MB = 1024
#: sub-folders of the cache: model libraries, compiled closed-loop runs and the Python
#: extension of the direct model calls (:mod:`forcectrl.fastcall`)
KINDS = ("models", "runs", "ext")
_ENTRY = re.compile(r"^[a-z0-9_]+-[0-9a-f]{20}\.so$")
_TMP_PREFIX = "build-"
_STALE_SECONDS = 3600.0


class CacheWarning(UserWarning):
    """A cache entry that was damaged and rebuilt, or a cache that cannot be used."""


class CacheError(OSError):
    """The cache folder cannot be created or written."""


class CompileError(RuntimeError):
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
    """The C compiler: ``$CC`` (default ``cc``), else ``gcc``; None if there is none."""
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def compile_shared(source: Path, target: Path, flag_sets: Sequence[Sequence[str]]) -> Path:
    """Compile C ``source`` into the shared library ``target``, trying ``flag_sets`` in order.

    Raises
    ------
    CompileError
        Without a C compiler, or when every flag set fails (with the compiler's message).
    """
    cc = compiler()
    if cc is None:
        raise CompileError("no C compiler found (set CC or install gcc)")
    err = ""
    for flags in flag_sets:
        proc = subprocess.run([cc, *flags, str(source), "-o", str(target), "-lm"],
                              capture_output=True, text=True, check=False)
        if proc.returncode == 0:
            return target
        err = proc.stderr.strip()
    raise CompileError(f"compiling {source} failed:\n{err[-2000:]}")


def _sidecar(lib: Path) -> Path:
    return lib.with_name(lib.name + ".sha256")


def _record(digest: str, kind: str, name: str, key: str) -> str:
    """The record stored beside a library: its sha256 and what it was built for."""
    return json.dumps({"sha256": digest, "kind": kind, "name": name, "key": key},
                      sort_keys=True) + "\n"


def _damage(lib: Path, kind: str, name: str, key: str) -> str | None:
    """Why the entry ``lib`` must not be loaded for ``kind/name/key``, or None when its
    bytes match its record and the record says it was built for exactly that key (an entry
    renamed or swapped with another one, record and all, is not taken)."""
    try:
        size = lib.stat().st_size
        raw = read_bounded(_sidecar(lib), 4096)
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


def _remove(lib: Path) -> None:
    for p in (lib, _sidecar(lib)):
        try:
            p.unlink()
        except FileNotFoundError:
            pass


def _build(root: Path, lib: Path, build: Callable[[Path], Path], record: Callable[[str], str]
           ) -> None:
    """Run ``build(workdir) -> built .so`` in a private folder and store the result."""
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
        (root / "tmp").mkdir(exist_ok=True)
        work = root / "tmp" / f"{_TMP_PREFIX}{os.getpid()}-{secrets.token_hex(6)}"
        work.mkdir()
    except OSError as exc:
        raise CacheError(f"the cache {root} cannot be written ({exc.strerror or exc})") from None
    try:
        built = build(work)
        digest = file_sha256(built)
        side = work / "lib.sha256"
        side.write_text(record(digest), encoding="ascii")
        try:
            os.replace(built, lib)
            os.replace(side, _sidecar(lib))
        except OSError as exc:
            raise CacheError(f"the cache {root} cannot be written "
                             f"({exc.strerror or exc})") from None
    finally:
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
    lib = root / kind / f"{name}-{key[:20]}.so"
    for attempt in range(2):
        if lib.is_file():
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
            warnings.warn(f"cache entry {lib} {reason}; rebuilding", CacheWarning, stacklevel=3)
            try:
                _remove(lib)
            except OSError as exc:
                raise CacheError(f"the damaged cache entry {lib} cannot be removed "
                                 f"({exc.strerror or exc})") from None
        elif attempt:
            raise CompileError(f"the library built for {name} vanished from {lib.parent}")
        _build(root, lib, build, lambda digest: _record(digest, kind, name, key))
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
            files = list((root / kind).iterdir())
        except OSError:
            continue
        for lib in files:
            if not _ENTRY.match(lib.name) or not lib.is_file() or lib.is_symlink():
                continue
            try:
                st = lib.stat()
                side = _sidecar(lib)
                size = st.st_size + (side.stat().st_size if side.is_file() else 0)
            except OSError:
                continue
            out.append(CacheEntry(lib, kind, size, st.st_mtime))
    return sorted(out, key=lambda e: e.last_used)


def _sweep_tmp(root: Path, everything: bool = False) -> None:
    try:
        work = [p for p in (root / "tmp").iterdir() if p.name.startswith(_TMP_PREFIX)]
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
            _remove(e.path)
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
            _remove(e.path)
        except OSError:
            continue
        count += 1
        freed += e.size
    _sweep_tmp(cache_root(), everything=True)
    return count, freed
