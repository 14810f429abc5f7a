"""URDF front end: the serial chain from ``--base`` to ``--tip`` of a URDF, as a :class:`Chain`.

The file is read by yourdfpy (never its meshes) after a strict well-formedness check; a
validation pass over the same document names the element of every problem (yourdfpy
fills in defaults, such as ``ixx = 1`` for a missing moment, and reports errors without
saying where).

* The chain is the path of joints from the base link (default: the root) to the tip link
  (default: the only leaf below the base, else an error listing the leaves).
* Joint types: ``revolute``, ``continuous`` (a revolute joint without position limits),
  ``prismatic`` and ``fixed``. Fixed joints are merged: their transform joins the next
  joint's, and the inertia of the link they carry joins the moving link before them. A
  ``floating`` or ``planar`` joint on the chain is refused.
* Every other branch (fingers, sensors, the links below the tip) is locked at zero and its
  inertia lumped onto the moving link it hangs from, as Pinocchio's reduced model does;
  branches fixed to the base do not move and are dropped. Both are reported.
* A joint ``<origin xyz rpy>`` becomes ``T(xyz) Rz(yaw) Ry(pitch) Rx(roll)``; its axis a
  becomes a constant rotation A with ``A z = a`` before the motion ``Rz(q)`` (or ``Tz(q)``)
  and ``A^T`` after it, so that the link frame is URDF's.
* Exactness: an angle (rpy or of an axis) within :data:`SNAP_TOL` rad of a multiple of pi/2,
  and an axis component within :data:`SNAP_TOL` of 0 or +-1, are taken as exact (so that
  ``1.57079632679`` gives sines and cosines of exactly 0 and 1 and the trigonometric
  polynomials cancel); each such change is reported. Angles farther off but within
  :data:`NEAR_TOL` are used as written and reported as near misses. The tolerance only
  removes the rounding of a printed pi/2: a snap by d rad moves the terms by a few d,
  relative (measured up to 6 d: 3e-11 for the UR5's ``1.57079632679``, 1.2e-9 in Jdot qd
  for the 2e-10 of ``1.570796327``).
* ``<dynamics damping friction>`` become viscous and Coulomb friction; ``<limit>`` is
  recorded in the manifest.

Examples
--------
>>> from modelgen.spec import ROBOTS_DIR
>>> ch = load_urdf(ROBOTS_DIR / "ur5.urdf", tip="tool0")
>>> ch.n, [j.name for j in ch.joints][:2]
(6, ['shoulder_pan_joint', 'shoulder_lift_joint'])
"""

from __future__ import annotations

import hashlib
import io
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from forcectrl.io.safeyaml import show
from modelgen.chain import (
    Chain,
    ChainJoint,
    InputFile,
    Piece,
    Rotation,
    Translation,
)
from modelgen.floats import matmul
from modelgen.spec import (
    MAX_JOINTS,
    SpecError,
    name_problem,
    read_spec_bytes,
)
from modelgen.urdf_check import _MOVING, _TYPES, NEAR_TOL, SNAP_TOL, _Body, _negated, _Reader

__all__ = ["MAX_URDF_BYTES", "NEAR_TOL", "SNAP_TOL", "load_urdf", "robot_name"]

#: largest URDF read, bytes
MAX_URDF_BYTES = 16 << 20










def _fold_offset(before: tuple[Piece, ...], prismatic: bool
                 ) -> tuple[tuple[Piece, ...], float, str]:
    """Move a constant motion along the joint's own axis into its offset: a rotation about z
    right before a revolute joint (``Rz(a) Rz(q) = Rz(q + a)``, one addition instead of a
    constant rotation, unless a is a multiple of pi/2, which costs nothing as it is) or a
    translation along z right before a prismatic one, as a DH row has them."""
    if not before:
        return before, 0.0, ""
    last = before[-1]
    if (not prismatic and isinstance(last, Rotation) and last.axis == 2
            and round(last.angle / (math.pi / 2)) * (math.pi / 2) != last.angle):
        return before[:-1], last.angle, last.text
    if prismatic and isinstance(last, Translation) and last.xyz[:2] == (0.0, 0.0):
        return before[:-1], last.xyz[2], ""
    return before, 0.0, ""


