"""Command line: ``modelgen generate SPEC [--out DIR]`` and ``modelgen validate SPEC``.

SPEC is a DH spec, a URDF robot spec (YAML with ``urdf:``) or a URDF file; a URDF file takes
``--base``, ``--tip``, ``--tool X Y Z``, ``--name`` and ``--inertia-check`` (a YAML spec
says them itself). What the URDF front end did (fixed joints merged, branches lumped,
angles snapped) is printed as ``note:`` lines, what it accepted with doubts as ``warning:``.

Exit status: 0 on success, 2 for a bad spec, an unusable output folder or any other input
error (the message names the file, the field and the reason, and nothing is written).

``generate`` writes ``./generated/<robot>`` in the current folder unless ``--out`` is given;
an existing folder holding files modelgen did not write is refused (``--force`` writes beside
them), see :mod:`forcectrl.io.outputs`.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import casadi as ca

from forcectrl.io import interrupt
from forcectrl.io.errors import one_line, quiet_broken_pipe
from forcectrl.io.exprs import angle_arg, negative_angles
from forcectrl.io.outputs import OutputError
from modelgen import __version__
from modelgen.chain import Chain
from modelgen.emit import generate
from modelgen.robot import load_robot
from modelgen.spec import SpecError

__all__ = ["default_out_dir", "main"]


def default_out_dir(robot: str) -> Path:
    """``generated/<robot>`` in the current folder (where ``forcectrl`` looks first)."""
    return Path("generated") / robot


def _load(args: argparse.Namespace) -> Chain:
    """The robot's chain, with what the front end did printed as ``note:`` lines and what
    the validator reports as ``warning:`` lines."""
    urdf_opts = {"base": args.base, "tip": args.tip, "tool": args.tool,
                 "tool_rpy": args.tool_rpy, "name": args.name,
                 "inertia_check": args.inertia_check}
    chain = load_robot(args.spec, **urdf_opts)
    where = chain.inputs[-1].path if chain.front_end == "urdf" else args.spec
    if chain.notes or chain.warnings:  # the file once, then one line each
        print(f"modelgen: {_short_path(where)}:", file=sys.stderr)
    for note in chain.notes:
        print(f"  note: {note}", file=sys.stderr)
    for note in chain.warnings:
        print(f"  warning: {note}", file=sys.stderr)
    return chain


def _short_path(path: str | Path) -> str:
    """``path`` relative to the current folder where that is shorter."""
    text = str(path)
    try:
        rel = os.path.relpath(text)
    except ValueError:
        return text
    return rel if len(rel) < len(text) else text


def _describe(chain: Chain) -> str:
    kinds = ", ".join(j.type for j in chain.joints)
    if chain.front_end == "urdf":
        how = f"URDF chain {chain.info['base']} -> {chain.info['tip']}"
    else:
        how = f"{chain.convention} DH"
    return f"robot {chain.name!r}, {chain.n} joints ({kinds}), {how}"


def _cmd_validate(args: argparse.Namespace) -> int:
    chain = _load(args)
    print(f"{args.spec}: ok: {_describe(chain)}")
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    spec = _load(args)
    out = Path(args.out) if args.out else default_out_dir(spec.name)
    print(f"generating {spec.name} from {args.spec}: {_describe(spec)}", flush=True)
    res = generate(spec, out, progress=lambda m: print(f"  .. {m}", flush=True),
                   force=args.force)
    print(f"wrote {out}")
    width = max(len(k) for k in res.op_counts)
    for name, f in res.functions.items():
        ins = ", ".join(f"{f.name_in(i)}[{f.size1_in(i)}x{f.size2_in(i)}]"
                        for i in range(f.n_in()))
        print(f"  {name:<{width}}  {res.op_counts[name]:>6} ops   {f.name()}({ins})")
    print(f"done in {res.seconds:.2f} s")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    parser = argparse.ArgumentParser(
        prog="modelgen",
        description="Derive a robot's dynamics from its DH spec or URDF and emit CasADi "
                    "functions and C.",
        epilog="Exit status: 0 success, 2 bad spec, output folder or any other input "
               "error, 130 interrupted.")
    parser.add_argument("--version", action="version",
                        version=f"modelgen {__version__} (CasADi {ca.__version__})")
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("generate", help="derive the model and write generated/<robot>/",
                         description="Derive p, J, Jdot, B, C, g, d and write serialized "
                                     "CasADi functions, C source/header and manifest.json.")
    gen.add_argument("spec", help="robot spec YAML (DH or urdf:) or a URDF file, e.g. "
                                  "modelgen/robots/smart3.yaml")
    gen.add_argument("--out", help="output folder (default: ./generated/<robot>)")
    gen.add_argument("--force", action="store_true",
                     help="write into a folder that holds other files, beside them")
    _urdf_options(gen)
    gen.set_defaults(func=_cmd_generate)
    val = sub.add_parser("validate", help="check a spec and report problems",
                         description="Validate a robot spec or URDF; exit 2 with the field "
                                     "path (or element) and the reason if it is invalid.")
    val.add_argument("spec", help="robot spec YAML or URDF file")
    _urdf_options(val)
    val.set_defaults(func=_cmd_validate)
    return parser


def _urdf_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("URDF file options (a YAML spec says them itself)")
    g.add_argument("--base", metavar="LINK", help="first link of the chain (default: the root)")
    g.add_argument("--tip", metavar="LINK",
                   help="last link of the chain (default: the only leaf below the base)")
    g.add_argument("--tool", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="controlled point in the tip link's frame, m (default: its origin)")
    g.add_argument("--tool-rpy", nargs=3, type=angle_arg, metavar=("R", "P", "Y"),
                   help="tool frame in the tip link's frame, rad, R = Rz(Y) Ry(P) Rx(R) "
                        "(default: the tip link's frame)")
    g.add_argument("--name", help="robot name (default: the URDF's robot name)")
    g.add_argument("--inertia-check", choices=("strict", "warn"),
                   help="strict (default): refuse an inertia breaking the triangle "
                        "inequality; warn: accept it with a warning")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``modelgen`` console script."""
    args = build_parser().parse_args(negative_angles(sys.argv[1:] if argv is None else argv))
    try:
        with interrupt.watching():
            status = args.func(args)
            interrupt.check()  # a Ctrl-C some code swallowed is still the user's
            return status
    except (SpecError, OutputError) as exc:
        print(f"modelgen: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("modelgen: interrupted; nothing was written", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return quiet_broken_pipe()
    except (OSError, RuntimeError, ValueError, TypeError, OverflowError, RecursionError,
            MemoryError) as exc:
        if interrupt.interrupted():  # an interrupt a library turned into an error
            print("modelgen: interrupted; nothing was written", file=sys.stderr)
            return 130
        # input the checks above did not name: still one line, exit 2, nothing written
        print(f"modelgen: error: {one_line(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
