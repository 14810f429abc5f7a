"""One root for what the package raises and warns on purpose.

Every error the tools raise on bad input (a malformed spec, scenario, log or sensor file,
an output folder that cannot be used, a model folder that is damaged or stale, a
simulation that diverges) derives from :class:`InputError`, itself a
:class:`ForcectrlError`; each room keeps its own family below it
(``ScenarioError``, ``LogError``, ``SpecError``, ...), and each keeps the built-in base it
always had (``ValueError``, ``RuntimeError`` or ``OSError``), so that an ``except`` written
for that still holds. The failures of the machine rather than of the input (no C compiler,
an unwritable cache) are :class:`ForcectrlError` too. Every warning is a
:class:`ForcectrlWarning`. The command lines print any of them as one line
(:func:`one_line`).

As python-control's ``exception.py``, the classes live in one module of the ground floor;
the rooms import them from here.

Examples
--------
>>> from forcectrl.io.errors import InputError, one_line
>>> from forcectrl.closedloop.scenario import ScenarioError
>>> err = ScenarioError("sc.yaml", "environment.stiffness", "must be > 0, got -1")
>>> isinstance(err, InputError), isinstance(err, ValueError)
(True, True)
>>> one_line(err)
'sc.yaml: environment.stiffness: must be > 0, got -1'
"""

from __future__ import annotations

import os
import sys

__all__ = ["REMOVED_IN", "ForcectrlError", "ForcectrlWarning", "InputError", "one_line",
           "quiet_broken_pipe"]

#: the release that removes what is deprecated now: the flat layout's module paths, renamed
#: flags and keywords, one-string progress callables (each warning names it)
REMOVED_IN = "0.2.0"


class ForcectrlError(Exception):
    """The root of every error the package raises on purpose."""


class InputError(ForcectrlError, ValueError):
    """Bad input: the message names the file, field or time and the reason. Its subclasses
    are the rooms' families (``ScenarioError``, ``LogError``, ``SpecError``, ...)."""


class ForcectrlWarning(UserWarning):
    """The root of every warning the package issues."""


def one_line(exc: BaseException) -> str:
    """An exception as one line of at most 500 characters: an :class:`InputError` as its
    message (it names the file and field), anything else with its type in front
    (``OSError: [Errno 36] ...``)."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    if not isinstance(exc, InputError):
        text = f"{type(exc).__name__}: {text}"
    return text if len(text) <= 500 else text[:500] + "..."


def quiet_broken_pipe() -> int:
    """Exit status 141 (128 + SIGPIPE) after the reader of stdout went away (``| head``),
    with stdout pointed at /dev/null so that the interpreter's final flush stays silent."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    return 141
