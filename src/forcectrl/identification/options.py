"""The settings of an identification (:class:`IdentifyOptions`) and the estimators it can
choose between (:data:`METHODS`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from forcectrl.identification.logfile import LogError
from forcectrl.identification.sensor import MAX_DELAY

__all__ = ["METHODS", "IdentifyOptions"]

METHODS = ("lmi", "ols", "wls")


@dataclass(frozen=True)
class IdentifyOptions:
    """Settings of :func:`identify`."""

    method: str = "lmi"
    """``lmi`` (physically consistent standard parameters), ``ols`` or ``wls``."""
    cutoff: float | None = None
    """Low-pass cutoff (Hz) of q and tau; default :data:`BAND_MARGIN` times the band of the
    excitation (:func:`forcectrl.identification.logprep.bandwidth`), within 1 Hz ... min(20 Hz, 0.2
    x the
    sample rate)."""
    order: int = 4
    """Butterworth filter order."""
    margin: float = 1e-6
    """Smallest pseudo-inertia eigenvalue of an LMI estimate (kg m^2, in the prior's units)."""
    regularization: float = 1e-5
    """Weight of the pull towards the prior, relative to the data term's scale."""
    max_condition: float = 1e4
    """Refuse an excitation whose stacked base regressor, its columns scaled to unit norm
    (:func:`forcectrl.identification.observability.scaled_condition`), is worse conditioned."""
    offsets: bool = True
    """Estimate a constant torque offset per joint with the parameters (a sensor's
    calibration, :mod:`forcectrl.identification.sensor`)."""
    delay: float | str = 0.0
    """How far the states lag the torques (s), or ``auto``: the delay that minimises the
    OLS residual over -``max_delay`` ... ``max_delay`` (:func:`delay_scan`)."""
    max_delay: float = 0.02
    """The range of the ``auto`` delay's scan (s)."""

    def check(self) -> None:
        """Raise LogError naming a setting out of its range."""
        if self.method not in METHODS:
            raise LogError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        for name, lo, hi in (("margin", 0.0, 1.0), ("regularization", 0.0, 1e6),
                             ("max_condition", 1.0, 1e12)):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise LogError(f"{name} must be {lo:g} ... {hi:g}, got {v!r}")
        if self.cutoff is not None and not (isinstance(self.cutoff, int | float)
                                            and math.isfinite(self.cutoff) and self.cutoff > 0):
            raise LogError(f"cutoff must be a positive frequency (Hz), got {self.cutoff!r}")
        if isinstance(self.order, bool) or not (isinstance(self.order, int)
                                                and 1 <= self.order <= 10):
            raise LogError(f"order must be 1 ... 10, got {self.order!r}")
        if not isinstance(self.offsets, bool):
            raise LogError(f"offsets must be true or false, got {self.offsets!r}")
        d = self.delay
        if not (d == "auto" or (isinstance(d, int | float) and not isinstance(d, bool)
                                and math.isfinite(d) and abs(d) <= MAX_DELAY)):
            raise LogError(f"delay must be auto or seconds, |delay| <= {MAX_DELAY:g}, got "
                           f"{d!r}")
        if not (isinstance(self.max_delay, int | float) and 0 < self.max_delay <= MAX_DELAY):
            raise LogError(f"max_delay must be 0 ... {MAX_DELAY:g} s, got {self.max_delay!r}")