def robot_name(text: str) -> str | None:
    """A valid robot name made of a URDF robot name (``UR5-e`` -> ``ur5_e``), or None."""
    name = re.sub(r"[^a-z0-9_]+", "_", text.lower())
    name = re.sub(r"_+", "_", name).strip("_")
    if name and not name[0].isalpha():
        name = f"robot_{name}"
    return name if name and name_problem(name) is None else None


def _document(data: bytes, source: str) -> Any:
    """The XML root, strictly parsed (yourdfpy would recover from malformed XML)."""
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=True,
                             huge_tree=False)
    try:
        root = etree.fromstring(data, parser=parser)
    except etree.XMLSyntaxError as exc:
        line = f"line {exc.lineno}: " if getattr(exc, "lineno", None) else ""
        raise SpecError(source, "", f"malformed XML: {line}{exc.msg}") from None
    if root.getroottree().docinfo.internalDTD is not None:
        raise SpecError(source, "<!DOCTYPE>", "a document type declaration is not accepted "
                                              "in a URDF (it can pull in other files)")
    if root.tag != "robot":
        raise SpecError(source, f"<{root.tag}>", "the root element must be <robot>")
    return root


def load_urdf(path: str | Path, *, base: str | None = None, tip: str | None = None,
              tool: Sequence[float] = (0.0, 0.0, 0.0),
              tool_rpy: Sequence[float] = (0.0, 0.0, 0.0), name: str | None = None,
              gravity: Sequence[float] = (0.0, 0.0, -9.81), inertia_check: str = "strict",
              overrides: Mapping[str, Mapping[str, float]] | None = None,
              spec: InputFile | None = None, options: Sequence[str] = ()) -> Chain:
    """Read the chain from ``base`` to ``tip`` of a URDF file (see the module docstring).

    Parameters
    ----------
    path : str or Path
        The URDF.
    base, tip : str, optional
        Link names; defaults: the root, and the only leaf below the base.
    tool : 3 floats
        The controlled point in the tip link's frame (m).
    tool_rpy : 3 floats
        Roll, pitch, yaw of the tool frame in the tip link's frame (rad).
    name : str, optional
        Robot name (default: the URDF's robot name made valid).
    gravity : 3 floats
        Gravity in the base link's frame (m/s^2).
    inertia_check : {"strict", "warn"}
        As in the YAML spec: ``warn`` accepts tensors breaking the triangle inequality.
    overrides : mapping, optional
        Per joint name: ``viscous``, ``coulomb``, ``coulomb_velocity``, ``rotor_inertia``
        replacing what the URDF says (validated by the caller).
    spec : InputFile, optional
        The YAML spec that names this URDF (then it is the chain's source and the URDF a
        second input); None: the URDF is the spec.
    options : sequence of str
        The command-line options that regenerate the model, recorded in the manifest.

    Raises
    ------
    SpecError
        Naming the element and the reason for any problem of the file or the chain.
    """
    path = Path(path)
    source = str(path)
    rd = _Reader(source)
    tool = rd.chk.bounded_vector(list(tool), "tool", "length")
    tool_rpy = rd.chk.rpy(list(tool_rpy), "tool_rpy")
    gravity = rd.chk.bounded_vector(list(gravity), "gravity", "gravity")
    rd.chk.inertia_mode(inertia_check)
    data = read_spec_bytes(path, MAX_URDF_BYTES)
    root = _document(data, source)
    tree = _read_tree(rd, root, inertia_check)
    base, tip, path_joints = _chain_path(rd, tree, base, tip)
    walk = _walk_chain(rd, tree, data, base, tip, path_joints, overrides or {})
    final = walk.joints_with_bodies()
    tool_pieces = _tool_pieces(rd, walk.pending, tool, tool_rpy)
    name = _model_name(rd, root, name)
    fixed = [j for j in path_joints if tree.joints[j].get("type") == "fixed"]
    shaping = (set(path_joints) | {j.split(" (")[0] for j in walk.locked}
               | set(walk.moving_links) | {lk for b in walk.moving_bodies for lk in b.links})
    notes = _notes(rd, fixed, walk.locked, walk.dropped, shaping)
    warnings = [*rd.warnings, *(f"near miss: {s}" for s in _on_chain(rd.near, shaping))]
    sha = hashlib.sha256(data).hexdigest()
    urdf_input = InputFile("urdf" if spec else "spec", source, sha,
                           "robot.urdf" if spec else "spec.urdf")
    inputs = (spec, urdf_input) if spec else (urdf_input,)
    return Chain(name=name, joints=tuple(final),
                 gravity=tuple(float(g) for g in gravity),  # type: ignore[arg-type]
                 tool=tool_pieces, source=spec.path if spec else source,
                 sha256=spec.sha256 if spec else sha, front_end="urdf", convention="urdf",
                 inputs=inputs, inertia_check=inertia_check, warnings=tuple(warnings),
                 notes=tuple(notes),
                 info={"base": base, "tip": tip, "locked": walk.locked, "dropped": walk.dropped,
                       "options": list(options),
                       # the controlled point and tool frame as given (an identified spec
                       # of a URDF file writes them out)
                       "tool": [float(x) for x in tool],
                       "tool_rpy": [float(x) for x in tool_rpy],
                       # per moving joint: the URDF link whose frame its inertia is in, and
                       # the links with mass lumped into it (an identified URDF replaces
                       # the first's <inertial> and empties the others')
                       "bodies": [{"link": lk, "lumped": list(b.links)} for lk, b in
                                  zip(walk.moving_links, walk.moving_bodies, strict=True)]})


