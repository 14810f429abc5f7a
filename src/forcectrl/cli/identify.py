"""The ``excite`` and ``identify`` verbs of the ``forcectrl`` command line."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

from forcectrl.cli.options import FORCE_HELP, count, hz, seconds
from forcectrl.identification.excitation import (
    ExcitationOptions,
    excite,
    plot_excitation,
    simulate_log,
    write_csv,
)
from forcectrl.identification.identified import identified_files, plot_torques, report, write_report
from forcectrl.identification.identify import (
    METHODS,
    IdentifyOptions,
    LogError,
    identify,
    read_log,
)
from forcectrl.identification.logfile import Log, joint_side, motor_side
from forcectrl.identification.sensor import MAX_DELAY, read_sensor, sensor_yaml
from forcectrl.identification.trust import chosen, sensor_of, trust, validations
from forcectrl.io.exprs import angle_arg
from forcectrl.io.outputs import plan_output, write_folder
from forcectrl.io.progress import ProgressBar
from forcectrl.model.loader import ModelError, load_model
from forcectrl.model.parameters import required_transmission

__all__ = ["add_parsers"]



def _cmd_excite(args: argparse.Namespace) -> int:
    m = load_model(args.robot)
    plant = None
    if args.simulate:
        plant = load_model(args.simulate)
        if plant.n != m.n:
            raise ModelError(f"--simulate {args.simulate}: {plant.n} joints, {m.name} has {m.n}")
    if not (math.isfinite(args.noise) and 0 <= args.noise <= 1):
        raise LogError(f"--noise must be 0 ... 1 (a fraction of each joint's RMS torque), got "
                       f"{args.noise}")
    opts = ExcitationOptions(harmonics=args.harmonics, period=args.period,
                             duration=args.duration, rate=args.rate,
                             position_range=args.position_range,
                             velocity_limit=args.velocity_limit,
                             acceleration_limit=args.acceleration_limit,
                             max_iterations=args.iterations, seed=args.seed)
    opts.check(m.n)
    names = ["excitation.csv", "report.json", "excitation.png"] + (["log.csv"] if plant else [])
    plan = plan_output(args.out or f"out/{m.name}-excitation", force=args.force, expect=names,
                       inputs=[m.folder, plant.folder if plant is not None else None])
    ex = excite(m, opts, progress=None if args.quiet else
                lambda _done, _total, s="": print(f"  .. {s}", flush=True) if s else None)
    n = m.n
    cols = [f"q{i + 1}" for i in range(n)]
    header = ["t", *cols, *(f"qd{i + 1}" for i in range(n)), *(f"qdd{i + 1}" for i in range(n))]
    rep = ex.report()
    rep["robot"] = m.name

    R = _motor_matrix(m, args.side)
    if R is not None:
        rep["side"], rep["transmission"] = "motor", R.tolist()

    def fill(tmp: Path) -> None:
        tau = (simulate_log(plant, ex, args.noise, args.seed)[1] if plant is not None
               else np.zeros_like(ex.q))
        out = Log(ex.t, ex.q, tau, ex.qd, ex.qdd, "excitation")
        out = out if R is None else motor_side(out, R)  # q_m = R q, tau_m = R^-T tau
        write_csv(tmp / "excitation.csv", header, [out.t, out.q, out.qd, out.qdd])
        if plant is not None:
            write_csv(tmp / "log.csv", ["t", *cols, *(f"tau{i + 1}" for i in range(n))],
                      [out.t, out.q, out.tau])
            rep["log"] = {"plant": plant.name, "noise": args.noise, "seed": args.seed}
        (tmp / "report.json").write_text(json.dumps(rep, indent=2) + "\n")
        plot_excitation(ex, tmp / "excitation.png", m.joint_names)

    write_folder(plan, fill)
    what = "optimised" if opts.max_iterations else "kept: --iterations 0"
    print(f"{m.name}: cond(W_b) {ex.condition_before:.4g} (random start) -> "
          f"{ex.condition_after:.4g} ({what}; columns scaled), {ex.t.size} samples")
    print(f"wrote {plan.path}: {', '.join(names)}")
    return 0


def _methods_block(m, res, v: dict | None) -> dict:
    """``--method all``: every method's estimate (base parameters with their standard
    deviations, sensor offsets) and validation error, in report.json."""
    out = {}
    for k, est in res.estimates.items():
        out[k] = {"base_parameters": {nm: {"estimate": float(b), "std": float(sd)}
                                      for nm, b, sd in zip(m.base_parameters.names,
                                                           est["beta"], est["std"],
                                                           strict=True)},
                  "offsets": (None if est.get("offsets") is None or not len(est["offsets"]) else
                              dict(zip(m.joint_names, np.asarray(est["offsets"]).tolist(),
                                       strict=True))),
                  "validation_relative_error": (v or {}).get("methods", {}).get(k)}
    return out


def _sensor_conflicts(args: argparse.Namespace) -> None:
    """--sensor gives the delay and the offsets: --delay and --offsets/--no-offsets beside it
    contradict it (it used to win silently)."""
    given = [flag for flag, v in (("--delay", args.delay), ("--offsets/--no-offsets",
                                                            args.offsets)) if v is not None]
    if args.sensor and given:
        raise LogError(f"--sensor {args.sensor}: the sensor file gives the delay and the "
                       f"offsets, and {' and '.join(given)} contradict"
                       f"{'s' if len(given) == 1 else ''} it: give one or the other")


def _cmd_identify(args: argparse.Namespace) -> int:
    _sensor_conflicts(args)
    m = load_model(args.robot)
    method = args.method
    delay = 0.0 if args.delay is None else args.delay
    opts = IdentifyOptions(method=method if method != "all" else "lmi", cutoff=args.cutoff,
                           margin=args.margin, offsets=args.offsets is not False, delay=delay)
    opts.check()
    sensor = read_sensor(args.sensor, m.joint_names, m.name) if args.sensor else None
    logs = [_side(m, read_log(p, m.n, args.rate), args.side) for p in args.log]
    val = [_side(m, read_log(p, m.n, args.rate), args.side) for p in args.validate or []]
    names = ["identified.yaml", "report.json", "report.md", "torques.png"]
    if m.manifest.get("urdf") is not None or m.manifest["spec"]["copy"].endswith(".urdf"):
        names.append("identified.urdf")
    if sensor is None:
        names.append("sensor.yaml")
    plan = plan_output(args.out or f"out/{m.name}-identified", force=args.force, expect=names,
                       inputs=[m.folder, *args.log, *(args.validate or []), args.sensor])
    bar = ProgressBar(args.quiet, "identify")
    try:
        # ols and wls estimate beta only: the spec takes the LMI's theta, on the same stack
        res = identify(m, logs, method="all" if method != "lmi" else "lmi", options=opts,
                       progress=bar, sensor=sensor)
    finally:
        bar.close()
    theta = res.theta
    if method in ("ols", "wls"):
        est = res.estimates[method]
        res = dataclasses.replace(res, method=method, beta=est["beta"], std=est["std"],
                                  theta=None, offsets=est["offsets"] if res.offsets is not None
                                  else None, offsets_std=est["offsets_std"]
                                  if res.offsets is not None else None,
                                  sensor=sensor_of(res, est))
    elif method == "lmi":
        res = dataclasses.replace(res, estimates={})
    v = validations(m, res, val, opts, list(args.validate), sensor) if val else None
    res.warnings.extend(trust(res, v, method, delay))
    for w in res.warnings:
        print(f"forcectrl: warning: {w}", file=sys.stderr)
    if v is not None:
        res.data["validation"] = v
    files = identified_files(m, np.asarray(theta), ", ".join(args.log), method)
    rep = report(m, res, list(args.log))
    if sensor is not None:  # what was taken off the torques, and from where
        rep["sensor"]["given"] = {"file": args.sensor, "delay": sensor.delay,
                                  "offsets": dict(zip(sensor.joints, sensor.offsets,
                                                      strict=True))}
    if method == "all":
        rep["methods"] = _methods_block(m, res, v)
        rep["chosen"] = chosen(v)
        if v is not None:
            rep["recommended"] = rep["chosen"]["method"]
    if res.theta is None or method == "all":
        rep["identified_spec"] = ("the spec holds the physically consistent (lmi) estimate: an "
                                  "ols or wls estimate of the base parameters is no spec")

    def fill(tmp: Path) -> None:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        if sensor is None:
            (tmp / "sensor.yaml").write_text(sensor_yaml(res.sensor, m.name))
        write_report(rep, tmp)
        plot_torques(m, res, tmp / "torques.png")

    write_folder(plan, fill)
    print(f"{m.name}: {res.method if method != 'all' else 'ols, wls, lmi'} on {res.samples} "
          f"samples, cond {res.condition:.4g} (columns scaled), relative torque residual "
          f"{res.relative_error:.4g}, OLS realisable: {res.ols_realisable}")
    if res.offsets is not None or res.delay:
        print(f"  sensor: delay {res.delay:g} s" + (
            ", offsets " + " ".join(f"{o:.4g}" for o in res.offsets)
            if res.offsets is not None else ""))
    if v is not None:
        print(f"  validation on {', '.join(args.validate)}: relative torque error "
              f"{v['relative_error']:.4g} (nominal model {v['nominal_relative_error']:.4g})")
        if "methods" in v:
            print("  by method: " + ", ".join(f"{k} {e:.4g}" for k, e in v["methods"].items())
                  + (f"; recommended: {rep['recommended']}" if "recommended" in rep else ""))
    print(f"wrote {plan.path}: {', '.join(sorted(set(files) | set(names)))}")
    return 0


def _motor_matrix(m, side: str, source: str = "--side motor") -> np.ndarray | None:
    """The model's motor-from-joint matrix R for ``side`` ``motor`` (None for ``joint``)."""
    return None if side == "joint" else required_transmission(m.manifest, "--side motor",
                                                                 source)


