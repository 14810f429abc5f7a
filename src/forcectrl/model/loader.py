"""Runtime loader of generated robot models (``generated/<robot>/``).

The loader never imports :mod:`modelgen`: it reads the manifest, checks every field of it,
that every artifact is present and intact and that the spec it came from has not changed,
and loads the functions, either compiled from the generated C (``casadi.external``, built
on first use into the per-user cache of :mod:`forcectrl.model.cache`, verified by sha256 before
every load) or, without a C compiler or a writable cache, from the serialized CasADi
functions.

A robot *name* is looked up, in this order, in ``$FORCECTRL_GENERATED/<name>``,
``./generated/<name>`` (where ``modelgen generate`` writes by default) and the models
shipped inside the package (:func:`shipped_root`). A *path* (anything with a folder
separator) is used as it is.

Examples
--------
>>> import numpy as np
>>> from forcectrl import load_model
>>> m = load_model("planar2r")
>>> m.n
2
>>> bool(np.allclose(m.B([0.1, 0.2]), m.B([0.1, 0.2]).T))
True
"""

from __future__ import annotations

import contextlib
import contextvars
import ctypes
import dataclasses
import functools
import hashlib
import json
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from forcectrl.io.safeio import read_bounded
from forcectrl.model.cache import (
    CacheError,
    CacheWarning,
    CompileError,
    cache_root,
    compile_shared,
    compiler,
    load_library,
    record_path,
)
from forcectrl.model.calls import HELPER_C, ModelCalls
from forcectrl.model.errors import ModelError, StaleSpecWarning
from forcectrl.model.lanes import lanes_kernel
from forcectrl.model.locate import (
    _PKG,
    _check,
    _locate,
    _modelgen_dir,
    _regen_hint,
    _runtime_dir,
    _spec_source,
    is_model_name,
    is_model_path,
    model_candidates,
    shipped_root,
)
from forcectrl.model.manifest import (
    _MANIFEST,
    MODEL_FUNCTIONS,
    _check_seal,
    _check_shapes,
    _read_manifest,
    _validate_manifest,
)
from forcectrl.model.methods import ModelMethods
from forcectrl.model.parameters import (
    BaseParameters,
    ParameterError,
    StandardParameters,
    base_from_manifest,
    standard_from_manifest,
)

__all__ = [
    "MODEL_FUNCTIONS",
    "ModelError",
    "RobotModel",
    "StaleSpecWarning",
    "is_model_name",
    "is_model_path",
    "load_model",
    "model_candidates",
    "read_model_manifest",
    "reusing_models",
    "shipped_root",
]

#: a model library's flags. Not ``-fno-semantic-interposition``, which inlines the generated
#: helpers (``casadi_sq`` ...) as the closed-loop runs do (:mod:`forcectrl.closedloop.runs`):
#: measured on the Panda's library, its batch B took 217 ns a sample with it and 135
#: without, rnea and J the same or slower
_CFLAGS = (["-O2", "-fPIC", "-shared", "-std=c99"],)
#: the code that writes a model library's lanes kernels (:mod:`forcectrl.model.lanes`): in its key
_LANES_DIGEST = hashlib.sha256((_PKG / "model" / "lanes.py").read_bytes()).hexdigest()




















































