"""How far to trust an identification, and the public :func:`identify` that says so.

The policy the command line used to hold, in the API: an estimate is scored on validation
logs beside the nominal model (:func:`validations`), judged against its training residual,
the nominal model and the other methods (:func:`trust`), and with ``method="all"`` a method
is recommended (:func:`chosen`). :func:`identify` is
:func:`forcectrl.identification.identify.identify` with ``validate=`` logs: its result then
carries the validation, the verdict's warnings and the choice, exactly as
``forcectrl identify ... --validate`` reports them.

Examples
--------
>>> untried("lmi", "auto")
'a richer excitation'
>>> untried("ols", 0.0).split(", ")[1]
'--method lmi (physically consistent) or --delay auto (states and torques may be sampled apart)'
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from forcectrl.identification.identify import Identification, IdentifyOptions, Log
from forcectrl.identification.identify import identify as _identify
from forcectrl.identification.sensor import Sensor
from forcectrl.identification.validation import validation_errors, validation_stack
from forcectrl.io.progress import as_progress
from forcectrl.model.loader import RobotModel

__all__ = ["GENERALISE", "NEGLIGIBLE", "SPREAD", "chosen", "identify", "nominal_unit",
           "sensor_of", "trust", "untried", "validations"]

#: a validation error this many times the training residual is worth a warning
GENERALISE = 1.5
#: a validation error below this (relative) is no sign of overfitting whatever the ratio
#: (a noise-free simulated log: 1.7e-5 against 9.8e-6 was called a poor generalisation)
NEGLIGIBLE = 1e-3
#: methods whose validation errors differ by this factor are not equally good
SPREAD = 1.1


def nominal_unit(torque_scale: float) -> float:
    """The power of ten nearest the torque scale: the log's torque unit against the prior's
    (1 for N m, 100 for N cm), by which the nominal model is scored, and nothing of the
    scale's fit (0.95 is the nominal model's error, not a unit)."""
    return 10.0 ** round(math.log10(torque_scale)) if torque_scale > 0 else 1.0


def sensor_of(res: Identification, est: dict) -> Sensor:
    """The calibration an estimate found (its own offsets, the run's delay)."""
    if res.offsets is None:
        return res.sensor
    return Sensor(res.sensor.joints, tuple(float(x) for x in est["offsets"]), res.sensor.delay)


def validations(model: RobotModel, res: Identification, logs: list, opts: IdentifyOptions,
                names: list[str], given: Sensor | None = None) -> dict:
    """The validation block of the report: each method's error (and the nominal model's)
    on the validation logs, per joint for the result's, with the same cutoff and delay:
    the logs are read, prepared and stacked once for all of them. The nominal model is
    scored once, on its own: its parameters in the log's unit (:func:`nominal_unit`) with
    the offsets of the sensor file given (``given``; none without one), never an
    identified calibration."""
    st = validation_stack(model, logs, dataclasses.replace(opts, cutoff=res.cutoff), res.delay)
    nominal = np.asarray(nominal_unit(res.torque_scale) * model.base_parameters.values)
    got = validation_errors(st, res.beta, res.sensor.offsets)
    out = {"logs": names, "relative_error": got["relative_error"],
           "nominal_relative_error": validation_errors(
               st, nominal, given.offsets if given is not None else None)["relative_error"],
           "per_joint": {j: {"rms": float(r), "relative": float(e)} for j, r, e in
                         zip(model.joint_names, got["rms"], got["relative"], strict=True)}}
    if len(res.estimates) > 1:
        out["methods"] = {k: validation_errors(st, v["beta"], sensor_of(res, v).offsets)[
            "relative_error"] for k, v in res.estimates.items()}
    return out


def untried(method: str, delay: float | str) -> str:
    """What the user could still try against a fit that does not generalise: a richer
    excitation always, and of ``--method lmi`` and ``--delay auto`` what was not tried."""
    out = ["a richer excitation"]
    if method in ("ols", "wls"):
        out.append("--method lmi (physically consistent)")
    if delay != "auto":
        out.append("--delay auto (states and torques may be sampled apart)")
    return ", ".join(out[:-1]) + (" or " if len(out) > 1 else "") + out[-1]


def trust(res: Identification, v: dict | None, method: str | None = None,
          delay: float | str = 0.0) -> list[str]:
    """How far to trust the estimate: the validation error against the training residual
    and against the nominal model's, and the methods' spread on validation; the advice
    names only what was not tried (``method`` as asked, ``all`` or one; ``delay`` the
    option given)."""
    if v is None:
        return ["no --validate log: the residual on the training log says how well the "
                "model fits, not how well it predicts; pass a second log (other phases or "
                "another trajectory) to judge it"]
    out = []
    if v["relative_error"] > max(GENERALISE * res.relative_error, NEGLIGIBLE):
        out.append(f"the validation error {v['relative_error']:.4g} is "
                   f"{v['relative_error'] / res.relative_error:.3g} times the training "
                   f"residual {res.relative_error:.4g}: the estimate fits the training log's "
                   f"trajectory better than it predicts others (try "
                   f"{untried(method or res.method, delay)})")
    if v["relative_error"] >= v["nominal_relative_error"]:
        out.append(f"the identified model predicts the validation log no better than the "
                   f"nominal one ({v['relative_error']:.4g} against "
                   f"{v['nominal_relative_error']:.4g}): keep the nominal model")
    methods = v.get("methods") or {}
    if len(methods) > 1:
        best, worst = min(methods.values()), max(methods.values())
        if worst > SPREAD * best:
            pick = min(methods, key=methods.get)
            out.append("the methods differ on validation beyond their noise ("
                       + ", ".join(f"{k} {e:.4g}" for k, e in methods.items())
                       + f"): {pick} predicts best")
    return out


def chosen(v: dict | None) -> dict:
    """Which method ``method="all"`` recommends, and why."""
    if v is None or not v.get("methods"):
        return {"method": "lmi", "why": "no --validate log to compare the methods by: the "
                                        "physically consistent estimate (ols and wls need "
                                        "not be realisable), which the spec holds"}
    errs = v["methods"]
    pick = min(errs, key=errs.get)
    listed = ", ".join(f"{k} {e:.4g}" for k, e in errs.items())
    return {"method": pick,
            "why": f"the least validation error ({listed}); the spec holds the lmi estimate, "
                   f"the only one that is a body"}


def identify(model: RobotModel, log: Log | str | Path | list, method: str = "lmi",
             options: IdentifyOptions | None = None, check_realisable: bool = True,
             progress: bool | Callable | None = None,
             sensor: Sensor | None = None,
             validate: Log | str | Path | list | None = None) -> Identification:
    """Identify ``model``'s parameters (:func:`forcectrl.identification.identify.identify`,
    whose parameters these are) and, with ``validate`` logs, judge the estimate as
    ``forcectrl identify --validate`` does.

    Parameters
    ----------
    validate : Log or path, or a list of them, optional
        Logs of other motions. The result's ``validation`` then holds each method's and
        the nominal model's error on them (:func:`validations`), its ``warnings`` the
        verdict (:func:`trust`), and with ``method="all"`` its ``chosen`` the method
        recommended and why (:func:`chosen`).

    Returns
    -------
    Identification
        Without ``validate``, exactly the lower-level function's result.
    """
    opts = options or IdentifyOptions()
    tell = None if progress is None else as_progress(progress, "identify", "sample")
    res = _identify(model, log, method, opts, check_realisable, tell, sensor)
    if validate is None:
        return res
    logs = list(validate) if isinstance(validate, list | tuple) else [validate]
    names = [getattr(x, "source", None) or str(x) for x in logs]
    v = validations(model, res, logs, opts, names, sensor)
    res.warnings.extend(trust(res, v, method, opts.delay))
    res.data["validation"] = v
    return dataclasses.replace(res, validation=v,
                               chosen=chosen(v) if method == "all" else None)