def _walk_chain(rd: _Reader, tree: _Tree, data: bytes, base: str, tip: str,
                path_joints: list[str], overrides: Mapping[str, Mapping[str, float]]
                ) -> _Walk:
    """The chain's joints from ``base`` to ``tip`` (yourdfpy's reading of the file, walked
    with the fixed joints merged and the side branches lumped), at least one moving joint
    and at most :data:`MAX_JOINTS`."""
    import yourdfpy

    try:
        model = yourdfpy.URDF.load(io.BytesIO(data), build_scene_graph=False,
                                   build_collision_scene_graph=False, load_meshes=False,
                                   load_collision_meshes=False)
    except Exception as exc:  # the validation before should leave none
        raise rd.fail("", f"yourdfpy cannot read it: {exc}") from None
    walk = _Walk(rd, tree, set(path_joints))
    walk.run(base, path_joints, {j.name: j for j in model.robot.joints}, overrides)
    if not walk.out:
        raise rd.fail("tip", f"no revolute, continuous or prismatic joint between {base!r} and "
                             f"{tip!r}")
    if len(walk.out) > MAX_JOINTS:
        raise rd.fail("tip", f"the chain from {base!r} to {tip!r} has {len(walk.out)} moving "
                             f"joints; at most {MAX_JOINTS} are supported")
    return walk


@dataclass
class _Tree:
    """The URDF's links and joints, checked to form one tree."""

    links: dict[str, Any]
    """Link elements by name."""
    joints: dict[str, Any]
    """Joint elements by name."""
    origins: dict[str, tuple[tuple[Piece, ...], np.ndarray]]
    """Each joint's <origin> as pieces and as a 4x4 transform."""
    parent_of: dict[str, str]
    """Child link -> the joint above it."""
    children: dict[str, list[str]]
    """Link -> the joints below it."""
    bodies: dict[str, _Body]
    """Each link's inertial data in its own frame."""
    root: str = ""
    """The root link."""

    def child_link(self, jname: str) -> str:
        return self.joints[jname].find("child").get("link")

    def parent_link(self, jname: str) -> str:
        return self.joints[jname].find("parent").get("link")

    def below(self, link: str) -> list[str]:
        """``link`` and every link below it (depth first, without recursion)."""
        out, stack = [], [link]
        while stack:
            lk = stack.pop()
            out.append(lk)
            stack.extend(self.child_link(j) for j in self.children[lk])
        return out