@dataclass(frozen=True)
class RobotModel(ModelMethods):
    """A loaded robot model: what it is (name, joints, manifest, parameters) and the
    eqs. (1)-(2) terms as numpy-returning methods (:class:`~forcectrl.model.methods.ModelMethods`).

    Every method takes one sample (``q`` of n entries: results of the shapes below) or a
    batch with numpy's conventions (``q`` of shape (N, n), or (..., n), broadcast against
    the other arguments: results of shape (N, ...)); ``out=`` writes into a given
    C-contiguous float64 array, ``workers=`` splits a batch over threads (``"auto"``, the
    default: the free cores for a batch of thousands of samples, one thread for a small one;
    the results are the same bit for bit whatever the workers). With a compiled
    library the calls go straight to the generated C (:mod:`forcectrl.model.calls`); a
    wrong length or a non-finite input is refused with a ``ValueError`` naming it.
    """

    name: str
    """Robot name."""
    n: int
    """Number of joints."""
    folder: Path
    """The generated folder it was loaded from."""
    manifest: dict
    """The folder's manifest."""
    functions: dict[str, ca.Function]
    """Serialized CasADi Functions by short name (SX-composable, for larger graphs)."""
    evaluators: dict[str, ca.Function]
    """Functions used by the methods: compiled externals or the serialized ones."""
    backend: str
    """``"compiled"`` or ``"serialized"``."""
    library: Path | None
    """The compiled shared library, if any."""
    calls: ModelCalls = dataclasses.field(repr=False, compare=False, default=None)  # type: ignore[assignment]
    """What the methods call: the compiled C directly (:mod:`forcectrl.model.calls`), or the
    serialized functions without a library."""

    def __repr__(self) -> str:
        """Short: name, joints, backend and folder (the manifest is ``.manifest``)."""
        return (f"RobotModel({self.name!r}, n={self.n}, backend={self.backend!r}, "
                f"folder={str(self.folder)!r})")

    @property
    def gravity(self) -> np.ndarray:
        """The gravity vector the model was generated with (m/s^2, base frame)."""
        return np.array([float(x) for x in self.manifest["gravity"]])

    @property
    def joint_names(self) -> list[str]:
        """The joints' names, base to tip (URDF's, or ``j1`` ... for a DH spec)."""
        return [j["name"] for j in self.manifest["chain"]["joints"]]

    @property
    def joint_limits(self) -> dict[str, dict[str, float]]:
        """``lower``, ``upper``, ``velocity``, ``effort`` by joint name, for the joints whose
        description gives limits (a URDF's ``<limit>``); empty for a DH spec."""
        return {j["name"]: dict(j["limits"]) for j in self.manifest["chain"]["joints"]
                if isinstance(j.get("limits"), dict)}

    @functools.cached_property
    def parameters(self) -> StandardParameters:
        """The standard parameters (``.names``, ``.values`` (p,), p = 13 n) the regressor's
        columns stand for, with the spec's values (:mod:`forcectrl.model.parameters`)."""
        try:
            return standard_from_manifest(self.manifest)
        except ParameterError as exc:
            raise ModelError(f"{self.folder}: {exc}") from None

    @functools.cached_property
    def base_parameters(self) -> BaseParameters:
        """The base parameters (``.names``, ``.values``, ``.map`` K with beta = K theta,
        ``.expressions``, ``.no_effect``; :mod:`forcectrl.model.parameters`)."""
        try:
            return base_from_manifest(self.manifest)
        except ParameterError as exc:
            raise ModelError(f"{self.folder}: {exc}") from None

    def _has(self, name: str) -> None:
        if name not in self.functions:
            raise ModelError(f"{self.folder} has no {name} function (generated before the "
                             f"regressor existed); {_regen_hint(self.folder, self.manifest)}")



def _library_key(manifest: dict) -> str:
    """Cache key of a model library: the C source's sha256, flags, compiler, CasADi."""
    h = hashlib.sha256(manifest["files"][manifest["c"]["source"]].encode())
    h.update(json.dumps([_CFLAGS, compiler(), ca.__version__,
                         hashlib.sha256(HELPER_C.encode()).hexdigest(), _LANES_DIGEST]).encode())
    return h.hexdigest()


def load_model(name_or_path: str | os.PathLike, backend: str = "auto") -> RobotModel:
    """Load a generated model by robot name or folder path.

    Parameters
    ----------
    name_or_path : str or path
        A robot name, looked up in ``$FORCECTRL_GENERATED``, ``./generated`` and the shipped
        models in that order (:func:`model_candidates`), or a folder path.
    backend : {"auto", "compiled", "serialized"}
        ``auto`` uses the compiled C when a C compiler and a writable cache are available,
        else the serialized functions (with a :class:`~forcectrl.model.cache.CacheWarning`).

    Raises
    ------
    ModelError
        If the folder is missing, incomplete, corrupt, has a damaged manifest or is stale
        against the shipped generator; the message names the ``modelgen generate``
        command that fixes it.

    Warns
    -----
    StaleSpecWarning
        When the spec the folder was generated from still exists and has changed since.
    CacheWarning
        When a damaged cache entry is rebuilt, or the cache cannot be used.
    """
    if backend not in ("auto", "compiled", "serialized"):
        raise ValueError(f"backend must be auto, compiled or serialized, got {backend!r}")
    reused = _REUSE.get()
    if reused is not None and (str(name_or_path), backend) in reused:
        return reused[str(name_or_path), backend]
    model = _load_model(name_or_path, backend)
    if reused is not None:
        reused[str(name_or_path), backend] = model
    return model


