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
import importlib.resources
import importlib.util
import json
import math
import os
import re
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from forcectrl.io.errors import ForcectrlWarning, InputError
from forcectrl.io.integrity import FIELD as _SEAL
from forcectrl.io.integrity import check_seal
from forcectrl.io.outputs import our_files, recover
from forcectrl.io.safeio import file_sha256, read_bounded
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
from forcectrl.model.lanes import lanes_kernel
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

#: the forcectrl package's folder (this module lives in ``forcectrl/model/``)
_PKG = Path(__file__).resolve().parents[1]
_MANIFEST = "manifest.json"
_SCHEMA = 1
_CFLAGS = (["-O2", "-fPIC", "-shared", "-std=c99"],)
#: the code that writes a model library's lanes kernels (:mod:`forcectrl.model.lanes`): in its key
_LANES_DIGEST = hashlib.sha256((_PKG / "model" / "lanes.py").read_bytes()).hexdigest()
#: functions every generated folder must have (the methods of :class:`RobotModel`)
MODEL_FUNCTIONS = ("fk", "J", "Jdot", "B", "C", "g", "friction", "nle", "rnea", "fd", "R", "Jg",
                   "Jg_drift", "frames", "terms")
_NAME = re.compile(r"[a-z][a-z0-9_]*")
_HEX64 = re.compile(r"^[0-9a-f]{64}$")
#: largest manifest read, bytes
MANIFEST_MAX_BYTES = 16 << 20


def _sha256(path: Path) -> str:
    """sha256 of a file of a model folder (a regular file; see :mod:`forcectrl.io.safeio`)."""
    return file_sha256(path)


def _sha256_or_none(path: Path) -> str | None:
    """:func:`_sha256`, or None for a file that cannot be read (an input that is gone)."""
    try:
        return file_sha256(path)
    except OSError:
        return None


class ModelError(InputError, RuntimeError):
    """A generated model folder that cannot be used (missing, corrupt or stale)."""


class StaleSpecWarning(ForcectrlWarning):
    """The spec a model folder was generated from has changed since (the model is old)."""


def shipped_root() -> Path | None:
    """The folder of the models shipped with the package, the resource
    ``forcectrl/generated`` (:mod:`importlib.resources`): the models themselves inside an
    installed wheel; in a source checkout a link to the checkout's top-level ``generated/``,
    their source (written only by ``modelgen``). None when the package has none.
    """
    root = importlib.resources.files("forcectrl").joinpath("generated")
    return Path(str(root)).resolve() if root.is_dir() else None


def _runtime_dir() -> Path:
    """The folder of this runtime's own modules (``forcectrl/``)."""
    return _PKG


@functools.lru_cache(maxsize=1)
def _modelgen_dir() -> Path | None:
    """Where the ``modelgen`` package is installed (found without importing it; once per
    process)."""
    try:
        found = importlib.util.find_spec("modelgen")
    except (ImportError, ValueError):
        return None
    if found is None or not found.submodule_search_locations:
        return None
    return Path(next(iter(found.submodule_search_locations))).resolve()


def is_model_path(name_or_path: str | os.PathLike) -> bool:
    """Whether ``load_model`` takes this as a folder path (a separator, a leading ``.``, an
    absolute path or a path object) rather than a robot name."""
    text = os.fspath(name_or_path)
    return (isinstance(name_or_path, os.PathLike) or os.sep in text or "/" in text
            or text.startswith(".") or Path(text).is_absolute())


def is_model_name(name: str) -> bool:
    """Whether ``name`` can be a robot name: ``[a-z][a-z0-9_]*``, at most 64 characters."""
    return isinstance(name, str) and bool(_NAME.fullmatch(name)) and len(name) <= 64


def model_candidates(name: str) -> list[Path]:
    """Folders looked at for a robot name, in order (see the module docstring)."""
    out = []
    env = os.environ.get("FORCECTRL_GENERATED")
    if env:
        out.append(Path(env).expanduser() / name)
    out.append(Path.cwd() / "generated" / name)
    shipped = shipped_root()
    if shipped is not None:
        out.append(shipped / name)
    return out