def _read_links(rd: _Reader, root: Any) -> dict[str, Any]:
    links: dict[str, Any] = {}
    for i, el in enumerate(root.findall("link")):
        lname = el.get("name")
        if not lname:
            raise rd.fail(f"<link> #{i + 1}", "missing attribute 'name'")
        if lname in links:
            raise rd.fail(f"link {lname!r}", "defined twice")
        links[lname] = el
    if not links:
        raise rd.fail("<robot>", "no <link>")
    return links


def _check_joint(rd: _Reader, el: Any, where: str, links: dict[str, Any]) -> dict[str, str]:
    """A joint element's type, ends and numbers, strictly; returns its parent and child."""
    jtype = el.get("type")
    if jtype not in _TYPES:
        raise rd.fail(where, f"type={show(jtype)}: must be one of {', '.join(_TYPES)}")
    ends = {}
    for tag in ("parent", "child"):
        e = el.find(tag)
        if e is None or not e.get("link"):
            raise rd.fail(where, f"missing <{tag} link=...>")
        if e.get("link") not in links:
            raise rd.fail(f"{where} <{tag}>", f"no link named {show(e.get('link'))}")
        ends[tag] = e.get("link")
    if jtype in _MOVING and el.find("axis") is not None:
        rd.floats(el.find("axis"), "xyz", f"{where} <axis>", 3)
    for tag, attrs in (("limit", ("lower", "upper", "velocity", "effort")),
                       ("dynamics", ("damping", "friction"))):
        sub = el.find(tag)
        for attr in attrs:
            if sub is not None and sub.get(attr) is not None:
                rd.floats(sub, attr, f"{where} <{tag}>", 1)
    if jtype in _MOVING and el.find("limit") is not None:
        _check_limit(rd, el.find("limit"), f"{where} <limit>", jtype)
    return ends


def _check_limit(rd: _Reader, lim: Any, where: str, jtype: str) -> None:
    """A moving joint's <limit>, as a DH spec's ``limits``: lower <= upper, and velocity and
    effort not negative (0, which URDF writers put for "not given", means no limit)."""
    def value(attr: str) -> float | None:
        return rd.floats(lim, attr, where, 1)[0] if lim.get(attr) is not None else None

    lo, hi = value("lower"), value("upper")
    if jtype != "continuous" and lo is not None and hi is not None and lo > hi:
        raise rd.fail(where, f"lower={lo:g} must be <= upper={hi:g}: both stops would press "
                             f"the joint")
    for attr in ("velocity", "effort"):
        v = value(attr)
        if v is not None and v < 0:
            raise rd.fail(where, f"{attr}={v:g} must be >= 0 (0: no {attr} limit)")


def _read_tree(rd: _Reader, root: Any, inertia_check: str) -> _Tree:
    """Links and joints read strictly, then checked to be one tree (no second parent, no
    loop, one root)."""
    links = _read_links(rd, root)
    tree = _Tree(links, {}, {}, {}, {k: [] for k in links}, {})
    for i, el in enumerate(root.findall("joint")):
        jname = el.get("name")
        if not jname:
            raise rd.fail(f"<joint> #{i + 1}", "missing attribute 'name'")
        where = f"joint {jname!r}"
        if jname in tree.joints:
            raise rd.fail(where, "defined twice")
        ends = _check_joint(rd, el, where, links)
        if ends["child"] in tree.parent_of:
            raise rd.fail(where, f"link {ends['child']!r} is already the child of joint "
                                 f"{tree.parent_of[ends['child']]!r}: a URDF is a tree (a link "
                                 f"with two parents closes a loop)")
        if ends["child"] == ends["parent"]:
            raise rd.fail(where, f"link {ends['child']!r} is its own parent (a loop)")
        tree.joints[jname] = el
        tree.parent_of[ends["child"]] = jname
        tree.children[ends["parent"]].append(jname)
        tree.origins[jname] = rd.origin(el, where)
    tree.bodies = {lname: rd.body(el, f"link {lname!r}", inertia_check)
                   for lname, el in links.items()}
    roots = [k for k in links if k not in tree.parent_of]
    if not roots:
        raise rd.fail("<robot>", "every link is the child of a joint: the joints form a loop")
    reach = set(tree.below(roots[0]))
    if len(roots) > 1:
        raise rd.fail("<robot>", f"several root links ({', '.join(roots[:6])}): a URDF is one "
                                 f"tree; join them with fixed joints")
    cut = [k for k in links if k not in reach]
    if cut:
        loop = sorted(tree.parent_of[k] for k in cut)
        raise rd.fail(f"joint {loop[0]!r}", f"joints {', '.join(loop[:6])} form a loop (links "
                                            f"{', '.join(sorted(cut)[:6])} never reach the root "
                                            f"{roots[0]!r})")
    tree.root = roots[0]
    return tree


