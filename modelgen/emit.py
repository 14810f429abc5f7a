"""Emission of a derived model: CasADi functions, C code and a manifest.

Follows the acados pipeline: every function is *declared* first
(:func:`declare_functions`), then all are emitted in one pass with common-subexpression
elimination into a temporary folder that replaces the output folder only when
everything succeeded. ``manifest.json`` records a hash of the inputs (the spec bytes,
every generator module, the generator and CasADi versions) so that stale artifacts are
detected, and a hash of every file written so that damaged artifacts are detected.

Layout of ``generated/<robot>/``::

    manifest.json          inputs hash, versions, functions (I/O names, shapes, op counts)
    spec.yaml | spec.urdf  the spec the folder was generated from (a byte copy)
    robot.urdf             the URDF a YAML spec names (a byte copy), for a URDF robot
    <robot>_model.c/.h     C code of all functions (CasADi code generator)
    <name>.casadi          each function serialized (loadable without a compiler)

The functions are the model terms (fk, J, Jdot, B, C, g, friction, nle, rnea, fd, the tool
frame's R, Jg and Jg_drift, and terms, all of them in one call), each in the form with fewer
operations (:func:`modelgen.derive.derive_casadi`; the manifest records it), and, for an
arm of 3 joints or more, the controller step of each force law for the position task
(``controller_<law>``) and, from 6 joints, for the full-pose task
(``controller_<law>_full``; see :mod:`modelgen.controller`).
"""

from __future__ import annotations

import ast
import hashlib
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import sympy

from forcectrl.io import safeio
from forcectrl.io.integrity import seal
from forcectrl.io.outputs import plan_output, write_folder
from forcectrl.io.safeio import file_sha256
from modelgen import __version__
from modelgen.base import BaseParameterError
from modelgen.chain import Chain, InputFile, as_chain
from modelgen.controller import LAWS, PARAMS, STATE, declare_controllers, orientations
from modelgen.decl import FunctionDecl
from modelgen.derive import SymbolicModel, derive_casadi
from modelgen.recursive import tool_in_link
from modelgen.regressor import KINDS, motor_count, parameter_names, parameter_values
from modelgen.spec import RobotSpec, SpecError
from modelgen.transmission import MOTOR_KINDS

__all__ = [
    "MANIFEST",
    "FunctionDecl",
    "GenerationResult",
    "build_functions",
    "check_model",
    "declare_functions",
    "generate",
    "generator_sources",
    "op_count",
    "runtime_imports",
    "spec_relpath",
]

MANIFEST = "manifest.json"
MANIFEST_SCHEMA = 1


@dataclass
class GenerationResult:
    """What :func:`generate` wrote."""

    out_dir: Path
    """The output folder."""
    functions: dict[str, ca.Function]
    """The generated functions by short name."""
    op_counts: dict[str, int]
    """Operation count of each function."""
    seconds: float
    """Wall time of derivation and emission."""
    files: list[str] = field(default_factory=list)
    """Files written into ``out_dir``."""


def op_count(f: ca.Function) -> int:
    """Operation count of a CasADi function: ``n_instructions - nnz_in - nnz_out``.

    Never negative: a function whose outputs are constants (friction of a frictionless
    robot) counts 0.
    """
    return max(0, int(f.n_instructions() - f.nnz_in() - f.nnz_out()))