def _shipped_spec(name: str) -> Path | None:
    mg = _modelgen_dir()
    spec = mg / "robots" / f"{name}.yaml" if mg is not None else None
    return spec if spec is not None and spec.is_file() else None


def _locate(name_or_path: str | os.PathLike) -> Path:
    """The folder of a robot name or path; ModelError naming every place looked at."""
    if is_model_path(name_or_path):
        folder = Path(name_or_path).expanduser()
        recover(folder)
        if not folder.is_dir():
            raise ModelError(f"no generated model at {folder}")
        return folder.resolve()
    name = str(name_or_path)
    if not is_model_name(name):
        raise ModelError(f"{name!r} is neither a robot name ([a-z][a-z0-9_]*, at most 64 "
                         f"characters) nor a folder path")
    places = model_candidates(name)
    for folder in places:
        if folder.is_dir() or recover(folder):
            return folder.resolve()
    spec = _shipped_spec(name)
    how = (f"generate it with: modelgen generate {spec}" if spec else
           "generate it with: modelgen generate SPEC.yaml (it writes ./generated/<name>)")
    raise ModelError(f"no generated model {name!r} in {', '.join(map(str, places))}; {how}")


def _spec_source(folder: Path, manifest: dict, key: str = "spec") -> Path | None:
    """The spec file (``key="urdf"``: the URDF the spec names) the folder was generated
    from, where it still exists."""
    spec = manifest.get(key)
    rel = spec.get("path") if isinstance(spec, dict) else None
    if isinstance(rel, str) and rel:
        path = Path(rel) if Path(rel).is_absolute() else folder / rel
        if path.is_file():
            return path.resolve()
    return None


def _regen_hint(folder: Path, manifest: Any) -> str:
    """The command that regenerates ``folder``, naming the spec that was actually used."""
    manifest = manifest if isinstance(manifest, dict) else {}
    source = _spec_source(folder, manifest)
    robot = manifest.get("robot") if isinstance(manifest.get("robot"), str) else folder.name
    spec = manifest.get("spec") if isinstance(manifest.get("spec"), dict) else {}
    if source is None:
        source = _shipped_spec(robot) if folder.parent == shipped_root() else None
    if source is None:
        name = spec.get("file") if isinstance(spec.get("file"), str) else f"{robot}.yaml"
        copy = folder / (spec.get("copy") if _plain_name(spec.get("copy")) else "spec.yaml")
        kept = f" (a copy is kept in {copy})" if copy.is_file() else ""
        return (f"regenerate it from its spec {name}{kept} with: modelgen generate {name}"
                f"{_options(manifest)} --out {folder}")
    try:
        shown = os.path.relpath(source)
        shown = shown if len(shown) < len(str(source)) else str(source)
    except ValueError:
        shown = str(source)
    default = (Path.cwd() / "generated" / robot).resolve()
    installed = shipped_root() == _PKG / "generated" and folder.parent == shipped_root()
    out = "" if folder == default or installed else f" --out {folder}"
    return f"regenerate it with: modelgen generate {shown}{_options(manifest)}{out}"


def _options(manifest: dict) -> str:
    """The command-line options a URDF folder was generated with (``--tip tool0 ...``)."""
    chain = manifest.get("chain")
    opts = chain.get("options") if isinstance(chain, dict) else None
    if not (isinstance(opts, list) and all(isinstance(o, str) for o in opts)):
        return ""
    return "".join(f" {o}" if o.startswith("--") or " " not in o else f" '{o}'" for o in opts)