def _chain_path(rd: _Reader, tree: _Tree, base: str | None, tip: str | None
                ) -> tuple[str, str, list[str]]:
    """The base and tip links (defaults: the root, the only leaf below the base) and the
    joints from one to the other."""
    links = tree.links
    base = base if base is not None else tree.root
    if base not in links:
        raise rd.fail("base", f"no link named {show(base)} (links: "
                              f"{', '.join(list(links)[:12])})")
    below = tree.below(base)
    if tip is None:
        leaves = [k for k in below if not tree.children[k]]
        if len(leaves) != 1:
            raise rd.fail("tip", f"{len(leaves)} leaf links below {base!r} "
                                 f"({', '.join(sorted(leaves))}); choose the tip with --tip "
                                 f"LINK (tip: in a YAML spec)")
        tip = leaves[0]
    if tip not in links:
        raise rd.fail("tip", f"no link named {show(tip)} (links: {', '.join(list(links)[:12])})")
    if tip not in below:
        raise rd.fail("tip", f"link {tip!r} is not below the base {base!r}")
    path_joints: list[str] = []
    lk = tip
    while lk != base:
        path_joints.append(tree.parent_of[lk])
        lk = tree.parent_link(tree.parent_of[lk])
    path_joints.reverse()
    return base, tip, path_joints


def _joint_limits(yj: Any, jtype: str) -> dict[str, float] | None:
    """A joint's <limit> as numbers (a continuous joint has no position limits)."""
    if yj.limit is None:
        return None
    lim = {k: float(v) for k in ("lower", "upper", "velocity", "effort")
           if (v := getattr(yj.limit, k)) is not None}
    # a velocity or effort of 0 is URDF writers' "not given" (the format requires both)
    lim = {k: v for k, v in lim.items() if k in ("lower", "upper") or v > 0}
    if jtype == "continuous":
        lim = {k: v for k, v in lim.items() if k in ("velocity", "effort")}
    return lim or None


def _joint_friction(rd: _Reader, yj: Any, where: str,
                    overrides: Mapping[str, float]) -> dict[str, float]:
    """A joint's <dynamics> as the spec's friction fields, with the spec's overrides."""
    dyn = yj.dynamics
    fric = {"viscous": float(dyn.damping) if dyn is not None and dyn.damping else 0.0,
            "coulomb": float(dyn.friction) if dyn is not None and dyn.friction else 0.0,
            "coulomb_velocity": 0.01, "rotor_inertia": 0.0}
    for key, attr in (("viscous", "damping"), ("coulomb", "friction")):
        if fric[key] < 0:
            raise rd.fail(f"{where} <dynamics>", f"{attr} must be >= 0, got {fric[key]:g}")
    fric.update(overrides)
    return fric