def declare_functions(model: SymbolicModel) -> list[FunctionDecl]:
    """All functions generated for a robot, declared before any is emitted."""
    q, qd = ("q", model.q), ("qd", model.qd)
    forms = model.forms or {}

    def form(term: str) -> str:
        return forms.get(term, "expanded")

    return [
        FunctionDecl("fk", (q,), (("p", model.p),), "tool-point position p(q), base frame",
                     form("p")),
        FunctionDecl("J", (q,), (("J", model.J),), "translational Jacobian, eq. (2)", form("J")),
        FunctionDecl("Jdot", (q, qd), (("Jdot", model.Jdot),), "time derivative of J",
                     form("Jdot")),
        FunctionDecl("B", (q,), (("B", model.B),), "inertia matrix incl. rotor inertia, eq. (1)",
                     form("B")),
        FunctionDecl("C", (q, qd), (("C", model.C),), "Coriolis matrix, Christoffel form, eq. (1)",
                     form("C")),
        FunctionDecl("g", (q,), (("g", model.g),), "gravity torques, eq. (1)", form("g")),
        FunctionDecl("friction", (qd,), (("d", model.d),), "friction torques d(qd), eq. (1)"),
        FunctionDecl("nle", (q, qd), (("h", model.nle),),
                     "nonlinear effects C qd + g of eq. (1)", form("nle")),
        FunctionDecl("rnea", (q, qd, ("qdd", model.qdd)), (("tau", model.rnea),),
                     "inverse dynamics B qdd + C qd + g of eq. (1), friction excluded",
                     form("rnea")),
        FunctionDecl("R", (q,), (("R", model.R),), "tool frame rotation (base frame)",
                     form("R")),
        FunctionDecl("Jg", (q,), (("Jg", model.Jg),),
                     "geometric Jacobian of the tool frame, base frame, linear rows on top",
                     form("Jg")),
        FunctionDecl("Jg_drift", (q, qd), (("a", model.Jg_drift),),
                     "Jg_dot qd: tool-point classical and frame angular acceleration at qdd = 0",
                     form("Jg_drift")),
        FunctionDecl("frames", (q,), (("P", model.frames),),
                     "origins of the base, each link frame and the tool point (columns, base "
                     "frame): the arm's skeleton", form("frames")),
        FunctionDecl("fd", (q, qd, ("tau", model.tau)), (("qdd", model.fd),),
                     "forward dynamics B^-1 (tau - C qd - g), friction excluded"),
        FunctionDecl("terms", (q, qd),
                     tuple(zip(("p", "J", "Jdot", "B", "C", "g"), model.terms or (
                         model.p, model.J, model.Jdot, model.B, model.C, model.g), strict=True))
                     + ((("R", model.R), ("Jg", model.Jg), ("Jg_drift", model.Jg_drift))
                        if model.R is not None else ()),
                     "p, J, Jdot, B, C, g and the tool frame's R, Jg, Jg_drift in one call, "
                     "sharing subexpressions", forms.get("terms", "expanded")),
        *_declare_identification(model),
        *declare_controllers(model),
    ]


def _declare_identification(model: SymbolicModel) -> list[FunctionDecl]:
    """The regressor and the base regressor (their columns: :mod:`modelgen.regressor`,
    :mod:`modelgen.base`)."""
    if model.Y is None or model.base is None:
        return []
    ins = (("q", model.q), ("qd", model.qd), ("qdd", model.qdd))
    Yb = model.Y[:, model.base.columns]
    return [
        FunctionDecl("regressor", ins, (("Y", model.Y),),
                     "Y(q, qd, qdd) theta = rnea + friction: the torques of eq. (1) linear in "
                     "the 13 standard parameters per joint", "recursive"),
        FunctionDecl("base_regressor", ins, (("Yb", Yb),),
                     "Yb(q, qd, qdd) beta = Y theta, beta = K theta: the regressor of the base "
                     "parameters", "recursive"),
        *([] if model.Y_sl is None else [FunctionDecl(
            "regressor_sl", (("q", model.q), ("qd", model.qd), ("qd_r", model.qd_r),
                             ("qdd_r", model.qdd)), (("Y", model.Y_sl),),
            "Slotine-Li regressor: Y(q, qd, qd_r, qdd_r) theta = B qdd_r + C(q, qd) qd_r + g "
            "+ friction(qd), C in Christoffel form", "recursive")]),
        *([] if model.slotine_li is None else [FunctionDecl(
            "slotine_li", (("q", model.q), ("qd", model.qd), ("qd_r", model.qd_r),
                           ("qdd_r", model.qdd), ("theta", model.slotine_li[0]),
                           ("s", model.slotine_li[1])),
            (("tau", model.slotine_li[2]), ("Yt_s", model.slotine_li[3])),
            "an adaptive law's sample: tau = Y theta and Y^T s, Y the Slotine-Li regressor",
            (model.forms or {}).get("slotine_li", "regressor"))]),
    ]


def _parameters_entry(model: SymbolicModel) -> dict | None:
    """What the manifest records of the standard and base parameters."""
    if model.base is None:
        return None
    b = model.base
    n = model.chain.n
    return {
        "standard": {"names": parameter_names(n, motor_count(model.chain)),
                     "values": parameter_values(model.chain).tolist(),
                     "per_joint": list(KINDS),
                     **({"per_motor": list(MOTOR_KINDS), "motors": n,
                         "transmission": [list(r) for r in model.chain.transmission.R],
                         "motor_speed_limit": (
                             list(model.chain.transmission.motor_speed_limit)
                             if model.chain.transmission.motor_speed_limit else None)}
                        if model.chain.transmission is not None else {}),
                     "frame": "each link's frame (the spec's); inertia about its origin",
                     "coulomb_velocity": [float(j.coulomb_velocity) for j in model.chain.joints],
                     "tool_in_link": dict(zip(("R", "p"), tool_in_link(model.chain),
                                              strict=True))},
        "base": {"names": b.names, "columns": b.columns, "values": b.values.tolist(),
                 "map": b.K.tolist(), "expressions": b.expressions, "no_effect": b.no_effect,
                 "singular_values": list(b.singular_values), "states": b.states},
    }


