"""Command line: ``modelgen generate SPEC [--out DIR]`` and ``modelgen validate SPEC``.

Exit status: 0 on success, 2 for a bad spec or an unusable output folder (the message names
the file, the field and the reason, and nothing is written), 1 for any other failure.

``generate`` writes ``./generated/<robot>`` in the current folder unless ``--out`` is given;
an existing folder holding files modelgen did not write is refused (``--force`` writes beside
them), see :mod:`forcectrl.outputs`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from forcectrl.cli import quiet_broken_pipe
from forcectrl.outputs import OutputError
from modelgen.emit import generate
from modelgen.spec import SpecError, load_spec

__all__ = ["default_out_dir", "main"]


def default_out_dir(robot: str) -> Path:
    """``generated/<robot>`` in the current folder (where ``forcectrl`` looks first)."""
    return Path("generated") / robot


def _load(path: str):
    """The spec, with what the validator reports printed as ``warning:`` lines."""
    spec = load_spec(path)
    for note in spec.warnings:
        print(f"modelgen: warning: {path}: {note}", file=sys.stderr)
    return spec


def _cmd_validate(args: argparse.Namespace) -> int:
    spec = _load(args.spec)
    kinds = ", ".join(j.type for j in spec.joints)
    print(f"{args.spec}: ok: robot {spec.name!r}, {spec.n} joints ({kinds}), "
          f"{spec.convention} DH")
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    spec = _load(args.spec)
    out = Path(args.out) if args.out else default_out_dir(spec.name)
    print(f"generating {spec.name} ({spec.n} joints) from {args.spec}", flush=True)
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
        description="Derive a robot's dynamics from its DH spec and emit CasADi functions and C.",
        epilog="Exit status: 0 success, 2 bad spec or output folder, 1 other failure, 130 "
               "interrupted.")
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("generate", help="derive the model and write generated/<robot>/",
                         description="Derive p, J, Jdot, B, C, g, d and write serialized "
                                     "CasADi functions, C source/header and manifest.json.")
    gen.add_argument("spec", help="robot spec YAML, e.g. modelgen/robots/smart3.yaml")
    gen.add_argument("--out", help="output folder (default: ./generated/<robot>)")
    gen.add_argument("--force", action="store_true",
                     help="write into a folder that holds other files, beside them")
    gen.set_defaults(func=_cmd_generate)
    val = sub.add_parser("validate", help="check a spec and report problems",
                         description="Validate a robot spec; exit 2 with the field path "
                                     "and the reason if it is invalid.")
    val.add_argument("spec", help="robot spec YAML")
    val.set_defaults(func=_cmd_validate)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``modelgen`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (SpecError, OutputError) as exc:
        print(f"modelgen: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("modelgen: interrupted; nothing was written", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return quiet_broken_pipe()
    except (OSError, RuntimeError) as exc:
        print(f"modelgen: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
