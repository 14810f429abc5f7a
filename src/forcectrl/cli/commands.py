"""Command line of the runtime: ``forcectrl simulate|sweep|paper|analyze|export-c|info|cache``.

Exit status: 0 on success, 2 for a bad scenario, model folder or output location, 3 for a
run that stopped (singular Jacobian, divergence). Output locations are checked before the
work starts and written by the rules of :mod:`forcectrl.io.outputs`: nothing the tool did not
write is deleted, and a failed run leaves previous results intact.
"""

from __future__ import annotations

import sys

from forcectrl.cli.parser import build_parser
from forcectrl.cli.verbs import _one_line_warnings, write_result
from forcectrl.closedloop.scenario import (
    ScenarioError,
)
from forcectrl.identification.excitation import ExcitationError
from forcectrl.identification.identify import LogError
from forcectrl.io import interrupt
from forcectrl.io.errors import InputError, one_line, quiet_broken_pipe
from forcectrl.io.exprs import negative_angles
from forcectrl.io.outputs import OutputError
from forcectrl.model.loader import (
    ModelError,
)
from forcectrl.simulate import SimulationError
from forcectrl.sweeps import SweepError

__all__ = ["build_parser", "main", "one_line", "quiet_broken_pipe", "write_result"]


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``forcectrl`` console script."""
    args = build_parser().parse_args(negative_angles(sys.argv[1:] if argv is None else argv))
    try:
        with interrupt.watching(), _one_line_warnings():
            status = args.func(args)
            interrupt.check()  # a Ctrl-C some code swallowed is still the user's
            return status
    except (ScenarioError, ModelError, OutputError) as exc:
        print(f"forcectrl: error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"forcectrl: error: {exc}", file=sys.stderr)
        return 3
    except (SweepError, LogError, ExcitationError, InputError) as exc:
        print(f"forcectrl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("forcectrl: interrupted; outputs of this run were not written", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return quiet_broken_pipe()
    except (OSError, ValueError, TypeError, OverflowError, RecursionError, MemoryError) as exc:
        if interrupt.interrupted():  # an interrupt a library turned into an error
            print("forcectrl: interrupted; outputs of this run were not written",
                  file=sys.stderr)
            return 130
        # input the checks above did not name: still one line, exit 2, nothing written
        print(f"forcectrl: error: {one_line(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