#: the models loaded (and checked) within a :func:`reusing_models` block
_REUSE: contextvars.ContextVar[dict | None] = contextvars.ContextVar("forcectrl_reuse",
                                                                    default=None)


@contextlib.contextmanager
def reusing_models(store: dict | None = None) -> Iterator[None]:
    """Within the block, each model is read and checked once: a second
    :func:`load_model` of the same name or path returns the first's (one ``simulate``
    call asks for its model from several places; the folder is checked once per call,
    not once per question).

    ``store`` shares the models between blocks on several threads (a sweep's workers: a
    context variable does not cross into a thread pool); by default the block has its own.
    """
    if _REUSE.get() is not None:  # nested: the outer block's models
        yield
        return
    token = _REUSE.set({} if store is None else store)
    try:
        yield
    finally:
        _REUSE.reset(token)


def read_model_manifest(name_or_path: str | os.PathLike) -> tuple[Path, dict]:
    """The folder and manifest of a generated model, checked as :func:`load_model` checks
    them (seal, layout, staleness against the shipped generator; a stale spec warns), with
    nothing loaded or compiled (``forcectrl info``).

    Raises
    ------
    ModelError
        As :func:`load_model`.
    """
    folder = _locate(name_or_path)
    manifest = _read_manifest(folder)
    _check_seal(folder, manifest)
    _validate_manifest(folder, manifest)
    stale = _check(folder, manifest)
    if stale is not None:
        warnings.warn(stale, StaleSpecWarning, stacklevel=2)
    return folder, manifest


def _load_model(name_or_path: str | os.PathLike, backend: str) -> RobotModel:
    """:func:`load_model` without the reuse of :func:`reusing_models`."""
    folder = _locate(name_or_path)
    manifest = _manifest_of(folder)
    key = (str(folder.resolve()), backend, str(cache_root()), compiler(),
           _signature(folder, manifest))
    hit = _LOADED.get(key)
    if hit is not None and _file_stat(hit[0].library) == hit[2]:
        model, stale = hit[0], hit[1]
        if stale is not None:
            warnings.warn(stale, StaleSpecWarning, stacklevel=2)
        return model
    # a miss: the manifest or another file changed since (or was never loaded here)
    _check_seal(folder, manifest)
    _validate_manifest(folder, manifest)
    stale = _check(folder, manifest)
    if stale is not None:
        warnings.warn(stale, StaleSpecWarning, stacklevel=2)
    robot = manifest["robot"]
    functions = {}
    for short, info in manifest["functions"].items():
        try:
            functions[short] = ca.Function.load(str(folder / info["serialized"]))
        except RuntimeError as exc:
            raise ModelError(f"{folder / info['serialized']} cannot be loaded ({exc}); "
                             f"{_regen_hint(folder, manifest)}") from None
    _check_shapes(folder, manifest, functions)
    evaluators, library, used = functions, None, "serialized"
    if backend == "compiled" or (backend == "auto" and compiler() is not None):
        source = folder / manifest["c"]["source"]

        def build(work: Path) -> Path:  # the generated C, the batch helper, the kernels
            unit = work / "unit.c"
            text = read_bounded(source, 1 << 30).decode("utf-8", errors="replace")
            kernels = [k for info in manifest["functions"].values()
                       if (k := lanes_kernel(text, info["symbol"])) is not None]
            unit.write_text(text + HELPER_C + "\n".join(kernels), encoding="utf-8")
            return compile_shared(unit, work / "lib.so", _CFLAGS)

        symbols = {short: info["symbol"] for short, info in manifest["functions"].items()}
        try:
            library, ext = load_library("models", robot, _library_key(manifest), build,
                                        list(symbols.values()))
            evaluators = {short: ext[sym] for short, sym in symbols.items()}
            used = "compiled"
        except (CacheError, CompileError) as exc:
            if backend == "compiled":
                raise ModelError(str(exc)) from None
            warnings.warn(f"{robot}: using the serialized functions: {exc}", CacheWarning,
                          stacklevel=2)
            library = None
    symbols = {short: info["symbol"] for short, info in manifest["functions"].items()}
    dll = ctypes.CDLL(str(library)) if library is not None else None
    calls = ModelCalls(robot, functions, evaluators, dll, symbols, {"frames": (True,)})
    model = RobotModel(robot, manifest["n"], folder, manifest, functions, evaluators,
                       used, library, calls)
    if len(_LOADED) >= 64:
        _LOADED.clear()
    _LOADED[key] = (model, stale, _file_stat(library))
    return model


