"""Progress, one protocol across the API: ``progress(done, total, message="")``.

Every long call of the package (:func:`forcectrl.simulate`, :func:`forcectrl.sweep`,
:func:`forcectrl.identify`, :func:`forcectrl.excite`, :func:`forcectrl.export_c`) takes
``progress=``: None or False for nothing, True for a bar on stderr, or a callable of
:class:`Progress`, which receives the work done of the total (samples, runs, iterations or
stages) and, where there is one, a line saying what is being done. :func:`as_progress`
turns any of them into a :class:`Progress`; a callable of one string (the older form of
``excite`` and ``export_c``) still works, with a DeprecationWarning.

Examples
--------
>>> seen = []
>>> tell = as_progress(lambda done, total, message="": seen.append((done, total, message)))
>>> tell(1, 4, "building"); tell(2, 4)
>>> seen
[(1, 4, 'building'), (2, 4, '')]
"""

from __future__ import annotations

import inspect
import sys
import time
import warnings
from collections.abc import Callable
from typing import Any, Protocol

from forcectrl.io.errors import REMOVED_IN

__all__ = ["Progress", "ProgressBar", "as_progress"]



class Progress(Protocol):
    """What a ``progress=`` callable is called with."""

    def __call__(self, done: int, total: int, message: str = "") -> None:
        """``done`` of ``total`` units of work; ``message`` says what is being done."""


def _accepts(fn: Callable, *args: Any) -> bool:
    try:
        inspect.signature(fn).bind(*args)
    except TypeError:
        return False
    except ValueError:  # no signature (a builtin): assume the protocol
        return len(args) == 3
    return True


def as_progress(progress: bool | Callable | None, desc: str = "", unit: str = "it"
                ) -> Progress:
    """The :class:`Progress` of a ``progress=`` argument (see the module docstring).

    Raises
    ------
    TypeError
        For anything but None, a bool or a callable.
    """
    if progress is None or progress is False:
        return lambda done, total, message="": None
    if progress is True:
        return _Bar(desc, unit)
    if not callable(progress):
        raise TypeError(f"progress must be None, a bool or a callable (done, total, message), "
                        f"got {type(progress).__name__}")
    if _accepts(progress, 0, 0, ""):
        return progress
    if _accepts(progress, 0, 0):
        return lambda done, total, message="": progress(done, total)
    if _accepts(progress, ""):
        warnings.warn(f"a progress callable of one string is deprecated: take (done, total, "
                      f"message=''); the one-string form will be removed in forcectrl "
                      f"{REMOVED_IN}", DeprecationWarning, stacklevel=3)
        return lambda done, total, message="": progress(message) if message else None
    raise TypeError("progress must take (done, total, message='')")


class _Bar:
    """``progress=True``: a tqdm bar on stderr, its postfix the latest message."""

    def __init__(self, desc: str, unit: str) -> None:
        self.desc, self.unit, self.bar = desc, unit, None

    def __call__(self, done: int, total: int, message: str = "") -> None:
        if self.bar is None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total or None, unit=self.unit, desc=self.desc,
                            file=sys.stderr)
        self.bar.update(done - self.bar.n)
        if message:
            self.bar.set_postfix_str(message, refresh=False)
        if total and done >= total:
            self.bar.close()


class ProgressBar:
    """A tqdm bar, shown once the work is expected to take more than ``after`` seconds;
    call it as ``bar(done, total)`` and ``bar.close()`` at the end.

    Parameters
    ----------
    quiet : bool
        Never show it.
    desc, unit : str
        The bar's label and the unit of ``done``.
    after : float
        Seconds of expected remaining work above which the bar appears.
    """

    def __init__(self, quiet: bool, desc: str = "simulate", unit: str = "sample",
                 after: float = 2.0) -> None:
        self.quiet, self.bar, self.t0 = quiet, None, time.perf_counter()
        self.desc, self.unit, self.after = desc, unit, after

    def __call__(self, done: int, total: int, message: str = "") -> None:
        """Record ``done`` of ``total`` (a :class:`Progress`)."""
        if self.quiet or done <= 0:
            return
        if self.bar is None:
            spent = time.perf_counter() - self.t0
            if spent / done * (total - done) <= self.after:
                return
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, initial=done, unit=self.unit, unit_scale=True,
                            desc=self.desc, file=sys.stderr)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        """Close the bar (if it was shown)."""
        if self.bar is not None:
            self.bar.close()