def _read_manifest(folder: Path) -> dict:
    path = folder / _MANIFEST
    try:
        manifest = json.loads(read_bounded(path, MANIFEST_MAX_BYTES).decode("utf-8"))
    except FileNotFoundError:
        if our_files(folder) is None:  # not a folder modelgen wrote: never suggest --out it
            raise ModelError(f"{folder} is not a generated model (it has no {_MANIFEST}); "
                             f"generate one with: modelgen generate SPEC --out NEW_FOLDER"
                             ) from None
        raise ModelError(f"{path} is missing; {_regen_hint(folder, None)}") from None
    except OSError as exc:
        raise ModelError(f"{path} is unreadable ({exc.strerror or exc}); "
                         f"{_regen_hint(folder, None)}") from None
    except (ValueError, RecursionError) as exc:
        raise ModelError(f"{path} is not JSON ({str(exc)[:200]}); "
                         f"{_regen_hint(folder, None)}") from None
    if not isinstance(manifest, dict) or manifest.get("schema") != _SCHEMA:
        raise ModelError(f"{path} has an unknown layout (schema {_SCHEMA} expected); "
                         f"{_regen_hint(folder, manifest)}")
    return manifest


def _check_seal(folder: Path, manifest: dict) -> None:
    """ModelError unless the manifest's own sha256 matches it (:mod:`forcectrl.io.integrity`)."""
    if not check_seal(manifest):
        what = ("has no " if not isinstance(manifest.get(_SEAL), str) else
                "does not match its ")
        raise ModelError(f"{folder / _MANIFEST} is damaged or edited: it {what}{_SEAL} (the "
                         f"sha256 of the manifest itself); {_regen_hint(folder, manifest)}")


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _plain_name(x: Any) -> bool:
    return (isinstance(x, str) and 0 < len(x) <= 255 and "/" not in x and "\\" not in x
            and not x.startswith(".") and "\0" not in x)


def _io_list(x: Any) -> bool:
    return isinstance(x, list) and all(
        isinstance(e, dict) and isinstance(e.get("name"), str)
        and isinstance(e.get("shape"), list) and len(e["shape"]) == 2
        and all(_is_int(v) and v >= 0 for v in e["shape"]) for e in x)


def _str_list(x: Any) -> bool:
    return isinstance(x, list) and all(isinstance(e, str) for e in x)


#: field path -> (check, what it must be)
_FIELDS: tuple[tuple[str, Any, str], ...] = (
    ("robot", is_model_name, "a robot name"),
    ("n", lambda x: _is_int(x) and 1 <= x <= 64, "a joint count 1..64"),
    ("convention", lambda x: isinstance(x, str), "a string"),
    ("casadi_version", lambda x: isinstance(x, str), "a version string"),
    ("generator", lambda x: isinstance(x, dict), "a mapping"),
    ("generator.sources", lambda x: isinstance(x, dict) and all(
        isinstance(k, str) and isinstance(v, str) for k, v in x.items()),
     "a mapping of module to sha256"),
    ("spec", lambda x: isinstance(x, dict), "a mapping"),
    ("spec.file", _plain_name, "a file name"),
    ("spec.sha256", lambda x: isinstance(x, str) and bool(_HEX64.match(x)), "a sha256"),
    ("spec.path", lambda x: isinstance(x, str) and 0 < len(x) < 4096, "a path"),
    ("spec.copy", _plain_name, "a file name"),
    ("gravity", lambda x: isinstance(x, list) and len(x) == 3 and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        for v in x), "a list of 3 finite numbers"),
    ("chain", lambda x: isinstance(x, dict), "a mapping"),
    ("chain.joints", lambda x: isinstance(x, list) and all(
        isinstance(j, dict) and isinstance(j.get("name"), str) for j in x),
     "a list of {name, type, limits}"),
    ("c", lambda x: isinstance(x, dict), "a mapping"),
    ("c.source", _plain_name, "a file name"),
    ("c.header", _plain_name, "a file name"),
    ("functions", lambda x: isinstance(x, dict) and len(x) > 0, "a non-empty mapping"),
    ("files", lambda x: isinstance(x, dict) and len(x) > 0 and all(
        _plain_name(k) and isinstance(v, str) and bool(_HEX64.match(v)) for k, v in x.items()),
     "a non-empty mapping of file name to sha256"),
)
_FUNCTION_FIELDS: tuple[tuple[str, Any, str], ...] = (
    ("symbol", lambda x: isinstance(x, str) and bool(re.fullmatch(r"[A-Za-z_]\w*", x)),
     "a C symbol"),
    ("doc", lambda x: isinstance(x, str), "a string"),
    ("serialized", _plain_name, "a file name"),
    ("inputs", _io_list, "a list of {name, shape: [rows, cols]}"),
    ("outputs", _io_list, "a list of {name, shape: [rows, cols]}"),
    ("op_count", lambda x: _is_int(x) and x >= 0, "a non-negative integer"),
    ("form", lambda x: isinstance(x, str) and 0 < len(x) < 64, "a form name"),
)