def build_functions(spec: RobotSpec | Chain, decls: list[FunctionDecl]) -> dict[str, ca.Function]:
    """CasADi Functions (with cse) named ``<robot>_<name>`` from the declarations."""
    out = {}
    for d in decls:
        out[d.name] = ca.Function(
            f"{spec.name}_{d.name}",
            [e for _, e in d.inputs], [ca.densify(e) for _, e in d.outputs],
            [n for n, _ in d.inputs], [n for n, _ in d.outputs], {"cse": True})
    return out


def check_model(chain: Chain, funcs: dict[str, ca.Function]) -> None:
    """Refuse a model that no simulation could use, before anything is written: B, C, g and
    the tool point must be finite and B positive definite at q = 0 and at a few seeded
    random states (numbers so large that they overflow, a joint that moves no inertia).

    Raises
    ------
    SpecError
        Naming the robot's source, the term and the state.
    """
    rng = np.random.default_rng(0)
    n = chain.n
    states = [(np.zeros(n), np.zeros(n))] + [(rng.uniform(-1, 1, n), rng.uniform(-1, 1, n))
                                              for _ in range(3)]
    for q, qd in states:
        at = f"at q = {np.array2string(q, precision=3)}"
        vals = {"B": funcs["B"](q), "C": funcs["C"](q, qd), "g": funcs["g"](q),
                "fk": funcs["fk"](q)}
        for name, v in vals.items():
            if not np.all(np.isfinite(np.array(v))):
                raise SpecError(chain.source, "", f"{name} is not finite {at}: the masses, "
                                                  f"lengths or inertias are too large")
        B = np.array(vals["B"])
        try:
            np.linalg.cholesky(0.5 * (B + B.T))
        except np.linalg.LinAlgError:
            eig = np.linalg.eigvalsh(0.5 * (B + B.T))
            joint = chain.joints[int(np.argmin(np.abs(np.diag(B))))].name
            raise SpecError(chain.source, "", f"the inertia matrix B is not positive definite "
                                              f"{at} (eigenvalues down to {eig[0]:.3g}): a "
                                              f"joint moves no inertia (look at {joint!r})"
                            ) from None
    _check_jacobian(chain, funcs, [q for q, _ in states])


def _check_jacobian(chain: Chain, funcs: dict[str, ca.Function], states: list) -> None:
    """Refuse an arm whose joints cannot move the tool point in min(3, n) directions at any
    of ``states``: singular everywhere (parallel prismatic axes, revolute axes through the
    tool point, a planar arm of 3 or more joints), no controller of eq. (8) can use it."""
    want = min(3, chain.n)
    ranks = []
    for q in states:
        J = np.array(funcs["J"](q))
        scale = max(1.0, float(np.abs(J).max()))
        ranks.append(int(np.linalg.matrix_rank(J, tol=1e-9 * scale)))
    if max(ranks) < want:
        raise SpecError(chain.source, "joints",
                        f"the tool Jacobian J has rank {max(ranks)} < {want} at q = 0 and at 3 "
                        f"random states: the joints move the tool point in at most "
                        f"{max(ranks)} direction{'s' if max(ranks) != 1 else ''} (parallel "
                        f"prismatic axes, revolute axes through the tool point, or a planar "
                        f"arm), so J is singular everywhere and no task of eq. (8) can be "
                        f"controlled")


def _sha256(path: Path) -> str:
    return file_sha256(path)