class _Walk:
    """The walk from base to tip: fixed joints merged into the next moving one, branches
    off the chain locked at zero and lumped onto the moving link they hang from (or
    dropped when fixed to the base), each moving joint a :class:`ChainJoint`."""

    def __init__(self, rd: _Reader, tree: _Tree, on_path: set[str]) -> None:
        self.rd, self.tree, self.on_path = rd, tree, on_path
        self.out: list[ChainJoint] = []
        self.moving_links: list[str] = []
        self.moving_bodies: list[_Body] = []
        self.pending: tuple[Piece, ...] = ()  # fixed joints' pieces not yet merged
        self.locked: list[str] = []
        self.dropped: list[str] = []

    def _own(self, lk: str, frame: np.ndarray, into: _Body) -> None:
        b, R = self.tree.bodies[lk], frame[:3, :3]
        into.add(_Body(b.m, frame[:3, 3] + matmul(R, b.c), matmul(matmul(R, b.I), R.T)), lk)

    def _hang(self, lk: str, frame: np.ndarray, into: _Body | None) -> None:
        """Lock every branch off the chain below ``lk`` at zero and lump it into ``into``
        (None: the branch is fixed to the base and dropped)."""
        tree = self.tree
        stack = [(j, frame) for j in reversed(tree.children[lk]) if j not in self.on_path]
        while stack:  # depth first, without recursion (a branch may be thousands deep)
            j, at = stack.pop()
            kind = tree.joints[j].get("type")
            label = j if kind == "fixed" else f"{j} ({kind}, locked at 0)"
            (self.locked if into is not None else self.dropped).append(label)
            Tj = tree.origins[j][1]
            sub = tree.child_link(j)
            if into is not None:
                self._own(sub, matmul(at, Tj), into)
            stack.extend((k, matmul(at, Tj)) for k in reversed(tree.children[sub]))

    def run(self, base: str, path_joints: list[str], ymap: dict[str, Any],
            overrides: Mapping[str, Mapping[str, float]]) -> None:
        """Walk ``path_joints`` from ``base``."""
        rd, tree = self.rd, self.tree
        T = np.eye(4)  # the current URDF link frame in the current moving link frame
        body: _Body | None = None  # the current moving link's body (None: fixed to the base)
        self._hang(base, np.eye(4), None)
        for jname in path_joints:
            el, where = tree.joints[jname], f"joint {jname!r}"
            jtype = el.get("type")
            pieces, Tj = tree.origins[jname]
            child = tree.child_link(jname)
            if jtype in ("floating", "planar"):
                raise rd.fail(where, f"a {jtype} joint cannot be on the chain (only revolute, "
                                     f"continuous, prismatic and fixed joints)")
            if jtype != "fixed" and el.find("mimic") is not None:
                raise rd.fail(f"{where} <mimic>", "a mimic joint cannot be on the chain (it is "
                                                  "not a degree of freedom of its own)")
            if jtype == "fixed":
                self.pending += pieces
                T = matmul(T, Tj)
                if body is not None:
                    self._own(child, T, body)
                self._hang(child, T, body)
                continue
            b = tree.bodies[child]
            body = _Body(b.m, b.c.copy(), b.I.copy())
            self._hang(child, np.eye(4), body)
            self.moving_links.append(child)
            self.moving_bodies.append(body)
            self.out.append(self._moving_joint(jname, jtype, pieces, ymap[jname],
                                               overrides.get(jname, {})))
            self.pending, T = (), np.eye(4)

    def _moving_joint(self, jname: str, jtype: str, pieces: tuple[Piece, ...], yj: Any,
                      overrides: Mapping[str, float]) -> ChainJoint:
        """The chain joint of a moving URDF joint, the pending fixed joints merged in."""
        rd, where = self.rd, f"joint {jname!r}"
        axis = tuple(float(x) for x in yj.axis) if yj.axis is not None else (1.0, 0.0, 0.0)
        A = rd.axis_pieces(axis, where)
        inverse = tuple(Rotation(p.axis, -p.angle, _negated(p.text))
                        for p in reversed(A) if isinstance(p, Rotation))
        fric = _joint_friction(rd, yj, where, overrides)
        if self.pending:  # fixed joints before this one: one constant transform
            pieces = rd.composed(self.pending + pieces, f"{where} <origin> with the fixed "
                                                        f"joints merged into it")
        before, offset, text = _fold_offset(pieces + A, jtype == "prismatic")
        return ChainJoint(name=jname, type="prismatic" if jtype == "prismatic" else "revolute",
                          before=before, offset=offset, after=inverse, offset_text=text,
                          mass=0.0, com=(0.0, 0.0, 0.0), inertia=(0.0,) * 6,
                          limits=_joint_limits(yj, jtype), **fric)

    def joints_with_bodies(self) -> list[ChainJoint]:
        """The chain joints with their links' lumped masses, first moments and inertias."""
        final = []
        for lk, b, j in zip(self.moving_links, self.moving_bodies, self.out, strict=True):
            if b.m <= 0:
                raise self.rd.fail(f"link {lk!r} <inertial><mass>",
                                   f"the link moved by joint {j.name!r} needs a mass > 0 (got "
                                   f"{b.m:g}, with the links fixed to it)")
            Ic = b.I
            final.append(replace(j, mass=b.m, com=tuple(float(x) for x in b.c),
                                 inertia=(Ic[0, 0], Ic[1, 1], Ic[2, 2], Ic[0, 1], Ic[0, 2],
                                          Ic[1, 2])))
        return final


