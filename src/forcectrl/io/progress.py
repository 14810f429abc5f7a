"""A progress bar for the command line that shows itself only when the work is long."""

from __future__ import annotations

import sys
import time

__all__ = ["ProgressBar"]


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

    def __call__(self, done: int, total: int) -> None:
        """Record ``done`` of ``total``."""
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