def _manifest_of(folder: Path) -> dict:
    """The folder's manifest, parsed again only when its file's size, mtime or inode
    changed since the last read (a repeated load reads no JSON); each failure as
    :func:`~forcectrl.model.manifest._read_manifest` names it."""
    path = folder / _MANIFEST
    try:
        st = path.stat()
        stat = (st.st_size, st.st_mtime_ns, st.st_ino)
    except OSError:
        stat = None
    memo = _MANIFESTS.get(str(path))
    if stat is not None and memo is not None and memo[0] == stat:
        return memo[1]
    manifest = _read_manifest(folder)
    if stat is not None:
        if len(_MANIFESTS) >= 64:
            _MANIFESTS.clear()
        _MANIFESTS[str(path)] = (stat, manifest)
    return manifest


#: parsed manifests by path, with the stat they were read at (:func:`_manifest_of`)
_MANIFESTS: dict[str, tuple[tuple, dict]] = {}


#: models loaded in this process, by folder, backend, cache, compiler and the files' stat
#: signature (:func:`_signature`), with the stale-spec warning they gave and the stat of
#: their compiled library (a library replaced or damaged since means a full load)
_LOADED: dict[tuple, tuple[RobotModel, str | None, tuple | None]] = {}


def _file_stat(path: Path | None) -> tuple | None:
    """Stat of a compiled library and of its sha256 record (None: no library)."""
    if path is None:
        return None
    out = []
    for p in (path, record_path(path)):
        try:
            st = p.stat()
        except OSError:
            out.append(None)
        else:
            out.append((st.st_size, st.st_mtime_ns, st.st_ino))
    return tuple(out)


def _signature(folder: Path, manifest: dict) -> tuple:
    """What a loaded model depends on, cheaply: size, mtime and inode of every file of the
    folder, of the spec (and the URDF it names) it came from and, for a shipped folder, of
    what its staleness check reads (:func:`~forcectrl.model.locate._check`): the generator's
    modules (every ``modelgen/*.py``, a new one included), the shipped robot files the
    manifest names and the runtime modules its generation ran (``generator.sources``).
    Any change (a regeneration, an edited spec, a damaged file rewritten) reloads and
    re-verifies the folder in full."""
    out: list[tuple] = []

    def add(path: Path | str) -> None:
        try:
            st = os.stat(path)
        except OSError:
            out.append((str(path), None))
        else:
            out.append((str(path), st.st_size, st.st_mtime_ns, st.st_ino))

    def add_dir(path: Path, suffix: str = "") -> None:
        try:
            entries = sorted(os.scandir(path), key=lambda e: e.name)
        except OSError:
            return
        for e in entries:
            if e.name.endswith(suffix) and e.is_file():
                st = e.stat()
                out.append((e.path, st.st_size, st.st_mtime_ns, st.st_ino))

    add_dir(folder)
    for key in ("spec", "urdf"):
        source = _spec_source(folder, manifest, key)
        if source is not None:
            add(source)
    if folder.parent == shipped_root():  # the manifest is not validated yet: read it warily
        mg = _modelgen_dir()
        if mg is not None:
            add_dir(mg, ".py")
            for key in ("spec", "urdf"):
                entry = manifest.get(key)
                if isinstance(entry, dict) and isinstance(entry.get("file"), str):
                    add(mg / "robots" / entry["file"])
        generator = manifest.get("generator")
        sources = generator.get("sources") if isinstance(generator, dict) else None
        runtime = _runtime_dir()
        for rel in sorted(sources) if isinstance(sources, dict) else ():
            if isinstance(rel, str) and rel.startswith("forcectrl/"):
                add(runtime / rel.removeprefix("forcectrl/"))
    return tuple(out)

