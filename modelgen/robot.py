"""One entry point for every robot description: :func:`load_robot` returns its :class:`Chain`.

* ``*.urdf`` (or ``*.xml``): a URDF, read by :func:`modelgen.urdf.load_urdf` with the
  options given here (base, tip, tool, name);
* ``*.yaml`` with a ``urdf:`` key: a URDF robot spec, naming the URDF (relative to the
  YAML file) and what the command-line options would say, plus per-joint friction and
  rotor-inertia overrides, so that a URDF robot is regenerated like any other;
* any other ``*.yaml``: a DH spec (:mod:`modelgen.spec`).

URDF robot spec schema (``modelgen/robots/ur5.yaml`` is one)::

    name: ur5                  # required: robot name
    urdf: ur5.urdf             # required: the URDF, relative to this file
    base: base_link            # optional: default the URDF's root link
    tip: tool0                 # optional: default the only leaf below the base
    tool: [0, 0, 0]            # optional: controlled point in the tip link's frame (m)
    tool_rpy: [0, 0, 0]        # optional: tool frame in the tip link's frame (rad)
    gravity: [0, 0, -9.81]     # optional: in the base link's frame (m/s^2)
    inertia_check: strict      # optional: strict | warn
    joints:                    # optional: per-joint overrides, by URDF joint name
      shoulder_pan_joint: {viscous: 0.1, coulomb: 0.5, coulomb_velocity: 0.01,
                           rotor_inertia: 0.2}

Examples
--------
>>> from modelgen.spec import shipped_spec_path
>>> load_robot(shipped_spec_path("ur5")).joints[-1].name
'wrist_3_joint'
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping, Sequence
from pathlib import Path

from forcectrl.io.safeyaml import YamlError, load_yaml, show
from modelgen.chain import Chain, InputFile, from_dh
from modelgen.spec import SpecError, _Checker, name_problem, parse_spec, read_spec_bytes
from modelgen.transmission import parse_transmission
from modelgen.urdf import load_urdf

__all__ = ["URDF_SUFFIXES", "is_urdf_path", "load_robot"]

#: file names read as URDF
URDF_SUFFIXES = (".urdf", ".xml")
_URDF_REQUIRED = ("name", "urdf")
_URDF_OPTIONAL = ("base", "tip", "tool", "tool_rpy", "gravity", "inertia_check", "joints",
                  "transmission")
_OVERRIDES = ("viscous", "coulomb", "coulomb_velocity", "rotor_inertia")


def is_urdf_path(path: str | Path) -> bool:
    """Whether ``path`` names a URDF file (by its suffix)."""
    return Path(path).suffix.lower() in URDF_SUFFIXES


def load_robot(path: str | Path, *, base: str | None = None, tip: str | None = None,
               tool: Sequence[float] | None = None, name: str | None = None,
               inertia_check: str | None = None,
               tool_rpy: Sequence[float] | None = None) -> Chain:
    """The chain of a robot description file (see the module docstring).

    Parameters
    ----------
    path : str or Path
        A URDF, a URDF robot spec or a DH spec.
    base, tip, tool, name, inertia_check, tool_rpy
        For a URDF file only (a YAML spec says them itself): the chain's base and tip links,
        the controlled point in the tip link's frame, the robot name, the inertia check and
        the tool frame's roll, pitch, yaw in the tip link's frame.

    Raises
    ------
    SpecError
        Naming the file, the field or element, and the reason.
    """
    path = Path(path)
    given = {k: v for k, v in (("--base", base), ("--tip", tip), ("--tool", tool),
                               ("--tool-rpy", tool_rpy), ("--name", name),
                               ("--inertia-check", inertia_check))
             if v is not None}
    if is_urdf_path(path):
        options: list[str] = []
        for flag, value in given.items():
            options += ([flag, *(repr(float(x)) for x in value)]
                        if flag in ("--tool", "--tool-rpy") else [flag, value])
        return load_urdf(path, base=base, tip=tip, tool=tool or (0.0, 0.0, 0.0), name=name,
                         inertia_check=inertia_check or "strict", options=options,
                         tool_rpy=tool_rpy or (0.0, 0.0, 0.0))
    raw = read_spec_bytes(path)
    try:
        doc = load_yaml(raw)
    except YamlError as exc:
        raise SpecError(str(path), "", str(exc)) from None
    if given:
        verb = "applies" if len(given) == 1 else "apply"
        raise SpecError(str(path), "", f"{', '.join(given)} {verb} to a URDF file; a YAML spec "
                                       f"says them itself (base:, tip:, tool:, tool_rpy:, name:)")
    if isinstance(doc, Mapping) and "urdf" in doc:
        return _urdf_spec(doc, raw, path)
    return from_dh(parse_spec(raw, source=str(path)))


def _urdf_spec(doc: Mapping, raw: bytes, path: Path) -> Chain:
    """The chain of a URDF robot spec."""
    src = str(path)
    chk = _Checker(src)
    top = chk.mapping(doc, "", _URDF_REQUIRED, _URDF_OPTIONAL)
    problem = name_problem(top["name"])
    if problem:
        raise chk.fail("name", f"{problem}, got {show(top['name'])}")
    ref = top["urdf"]
    if not isinstance(ref, str) or not ref.strip():
        raise chk.fail("urdf", f"expected the path of a URDF file, got {show(ref)}")
    urdf = Path(ref) if Path(ref).is_absolute() else path.parent / ref
    if not urdf.is_file():
        raise chk.fail("urdf", f"no file {urdf}")
    links = {}
    for key in ("base", "tip"):
        value = top.get(key)
        if value is not None and not (isinstance(value, str) and value):
            raise chk.fail(key, f"expected a link name, got {show(value)}")
        links[key] = value
    tool = chk.bounded_vector(top.get("tool", [0, 0, 0]), "tool", "length")
    tool_rpy = chk.rpy(top.get("tool_rpy", [0, 0, 0]), "tool_rpy")
    gravity = chk.bounded_vector(top.get("gravity", [0, 0, -9.81]), "gravity", "gravity")
    mode = chk.inertia_mode(top.get("inertia_check", "strict"))
    overrides: dict[str, dict[str, float]] = {}
    joints = top.get("joints", {})
    if not isinstance(joints, Mapping):
        raise chk.fail("joints", f"expected a mapping of URDF joint name to overrides "
                                 f"({', '.join(_OVERRIDES)}), got {type(joints).__name__}")
    for jname, entry in joints.items():
        field = f"joints.{jname}"
        entry = chk.mapping(entry, field, (), _OVERRIDES)
        overrides[str(jname)] = {k: chk.nonneg(v, f"{field}.{k}") for k, v in entry.items()}
        if overrides[str(jname)].get("coulomb_velocity", 1.0) <= 0:
            raise chk.fail(f"{field}.coulomb_velocity", "must be > 0")
    spec = InputFile("spec", src, hashlib.sha256(raw).hexdigest(), "spec.yaml")
    chain = load_urdf(urdf, base=links["base"], tip=links["tip"], tool=tool, tool_rpy=tool_rpy,
                      name=top["name"], gravity=gravity, inertia_check=mode,
                      overrides=overrides, spec=spec)
    unknown = sorted(set(overrides) - {j.name for j in chain.joints})
    if unknown:
        raise chk.fail(f"joints.{unknown[0]}", f"no such joint on the chain (joints: "
                                               f"{', '.join(j.name for j in chain.joints)})")
    if top.get("transmission") is not None:  # as a DH spec's, one entry per chain joint
        chain = dataclasses.replace(chain, transmission=parse_transmission(
            chk, top["transmission"], chain.n, [j.coulomb_velocity for j in chain.joints]))
    return chain
