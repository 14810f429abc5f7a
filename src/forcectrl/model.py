"""Runtime loader of generated robot models (``generated/<robot>/``).

The loader never imports :mod:`modelgen`: it reads the manifest, checks that every
artifact is present and intact and that the spec it came from has not changed, and
loads the functions, either compiled from the generated C (``casadi.external``, built
on first use into ``build/<robot>/`` and rebuilt when the C changes) or, without a C
compiler, from the serialized CasADi functions.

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

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = [
    "REPO_ROOT",
    "ModelError",
    "RobotModel",
    "build_dir",
    "compile_library",
    "compile_shared",
    "generated_root",
    "load_model",
]

#: the repository top (the loader looks for ``generated/`` and ``modelgen/robots/`` there)
REPO_ROOT = Path(__file__).resolve().parents[2]
_MANIFEST = "manifest.json"
_SCHEMA = 1
_CFLAGS = ["-O2", "-fPIC", "-shared", "-std=c99"]


class ModelError(RuntimeError):
    """A generated model folder that cannot be used (missing, corrupt or stale)."""


def generated_root() -> Path:
    """Folder holding ``<robot>/`` model folders: ``$FORCECTRL_GENERATED`` or ``generated/``."""
    env = os.environ.get("FORCECTRL_GENERATED")
    return Path(env) if env else REPO_ROOT / "generated"


def build_dir() -> Path:
    """Folder for compiled libraries: ``$FORCECTRL_BUILD`` or ``build/`` (git-ignored)."""
    env = os.environ.get("FORCECTRL_BUILD")
    return Path(env) if env else REPO_ROOT / "build"


def _regen_hint(robot: str, spec_file: str | None = None) -> str:
    spec = f"modelgen/robots/{spec_file or robot + '.yaml'}"
    return f"regenerate it with: modelgen generate {spec}"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _resolve(name_or_path: str | os.PathLike) -> Path:
    p = Path(name_or_path)
    if p.is_dir() or len(p.parts) > 1:
        return p
    return generated_root() / str(name_or_path)


def _read_manifest(folder: Path) -> dict:
    robot = folder.name
    path = folder / _MANIFEST
    if not folder.is_dir():
        raise ModelError(f"no generated model at {folder}; {_regen_hint(robot)}")
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise ModelError(f"{path} is missing; {_regen_hint(robot)}") from None
    except (OSError, ValueError) as exc:
        raise ModelError(f"{path} is unreadable ({exc}); {_regen_hint(robot)}") from None
    if not isinstance(manifest, dict) or manifest.get("schema") != _SCHEMA:
        raise ModelError(f"{path} has an unknown layout; {_regen_hint(robot)}")
    return manifest


def _check(folder: Path, manifest: dict) -> None:
    robot = manifest.get("robot", folder.name)
    spec_file = manifest.get("spec", {}).get("file")
    hint = _regen_hint(robot, spec_file)
    for name, digest in manifest.get("files", {}).items():
        f = folder / name
        if not f.is_file():
            raise ModelError(f"{folder}: {name} is missing; {hint}")
        if _sha256(f) != digest:
            raise ModelError(f"{folder}: {name} is corrupt (its sha256 differs from the "
                             f"manifest); {hint}")
    # a shipped robot's folder must match the shipped spec it was generated from
    source = REPO_ROOT / "modelgen" / "robots" / str(spec_file)
    shipped = folder.parent == (REPO_ROOT / "generated").resolve()
    if shipped and source.is_file() and _sha256(source) != manifest["spec"]["sha256"]:
        raise ModelError(f"{folder} is stale: {source.relative_to(REPO_ROOT)} changed "
                         f"since it was generated; {hint}")
    # ... and the generator code that wrote it (when the checkout has the generator)
    sources = manifest.get("generator", {}).get("sources", {})
    if shipped and (REPO_ROOT / "modelgen" / "__init__.py").is_file():
        present = {f"modelgen/{f.name}" for f in (REPO_ROOT / "modelgen").glob("*.py")}
        for rel in sorted(present | set(sources)):
            f = REPO_ROOT / rel
            if rel not in sources or not f.is_file() or _sha256(f) != sources[rel]:
                raise ModelError(f"{folder} is stale: {rel} changed since it was generated; "
                                 f"{hint}")
    major_minor = ".".join(ca.__version__.split(".")[:2])
    if not str(manifest.get("casadi_version", "")).startswith(major_minor + "."):
        raise ModelError(f"{folder} was generated with CasADi {manifest.get('casadi_version')}"
                         f", this is CasADi {ca.__version__}; {hint}")


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def compile_shared(source: Path, target: Path,
                   flag_sets: Sequence[Sequence[str]] = (_CFLAGS,)) -> Path:
    """Compile C ``source`` into the shared library ``target``, trying ``flag_sets`` in order.

    The library is written to a temporary name and renamed into place, so ``target`` is
    either complete or absent.

    Raises
    ------
    ModelError
        Without a C compiler, or when every flag set fails (with the compiler's message).
    """
    cc = _compiler()
    if cc is None:
        raise ModelError("no C compiler found (set CC or install gcc)")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
    os.close(fd)
    try:
        for flags in flag_sets:
            proc = subprocess.run([cc, *flags, str(source), "-o", tmp, "-lm"],
                                  capture_output=True, text=True, check=False)
            if proc.returncode == 0:
                os.replace(tmp, target)
                return target
        raise ModelError(f"compiling {source} failed:\n{proc.stderr.strip()}")
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def compile_library(source: Path, robot: str, out_dir: Path | None = None) -> Path:
    """Compile generated C into a shared library named after the source's hash.

    The library lands in ``build/<robot>/``; an existing library for the same source
    bytes is reused, so a changed C file is rebuilt automatically.
    """
    lib = (out_dir or build_dir()) / robot / f"{source.stem}-{_sha256(source)[:16]}.so"
    return lib if lib.is_file() else compile_shared(source, lib)


@dataclass(frozen=True)
class RobotModel:
    """A loaded robot model: eqs. (1)-(2) terms as numpy-returning methods."""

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

    def _eval(self, name: str, *args: Sequence[float] | np.ndarray) -> np.ndarray:
        out = self.evaluators[name](*[np.asarray(a, dtype=float).reshape(-1) for a in args])
        return np.asarray(out.full() if isinstance(out, ca.DM) else out)

    def fk(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """Tool-point position p(q) in the base frame, shape (3,)."""
        return self._eval("fk", q).reshape(3)

    def J(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """Translational Jacobian (3, n) of eq. (2): pdot = J(q) qd."""
        return self._eval("J", q)

    def Jdot(self, q: Sequence[float] | np.ndarray,
             qd: Sequence[float] | np.ndarray) -> np.ndarray:
        """Time derivative of the Jacobian (3, n)."""
        return self._eval("Jdot", q, qd)

    def B(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """Inertia matrix (n, n) of eq. (1), rotor inertia included."""
        return self._eval("B", q)

    def C(self, q: Sequence[float] | np.ndarray, qd: Sequence[float] | np.ndarray) -> np.ndarray:
        """Coriolis/centrifugal matrix (n, n) of eq. (1), Christoffel form."""
        return self._eval("C", q, qd)

    def g(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """Gravity torques (n,) of eq. (1)."""
        return self._eval("g", q).reshape(self.n)

    def friction(self, qd: Sequence[float] | np.ndarray) -> np.ndarray:
        """Friction torques d(qd), shape (n,), of eq. (1)."""
        return self._eval("friction", qd).reshape(self.n)


def load_model(name_or_path: str | os.PathLike, backend: str = "auto") -> RobotModel:
    """Load a generated model by robot name or folder path.

    Parameters
    ----------
    name_or_path : str or path
        A robot name (looked up in :func:`generated_root`) or a generated folder.
    backend : {"auto", "compiled", "serialized"}
        ``auto`` uses the compiled C when a C compiler is available.

    Raises
    ------
    ModelError
        If the folder is missing, incomplete, corrupt or stale; the message names the
        ``modelgen generate`` command that fixes it.
    """
    if backend not in ("auto", "compiled", "serialized"):
        raise ValueError(f"backend must be auto, compiled or serialized, got {backend!r}")
    folder = _resolve(name_or_path).resolve()
    manifest = _read_manifest(folder)
    _check(folder, manifest)
    robot = manifest["robot"]
    functions = {}
    for short, info in manifest["functions"].items():
        try:
            functions[short] = ca.Function.load(str(folder / info["serialized"]))
        except RuntimeError as exc:
            raise ModelError(f"{folder / info['serialized']} cannot be loaded ({exc}); "
                             f"{_regen_hint(robot)}") from None
    evaluators, library, used = functions, None, "serialized"
    if backend == "compiled" or (backend == "auto" and _compiler() is not None):
        try:
            library = compile_library(folder / manifest["c"]["source"], robot)
            evaluators = {short: ca.external(info["symbol"], str(library))
                          for short, info in manifest["functions"].items()}
            used = "compiled"
        except ModelError as exc:
            if backend == "compiled":
                raise
            warnings.warn(f"using serialized functions: {exc}", stacklevel=2)
            library = None
    return RobotModel(robot, int(manifest["n"]), folder, manifest, functions, evaluators,
                      used, library)