def _side(m, log, side: str):
    """A log on the joint side: as read, or, from the motor side (``--side motor``),
    through the model's transmission (:func:`forcectrl.identification.logfile.joint_side`)."""
    R = _motor_matrix(m, side, log.source)
    return log if R is None else joint_side(log, R)


def _delay_arg(text: str) -> float | str:
    if text == "auto":
        return "auto"
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"auto or seconds, got {text!r}") from None
    if not (math.isfinite(x) and abs(x) <= MAX_DELAY):
        raise argparse.ArgumentTypeError(f"|delay| must be at most {MAX_DELAY:g} s, got {text}")
    return x


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``excite`` and ``identify`` to the ``forcectrl`` subcommands."""
    exc = sub.add_parser(
        "excite", help="an optimised Fourier excitation trajectory for identification",
        description="A finite Fourier series per joint (Swevers et al. 1997), q, qd, qdd "
                    "analytic, optimised for the condition number of the stacked base "
                    "regressor within the joint position limits (URDF limits, else +-1.5 rad, "
                    "+-0.1 m), |qd| <= 1.5 rad/s (or the URDF velocity limit) and |qdd| <= "
                    "5 rad/s^2: excitation.csv, report.json, excitation.png; with --simulate, "
                    "log.csv, the torques of another model along it with noise.")
    exc.add_argument("robot", help="robot name (generated/<robot>) or folder")
    exc.add_argument("--harmonics", type=count(1, 50), default=5, help="harmonics (5)")
    exc.add_argument("--period", type=seconds, default=10.0, help="period, s (10)")
    exc.add_argument("--duration", type=seconds, help="length written, s (one period)")
    exc.add_argument("--rate", type=hz, default=1000.0, help="sample rate, Hz (1000)")
    exc.add_argument("--position-range", type=angle_arg, default=1.5, metavar="RAD",
                     help="half-range around 0 of a joint without URDF limits, rad (1.5; a "
                          "prismatic joint gets 0.1 m)")
    exc.add_argument("--velocity-limit", type=float, default=1.5, metavar="RAD_S",
                     help="largest |qd|, rad/s (1.5; below a URDF's velocity limit)")
    exc.add_argument("--acceleration-limit", type=float, default=5.0, metavar="RAD_S2",
                     help="largest |qdd|, rad/s^2 (5)")
    exc.add_argument("--iterations", type=count(0, 10000), default=60,
                     help="optimiser iterations (60; 0 keeps the random start)")
    exc.add_argument("--seed", type=count(0, 2**32 - 1), default=0,
                     help="seed of the start coefficients and of the noise (0)")
    exc.add_argument("--simulate", metavar="PLANT_ROBOT",
                     help="also write log.csv: the torques (rnea + friction) of this generated "
                          "model, the 'true' arm, along the trajectory")
    exc.add_argument("--noise", type=float, default=0.01,
                     help="noise on the simulated torques, fraction of each joint's RMS (0.01)")
    exc.add_argument("--side", choices=("joint", "motor"), default="joint",
                     help="the side the files are written on (default joint): motor angles "
                          "q_m = R q (and their rates) and, with --simulate, motor torques "
                          "tau_m = R^-T tau, through the model's transmission")
    exc.add_argument("--out", help="output folder (default out/<robot>-excitation)")
    exc.add_argument("--force", action="store_true", help=FORCE_HELP)
    exc.add_argument("--quiet", action="store_true", help="no progress lines")
    exc.set_defaults(func=_cmd_excite)
    _add_identify(sub)


def _add_identify(sub: argparse._SubParsersAction) -> None:
    """The ``identify`` verb's arguments."""
    idf = sub.add_parser(
        "identify", help="identify a model's dynamic parameters from a torque log",
        description="Base parameters by OLS or WLS, or physically consistent standard "
                    "parameters by an LMI (every link's pseudo-inertia >= --margin, rotor "
                    "inertia and friction >= 0, regularised towards ROBOT's own values) with "
                    "cvxpy + Clarabel. Writes identified.yaml (a spec modelgen regenerates; "
                    "for a URDF robot with identified.urdf), report.json, report.md and "
                    "torques.png.")
    idf.add_argument("robot", help="the generated model the log belongs to (its parameters "
                                   "are the prior)")
    idf.add_argument("log", nargs="+",
                     help="CSV (t, q1..qn, tau1..taun[, qd*, qdd*]) or NPZ (t, q, tau[, qd, "
                          "qdd]), as recorded (uneven steps and repeated samples are evened "
                          "out); several logs are prepared one by one and stacked")
    idf.add_argument("--method", choices=(*METHODS, "all"), default="lmi",
                     help="lmi (default), ols, wls, or all: the three on one stack, compared "
                          "on --validate")
    idf.add_argument("--cutoff", type=hz, help="low-pass cutoff of q and tau, Hz (default "
                                                "10 x the excitation's band, 1 ... "
                                                "min(20, rate / 5))")
    idf.add_argument("--offsets", action=argparse.BooleanOptionalAction, default=None,
                     help="estimate a constant torque offset per joint (default: on; not "
                          "with --sensor)")
    idf.add_argument("--delay", type=_delay_arg, default=None, metavar="auto|SECONDS",
                     help="the states' lag behind the torques, s, or auto: scanned over "
                          "+-20 ms for the least residual (default 0; not with --sensor)")
    idf.add_argument("--sensor", metavar="SENSOR_YAML",
                     help="a known calibration (sensor.yaml of an earlier identify): its "
                          "offsets and delay are applied, none estimated")
    idf.add_argument("--margin", type=float, default=1e-6,
                     help="smallest pseudo-inertia eigenvalue, kg m^2 (1e-6)")
    idf.add_argument("--validate", metavar="LOG2", nargs="+",
                     help="other logs: the report gives the identified and the nominal "
                          "model's torque error on them")
    idf.add_argument("--side", choices=("joint", "motor"), default="joint",
                     help="the logs' side (default joint): motor angles and torques (a "
                          "drive's) are taken to the joints through the model's "
                          "transmission, q = R^-1 q_m, tau = R^T tau_m")
    idf.add_argument("--rate", type=hz, metavar="HZ",
                     help="the sample rate of logs without a time column (a drive's "
                          "recorder): sample k at t = k / HZ")
    idf.add_argument("--out", help="output folder (default out/<robot>-identified)")
    idf.add_argument("--force", action="store_true", help=FORCE_HELP)
    idf.add_argument("--quiet", action="store_true", help="no progress bar")
    idf.set_defaults(func=_cmd_identify)
