"""Where a model comes from: a robot name looked up in ``$FORCECTRL_GENERATED``,
``./generated`` and the shipped models (:func:`model_candidates`), or a folder path; the
spec it was generated from, and whether the folder is stale against it or against the
shipped generator (with the command that regenerates it)."""

from __future__ import annotations

import functools
import importlib.resources
import importlib.util
import os
import re
from pathlib import Path
from typing import Any

import casadi as ca

from forcectrl.io.outputs import recover
from forcectrl.io.safeio import file_sha256
from forcectrl.model.errors import ModelError

_NAME = re.compile(r"[a-z][a-z0-9_]*")


def _sha256(path: Path) -> str:
    """sha256 of a file of a model folder (a regular file; see :mod:`forcectrl.io.safeio`)."""
    return file_sha256(path)


def _sha256_or_none(path: Path) -> str | None:
    """:func:`_sha256`, or None for a file that cannot be read (an input that is gone)."""
    try:
        return file_sha256(path)
    except OSError:
        return None


def is_model_name(name: str) -> bool:
    """Whether ``name`` can be a robot name: ``[a-z][a-z0-9_]*``, at most 64 characters."""
    return isinstance(name, str) and bool(_NAME.fullmatch(name)) and len(name) <= 64


def _plain_name(x: Any) -> bool:
    return (isinstance(x, str) and 0 < len(x) <= 255 and "/" not in x and "\\" not in x
            and not x.startswith(".") and "\0" not in x)



#: the forcectrl package's folder (this module lives in ``forcectrl/model/``)
_PKG = Path(__file__).resolve().parents[1]


def _options(manifest: dict) -> str:
    """The command-line options a URDF folder was generated with (``--tip tool0 ...``)."""
    chain = manifest.get("chain")
    opts = chain.get("options") if isinstance(chain, dict) else None
    if not (isinstance(opts, list) and all(isinstance(o, str) for o in opts)):
        return ""
    return "".join(f" {o}" if o.startswith("--") or " " not in o else f" '{o}'" for o in opts)



def shipped_root() -> Path | None:
    """The folder of the models shipped with the package, the resource
    ``forcectrl/generated`` (:mod:`importlib.resources`): the models themselves inside an
    installed wheel; in a source checkout a link to the checkout's top-level ``generated/``,
    their source (written only by ``modelgen``). None when the package has none.
    """
    if not _SHIPPED:  # where the package is does not change in a process
        root = importlib.resources.files("forcectrl").joinpath("generated")
        _SHIPPED.append(Path(str(root)).resolve() if root.is_dir() else None)
    return _SHIPPED[0]


_SHIPPED: list[Path | None] = []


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