def generator_sources() -> dict[str, str]:
    """sha256 of every module generation runs, keyed ``modelgen/<file>.py`` and
    ``forcectrl/<file>.py``.

    Recorded in the manifest as inputs of the artifacts (with the spec), so that a folder
    generated by other generator code is detected as stale, as acados does with its
    ``is_code_reuse_possible`` hash. Besides every ``modelgen`` module, the runtime modules
    the generator imports (``forcectrl.closedloop.plant.spd_solve``, the controller layout,
    ``forcectrl.symbolic.orientation``, ...) and what they import in turn are covered
    (:func:`runtime_imports`).
    """
    pkg = Path(__file__).resolve().parent
    out = {f"modelgen/{f.name}": _sha256(f) for f in sorted(pkg.glob("*.py"))}
    runtime = Path(safeio.__file__).resolve().parents[1]  # forcectrl/
    for rel in runtime_imports(pkg, runtime):
        out[f"forcectrl/{rel}"] = _sha256(runtime / rel)
    return out


#: modelgen modules that only drive the command line (not the generated content)
_CLI_ONLY = ("cli.py",)


def _module_file(runtime_dir: Path, dotted: str) -> str | None:
    """The file of the forcectrl module ``forcectrl.<dotted>`` relative to the package
    (``symbolic/linalg.py``; a package's ``__init__.py``), or None if there is none."""
    rel = Path(*dotted.split("."))
    for candidate in (rel.with_suffix(".py"), rel / "__init__.py"):
        if (runtime_dir / candidate).is_file():
            return candidate.as_posix()
    return None


def runtime_imports(modelgen_dir: Path, runtime_dir: Path) -> list[str]:
    """The files of the ``forcectrl`` modules (paths in the package, sorted:
    ``io/safeyaml.py``) that the generator's modules import, and those they import in turn,
    with the ``__init__.py`` of every package on the way (importing a module runs them),
    read statically from the sources (``import forcectrl.x.y``, ``from forcectrl.x.y import
    ...``, at any depth of the file), so that the list is the same in every process."""

    def imports(path: Path) -> set[str]:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        found = set()
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     # the module, and the names it gives that are modules themselves
                     [node.module or "", *(f"{node.module}.{a.name}" for a in node.names)]
                     if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                parts = name.split(".")
                if parts[0] != "forcectrl" or len(parts) < 2:
                    continue
                for k in range(2, len(parts) + 1):  # the packages on the way, then the module
                    rel = _module_file(runtime_dir, ".".join(parts[1:k]))
                    if rel is not None:
                        found.add(rel)
        return found

    todo = set().union(*(imports(f) for f in modelgen_dir.glob("*.py")
                         if f.name not in _CLI_ONLY))
    done: set[str] = set()
    while todo:
        rel = todo.pop()
        done.add(rel)
        todo |= imports(runtime_dir / rel) - done
    return sorted(done)


def _io(f: ca.Function, kind: str) -> list[dict]:
    n = f.n_in() if kind == "in" else f.n_out()
    name = f.name_in if kind == "in" else f.name_out
    size = f.size_in if kind == "in" else f.size_out
    return [{"name": name(i), "shape": list(size(i))} for i in range(n)]


def spec_relpath(spec_file: str | Path, out_dir: Path) -> str:
    """The spec's path relative to the output folder (posix), as the manifest records it.

    Relative, so that a folder and its spec moved or cloned together still find each
    other (``generated/smart3`` records ``../../modelgen/robots/smart3.yaml``); absolute
    where no relative path exists (another drive).
    """
    src = Path(os.path.abspath(spec_file))
    try:
        return Path(os.path.relpath(src, out_dir)).as_posix()
    except ValueError:
        return src.as_posix()


def _input_entry(f: InputFile, out_dir: Path) -> dict:
    return {"file": Path(f.path).name, "sha256": f.sha256, "path": spec_relpath(f.path, out_dir),
            "copy": f.copy}


def _chain_entry(chain: Chain) -> dict:
    """What the manifest records of the chain: its joints (names, types, limits), what the
    front end did to the description, and front-end details (URDF: base, tip, options)."""
    return {
        "front_end": chain.front_end,
        "joints": [{"name": j.name, "type": j.type, "limits": j.limits} for j in chain.joints],
        "notes": list(chain.notes),
        **chain.info,
    }


