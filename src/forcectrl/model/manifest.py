"""A generated model folder's manifest, read as a user's input: bounded in size, its seal
checked, every field's type validated against its schema, and the functions' shapes
against the runtime's layout; :class:`ModelError` names the file, the field and the
``modelgen generate`` command that fixes it."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import casadi as ca

from forcectrl.io.integrity import FIELD as _SEAL
from forcectrl.io.integrity import check_seal
from forcectrl.io.outputs import our_files
from forcectrl.io.safeio import read_bounded
from forcectrl.model.errors import ModelError
from forcectrl.model.locate import _plain_name, _regen_hint, is_model_name

#: functions every generated folder must have (the methods of
#: :class:`~forcectrl.model.loader.RobotModel`)
MODEL_FUNCTIONS = ("fk", "J", "Jdot", "B", "C", "g", "friction", "nle", "rnea", "fd", "R", "Jg",
                   "Jg_drift", "frames", "terms")
_MANIFEST = "manifest.json"
_SCHEMA = 1
_HEX64 = re.compile(r"^[0-9a-f]{64}$")


#: largest manifest read, bytes
MANIFEST_MAX_BYTES = 16 << 20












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
