"""The command line's shared vocabulary: the flags every verb spells the same way, and one
set of number types.

- the scenario argument (a file or a shipped name) and ``--set KEY=VALUE`` on every verb
  that runs or reads a scenario (:func:`add_scenario`);
- ``--out``, ``--force`` with one help text, ``--quiet`` (:func:`add_output`);
- a figure: ``--figure FILE`` where the verb's output is one figure, ``--no-figure`` where
  a verb draws one beside other outputs (:func:`add_figure`);
- numbers: :func:`count` (whole numbers in a range), :func:`bounded` (finite, positive, at
  most a bound, with a unit); :data:`whole`, :data:`positive`, :data:`seconds`, :data:`hz`.

A renamed flag keeps its old spelling as an alias that warns and names the version that
removes it (:class:`RenamedFlag`).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

from forcectrl.io.errors import REMOVED_IN

__all__ = ["FORCE_HELP", "RenamedFlag", "add_figure", "add_output", "add_scenario",
           "bounded", "count", "hz", "positive", "seconds", "whole"]


FORCE_HELP = ("write into an existing output that holds files forcectrl did not write, beside "
              "them (nothing is deleted; a file forcectrl did not write is replaced only "
              "with this flag)")


def count(lo: int = 1, hi: int = 2**63 - 1) -> Callable[[str], int]:
    """An argparse type: a whole number in ``[lo, hi]``.

    Examples
    --------
    >>> count(1, 5)("3")
    3
    """
    def parse(text: str) -> int:
        try:
            x = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not lo <= x <= hi:
            raise argparse.ArgumentTypeError(
                f"must be >= {lo}, got {text!r}" if hi == 2**63 - 1
                else f"must be {lo} ... {hi}, got {x}")
        return x
    return parse


def bounded(hi: float = math.inf, unit: str = "") -> Callable[[str], float]:
    """An argparse type: a finite number in ``(0, hi]``, named with its unit.

    Examples
    --------
    >>> bounded(10, "s")("2.5")
    2.5
    """
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (math.isfinite(x) and 0 < x <= hi):
            raise argparse.ArgumentTypeError(
                f"must be a finite number > 0, got {text!r}" if hi == math.inf
                else f"must be in (0, {hi:g}] {unit}, got {text}")
        return x
    return parse


#: a whole number >= 1
whole = count()
#: a finite number > 0
positive = bounded()
#: seconds, (0, 3600]
seconds = bounded(3600, "s")
#: a rate, (0, 1e6] Hz
hz = bounded(1e6, "Hz")


class RenamedFlag(argparse.Action):
    """An old spelling of a flag: stores into the new flag's destination and warns, naming
    the new spelling and the version that removes the old one
    (:data:`forcectrl.io.errors.REMOVED_IN`)."""

    def __init__(self, option_strings: Sequence[str], dest: str, new: str = "",
                 **kw: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        print(f"forcectrl: warning: {option_string} is now {self.new}; {option_string} will be "
              f"removed in forcectrl {REMOVED_IN}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_scenario(p: argparse.ArgumentParser, what: str = "override a scenario field",
                 positional: bool = True) -> None:
    """The scenario argument (a YAML file or a shipped scenario's name) and ``--set``."""
    if positional:
        p.add_argument("scenario", help="scenario YAML, or a shipped scenario name")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help=f"{what} (short name or dotted YAML path; the value is YAML, "
                        f"validated as in the file); repeatable")


def add_output(p: argparse.ArgumentParser, default: str | None, what: str = "output folder",
               quiet: str | None = None, required: bool = False) -> None:
    """``--out`` (``default`` says where it goes without it), ``--force`` and, with a
    ``quiet`` text, ``--quiet``."""
    p.add_argument("--out", required=required,
                   help=what if default is None else f"{what} (default {default})")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    if quiet is not None:
        p.add_argument("--quiet", action="store_true", help=quiet)


def add_figure(p: argparse.ArgumentParser, default: str | None = None,
               file: bool = False) -> None:
    """A verb's figure: ``--figure FILE`` where it is written (``file``; ``default`` says
    where without it) and ``--no-figure``."""
    if file:
        p.add_argument("--figure", metavar="FILE",
                       help="the figure's PNG file" + (f" (default {default})" if default
                                                       else ""))
    p.add_argument("--no-figure", action="store_true", help="do not draw the figure")
