"""How well identified base parameters predict the torques of other logs (validation
trajectories), prepared exactly as :func:`~forcectrl.identification.identify.identify`
prepares its own."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from forcectrl.identification.identify import _read_logs
from forcectrl.identification.logfile import Log
from forcectrl.identification.logprep import default_cutoff, prepare, shift
from forcectrl.identification.options import IdentifyOptions
from forcectrl.identification.sensor import Sensor
from forcectrl.identification.stacking import Stack, combine, stack
from forcectrl.model.loader import RobotModel

__all__ = ["validate", "validation", "validation_errors", "validation_stack"]


def validation_stack(model: RobotModel, logs: Log | str | Path | list,
                     options: IdentifyOptions | None = None, delay: float = 0.0) -> Stack:
    """The stack of validation logs, prepared as :func:`identify` does (``options.cutoff``:
    pass the identification's, so both sides see the same band; the torques paired with
    the states ``delay`` later), with a column of ones per joint after the base parameters,
    so that any sensor offsets are evaluated on it too (:func:`validation_errors`)."""
    opts = options or IdentifyOptions()
    evens = [shift(lg, delay) for lg in _read_logs(model, logs)[0]]
    cutoff = opts.cutoff if opts.cutoff is not None else default_cutoff(evens)[0]
    return combine([stack(model, prepare(lg, cutoff, opts.order, offsets=True))
                    for lg in evens])


def validation_errors(st: Stack, beta: np.ndarray, offsets: Sequence[float] | None = None
                      ) -> dict:
    """How well base parameters ``beta`` (and the sensor's ``offsets``, 0 if None) predict
    the torques of a :func:`validation_stack`: ``relative_error`` ``||tau - o - Y_b beta|| /
    ||tau - o||`` over every log and joint, and per joint ``rms`` (N m) and ``relative``
    (its RMS error over its RMS torque)."""
    n = st.R.shape[0]
    o = np.zeros(n) if offsets is None else np.asarray(offsets, dtype=float)
    rss = st.rss(np.concatenate([np.asarray(beta, dtype=float), o]))
    yy = st.rss(np.zeros(st.R.shape[-1] - 1 - n).tolist() + o.tolist())  # ||tau - o||^2
    return {"relative_error": float(math.sqrt(rss.sum() / yy.sum())),
            "rms": np.sqrt(rss / st.samples), "relative": np.sqrt(rss / np.maximum(yy, 1e-300))}


def validation(model: RobotModel, logs: Log | str | Path | list, beta: np.ndarray,
               options: IdentifyOptions | None = None, sensor: Sensor | None = None
               ) -> dict:
    """How well base parameters ``beta`` predict the torques of other logs (validation
    trajectories), prepared as :func:`identify` does, the sensor's calibration taken off
    (:func:`validation_stack`, :func:`validation_errors`)."""
    st = validation_stack(model, logs, options, sensor.delay if sensor is not None else 0.0)
    return validation_errors(st, beta, sensor.offsets if sensor is not None else None)


def validate(model: RobotModel, log: Log | str | Path | list, beta: np.ndarray,
             options: IdentifyOptions | None = None, sensor: Sensor | None = None) -> float:
    """The relative torque error ``||tau - Y_b beta|| / ||tau||`` of base parameters ``beta``
    on other logs (:func:`validation`)."""
    return validation(model, log, beta, options, sensor)["relative_error"]