def _write_all(chain: Chain, inputs: dict[str, bytes], funcs: dict[str, ca.Function],
               decls: list[FunctionDecl], tmp: Path, out_dir: Path,
               say: Callable[[str], None], parameters: dict | None = None) -> list[str]:
    files = []
    for f in chain.inputs:
        (tmp / f.copy).write_bytes(inputs[f.copy])
        files.append(f.copy)
    say("emitting serialized CasADi functions")
    for name, f in funcs.items():
        f.save(str(tmp / f"{name}.casadi"))
        files.append(f"{name}.casadi")
    say("emitting C code")
    cname = f"{chain.name}_model"
    cg = ca.CodeGenerator(f"{cname}.c", {"with_header": True, "verbose": False})
    for f in funcs.values():
        cg.add(f)
    cg.generate(str(tmp) + os.sep)
    files += [f"{cname}.c", f"{cname}.h"]
    spec_file, *others = chain.inputs
    manifest = {
        "schema": MANIFEST_SCHEMA,
        "robot": chain.name,
        "n": chain.n,
        "convention": chain.convention,
        "gravity": [float(x) for x in chain.gravity],
        "generator": {"name": "modelgen", "version": __version__,
                      "sources": generator_sources()},
        "casadi_version": ca.__version__,
        "sympy_version": sympy.__version__,
        "spec": {**_input_entry(spec_file, out_dir), "inertia_check": chain.inertia_check,
                 "warnings": list(chain.warnings)},
        "urdf": next((_input_entry(f, out_dir) for f in others if f.role == "urdf"), None),
        "chain": _chain_entry(chain),
        "c": {"source": f"{cname}.c", "header": f"{cname}.h"},
        "functions": {
            d.name: {
                "symbol": funcs[d.name].name(),
                "doc": d.doc,
                "serialized": f"{d.name}.casadi",
                "inputs": _io(funcs[d.name], "in"),
                "outputs": _io(funcs[d.name], "out"),
                "op_count": op_count(funcs[d.name]),
                "form": d.form,
            }
            for d in decls
        },
        "parameters": parameters,
        "controller": ({"laws": list(LAWS), "state": list(STATE), "params": list(PARAMS),
                        "orientations": list(orientations(chain.n))}
                       if "controller_adaptive" in funcs else None),
        "files": {name: _sha256(tmp / name) for name in sorted(files)},
    }
    (tmp / MANIFEST).write_text(json.dumps(seal(manifest), indent=2, sort_keys=True) + "\n")
    return [*files, MANIFEST]


def generate(robot: RobotSpec | Chain, out_dir: str | Path,
             progress: Callable[[str], None] | None = None,
             force: bool = False) -> GenerationResult:
    """Derive the model of ``robot`` and write all artifacts to ``out_dir`` atomically.

    Parameters
    ----------
    robot : RobotSpec or Chain
        Validated DH spec or the chain of any front end; the files it was read from
        (``Chain.inputs``) must still hold what was read: they are copied beside the model.
    out_dir : str or Path
        Target folder; replaced as a whole only when every artifact was written. An
        existing folder that holds files modelgen did not write is refused before any work
        (:func:`forcectrl.io.outputs.plan_output`).
    progress : callable, optional
        Receives a message at each stage.
    force : bool
        Write into a folder holding other files, beside them (nothing is deleted).

    Raises
    ------
    forcectrl.io.outputs.OutputError
        If ``out_dir`` cannot be used (checked before the derivation starts).
    """
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    chain = as_chain(robot)
    plan = plan_output(out_dir, force=force, tool="modelgen",
                       inputs=[f.path for f in chain.inputs])
    if not chain.inputs:
        raise RuntimeError(f"{chain.source}: the robot was not read from a file, so there is "
                           f"nothing to record its model against; write it to a file first")
    inputs = {}
    for f in chain.inputs:
        data = Path(f.path).read_bytes()
        if hashlib.sha256(data).hexdigest() != f.sha256:
            raise RuntimeError(f"{f.path} changed while generating; run again")
        inputs[f.copy] = data
    try:
        model = derive_casadi(chain, say)
        decls = declare_functions(model)
        say(f"building {len(decls)} CasADi functions with common-subexpression elimination")
        funcs = build_functions(chain, decls)
    except BaseParameterError as exc:
        raise SpecError(chain.source, "", f"no base parameters: {exc}") from None
    except RuntimeError as exc:  # CasADi refuses a degenerate expression structure
        last = str(exc).strip().splitlines()
        raise SpecError(chain.source, "", f"the model of this arm cannot be derived "
                                          f"({last[-1][:300] if last else exc}); look for "
                                          f"joints that move nothing or coincide") from None
    check_model(chain, funcs)
    written: list[str] = []
    write_folder(plan, lambda tmp: written.extend(
        _write_all(chain, inputs, funcs, decls, tmp, plan.path, say, _parameters_entry(model))))
    return GenerationResult(plan.path, funcs, {k: op_count(f) for k, f in funcs.items()},
                            time.perf_counter() - t0, written)
