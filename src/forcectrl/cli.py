"""Command line of the runtime (``forcectrl``)."""

from __future__ import annotations

import argparse
import sys

from forcectrl.model import ModelError, load_model

__all__ = ["main"]


def _cmd_info(args: argparse.Namespace) -> int:
    m = load_model(args.robot)
    print(f"{m.name}: {m.n} joints, {m.backend} functions from {m.folder}")
    for name, info in m.manifest["functions"].items():
        print(f"  {name:<9} {info['op_count']:>6} ops  {info['doc']}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``forcectrl`` console script."""
    parser = argparse.ArgumentParser(prog="forcectrl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="load a generated model and list its functions")
    info.add_argument("robot", help="robot name (generated/<robot>) or folder")
    info.set_defaults(func=_cmd_info)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ModelError as exc:
        print(f"forcectrl: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