def _validate_manifest(folder: Path, manifest: dict) -> None:
    """ModelError naming the first missing or mistyped field of the manifest."""
    path = folder / _MANIFEST

    def bad(field: str, what: str) -> ModelError:
        return ModelError(f"{path}: {field}: missing or not {what}; "
                          f"{_regen_hint(folder, manifest)}")

    for field, ok, what in _FIELDS:
        node: Any = manifest
        for part in field.split("."):
            node = node.get(part, KeyError) if isinstance(node, dict) else KeyError
        if node is KeyError or not ok(node):
            raise bad(field, what)
    for name in MODEL_FUNCTIONS:
        if name not in manifest["functions"]:
            raise bad(f"functions.{name}", "a function entry")
    for name, info in manifest["functions"].items():
        if not isinstance(info, dict):
            raise bad(f"functions.{name}", "a mapping")
        for field, ok, what in _FUNCTION_FIELDS:
            if not ok(info.get(field, KeyError)):
                raise bad(f"functions.{name}.{field}", what)
        if info["serialized"] not in manifest["files"]:
            raise bad(f"files.{info['serialized']}", "the sha256 of a serialized function")
    urdf = manifest.get("urdf")
    if urdf is not None and not (isinstance(urdf, dict) and _plain_name(urdf.get("file"))
                                 and isinstance(urdf.get("sha256"), str)
                                 and isinstance(urdf.get("path"), str)
                                 and _plain_name(urdf.get("copy"))):
        raise bad("urdf", "null or a mapping of file, sha256, path and copy")
    if len(manifest["chain"]["joints"]) != manifest["n"]:
        raise bad("chain.joints", f"a list of n = {manifest['n']} joints")
    copies = [manifest["spec"]["copy"]] + ([urdf["copy"]] if urdf else [])
    for name in (manifest["c"]["source"], manifest["c"]["header"], *copies):
        if name not in manifest["files"]:
            raise bad(f"files.{name}", "a sha256")
    ctrl = manifest.get("controller", KeyError)
    if ctrl is KeyError:
        raise bad("controller", "null or a mapping")
    if ctrl is not None and not (isinstance(ctrl, dict) and all(
            _str_list(ctrl.get(k)) for k in ("laws", "state", "params"))):
        raise bad("controller", "null or a mapping of laws, state and params lists")