def _tool_pieces(rd: _Reader, pending: tuple[Piece, ...], tool: Sequence[float],
                 tool_rpy: Sequence[float]) -> tuple[Piece, ...]:
    """The tool frame in the last moving link: the fixed joints after it, then ``tool``
    and ``tool_rpy``."""
    pieces = rd.composed(pending, "the fixed joints to the tip") if pending else ()
    if tuple(tool) != (0.0, 0.0, 0.0):
        pieces += (Translation(tuple(float(x) for x in tool)),)
    for x in tool_rpy:
        rd.chk.bounded(float(x), "tool_rpy", "angle")
    return pieces + rd.rpy_pieces(tuple(float(x) for x in tool_rpy), "tool_rpy")


def _model_name(rd: _Reader, root: Any, name: str | None) -> str:
    """``name``, or the URDF's robot name made valid."""
    if name is None:
        name = robot_name(root.get("name") or "")
        if name is None:
            raise rd.fail("<robot name>", f"{show(root.get('name'))} cannot name the model "
                                          f"(it names C symbols and a folder); give --name")
    elif name_problem(name):
        raise rd.fail("name", f"{name_problem(name)}, got {show(name)}")
    return name


def _on_chain(entries: dict[str, None], joints: set[str]) -> list[str]:
    """The snap and near-miss entries of the joints that shape the model (the chain's, and
    the branches lumped onto it); a joint dropped with the rest of the tree is no matter."""
    out = []
    for text in entries:
        m = re.match(r"(?:joint|link) '([^']*)'", text)
        if m is None or m.group(1) in joints:
            out.append(text)
    return out


def _snap_note(snapped: list[str]) -> list[str]:
    """The snapped angles: up to three one per line (the value and the angle taken), more
    as one note (where, and by how much at most)."""
    if len(snapped) <= 3:
        return [f"snapped: {t}" for t in snapped]
    offs = [float(m.group(1)) for t in snapped if (m := re.search(r"off by ([0-9.e+-]+)", t))]
    where: dict[str, list[str]] = {}
    for t in snapped:
        m = re.match(r"(joint|link) '([^']*)'(.*?) = ", t)
        name, what = ((f"{m.group(1)} {m.group(2)}", m.group(3).split()[-1]) if m
                      else (t.split(" = ")[0], ""))
        where.setdefault(name, []).append(what)
    items = [f"{k} ({', '.join(w for w in v if w)})" if any(v) else k for k, v in where.items()]
    shown = "; ".join(items[:8]) + (f"; and {len(items) - 8} more" if len(items) > 8 else "")
    most = f" (off by at most {max(offs):.2g})" if offs else ""
    return [f"snapped to exact multiples of pi/2{most}: {len(snapped)} angles of {shown}"]


def _notes(rd: _Reader, fixed: list[str], locked: list[str], dropped: list[str],
           joints: set[str] | None = None) -> list[str]:
    """What the front end did, for the manifest and the user (the snapped angles of the
    joints that shape the model, ``joints``, in one line)."""
    notes = []
    if fixed:
        notes.append(f"fixed joints merged: {', '.join(fixed)}")
    if locked:
        notes.append(f"off the chain, lumped onto the moving link they hang from: "
                     f"{', '.join(locked)}")
    if dropped:
        notes.append(f"fixed to the base and dropped: {', '.join(dropped)}")
    snapped = list(rd.snapped) if joints is None else _on_chain(rd.snapped, joints)
    return notes + _snap_note(snapped)