def _check(folder: Path, manifest: dict) -> str | None:
    """Refuse a missing, corrupt or (shipped) stale folder; return the stale-spec warning of
    a folder whose own spec changed since it was generated, or None."""
    hint = _regen_hint(folder, manifest)
    for name, digest in manifest["files"].items():
        f = folder / name
        if not (f.is_file() or f.is_symlink()):
            raise ModelError(f"{folder}: {name} is missing; {hint}")
        try:
            got = _sha256(f)
        except OSError as exc:
            raise ModelError(f"{folder}: {name} cannot be read ({exc.strerror or exc}); "
                             f"{hint}") from None
        if got != digest:
            raise ModelError(f"{folder}: {name} is corrupt (its sha256 differs from the "
                             f"manifest); {hint}")
    major_minor = ".".join(ca.__version__.split(".")[:2])
    if not manifest["casadi_version"].startswith(major_minor + "."):
        raise ModelError(f"{folder} was generated with CasADi {manifest['casadi_version']}"
                         f", this is CasADi {ca.__version__}; {hint}")
    # a shipped robot's folder must match the shipped spec and the generator code beside it
    mg = _modelgen_dir()
    inputs = [manifest["spec"]] + ([manifest["urdf"]] if manifest.get("urdf") else [])
    if folder.parent == shipped_root() and mg is not None:
        for entry in inputs:
            source = mg / "robots" / entry["file"]
            if source.is_file() and _sha256_or_none(source) != entry["sha256"]:
                raise ModelError(f"{folder} is stale: modelgen/robots/{source.name} changed "
                                 f"since it was generated; {hint}")
        sources = manifest["generator"]["sources"]
        present = {f"modelgen/{f.name}" for f in mg.glob("*.py")}
        ours = {k for k in sources if k.startswith("modelgen/")}
        for rel in sorted(present | ours):
            f = mg / rel.removeprefix("modelgen/")
            if rel not in sources or not f.is_file() or _sha256_or_none(f) != sources[rel]:
                raise ModelError(f"{folder} is stale: {rel} changed since it was generated; "
                                 f"{hint}")
        # the runtime modules generation ran (forcectrl.closedloop.plant, the controller layout,
        # ...)
        for rel in sorted(k for k in sources if k.startswith("forcectrl/")):
            f = _runtime_dir() / rel.removeprefix("forcectrl/")
            if _sha256_or_none(f) != sources[rel]:
                raise ModelError(f"{folder} is stale: {rel} changed since it was generated "
                                 f"(generation runs it); {hint}")
        return None
    for key, entry in zip(("spec", "urdf"), inputs, strict=False):
        source = _spec_source(folder, manifest, key)
        if source is not None and _sha256_or_none(source) not in (None, entry["sha256"]):
            what = "spec" if key == "spec" else "URDF"
            return (f"{folder} is older than its {what} {source} (the {what} changed since it "
                    f"was generated; this run uses the old model); {hint}")
    return None


def _check_shapes(folder: Path, manifest: dict, functions: dict[str, ca.Function]) -> None:
    """The manifest's n and every declared shape must be those of the functions."""
    hint = _regen_hint(folder, manifest)
    n = manifest["n"]
    for short, f in functions.items():
        info = manifest["functions"][short]
        for kind, count, size, name in (("inputs", f.n_in(), f.size_in, f.name_in),
                                        ("outputs", f.n_out(), f.size_out, f.name_out)):
            decl = info[kind]
            got = [{"name": name(i), "shape": list(size(i))} for i in range(count)]
            if decl != got:
                raise ModelError(f"{folder / _MANIFEST}: functions.{short}.{kind} says {decl}, "
                                 f"the serialized function has {got}; {hint}")
    if list(functions["B"].size_out(0)) != [n, n] or functions["B"].size1_in(0) != n:
        raise ModelError(f"{folder / _MANIFEST}: n = {n}, but B is "
                         f"{functions['B'].size_out(0)}; {hint}")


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
    manifest = _read_manifest(folder)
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
    the generator sources and the shipped robot files.
    Any change (a regeneration, an edited spec, a damaged file rewritten) reloads and
    re-verifies the folder in full."""
    out: list[tuple] = []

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
            try:
                st = os.stat(source)
                out.append((str(source), st.st_size, st.st_mtime_ns, st.st_ino))
            except OSError:
                pass
    if folder.parent == shipped_root():
        mg = _modelgen_dir()
        if mg is not None:
            add_dir(mg, ".py")
            add_dir(mg / "robots")
        add_dir(_runtime_dir(), ".py")
        for sub in _RUNTIME_PACKAGES:
            add_dir(_runtime_dir() / sub, ".py")
    return tuple(out)


#: the runtime's subpackages, whose modules generation may run (the signature covers them)
_RUNTIME_PACKAGES = ("cli", "closedloop", "identification", "io", "model", "symbolic")
