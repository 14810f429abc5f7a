"""The ``excite`` and ``identify`` verbs of the ``forcectrl`` command line."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from forcectrl.excitation import (
    ExcitationOptions,
    excite,
    plot_excitation,
    simulate_log,
    write_csv,
)
from forcectrl.identified import identified_files, plot_torques, report, write_report
from forcectrl.identify import METHODS, IdentifyOptions, LogError, identify, read_log, validate
from forcectrl.model import ModelError, load_model
from forcectrl.outputs import plan_output, write_folder
from forcectrl.progress import ProgressBar

__all__ = ["add_parsers"]

_FORCE = ("write into an existing --out that holds files forcectrl did not write, beside "
          "them (never over them)")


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
                lambda s: print(f"  .. {s}", flush=True))
    n = m.n
    cols = [f"q{i + 1}" for i in range(n)]
    header = ["t", *cols, *(f"qd{i + 1}" for i in range(n)), *(f"qdd{i + 1}" for i in range(n))]
    rep = ex.report()
    rep["robot"] = m.name

    def fill(tmp: Path) -> None:
        write_csv(tmp / "excitation.csv", header, [ex.t, ex.q, ex.qd, ex.qdd])
        if plant is not None:
            _, noisy = simulate_log(plant, ex, args.noise, args.seed)
            write_csv(tmp / "log.csv", ["t", *cols, *(f"tau{i + 1}" for i in range(n))],
                      [ex.t, ex.q, noisy])
            rep["log"] = {"plant": plant.name, "noise": args.noise, "seed": args.seed}
        (tmp / "report.json").write_text(json.dumps(rep, indent=2) + "\n")
        plot_excitation(ex, tmp / "excitation.png", m.joint_names)

    write_folder(plan, fill)
    print(f"{m.name}: cond(W_b) {ex.condition_before:.4g} (random start) -> "
          f"{ex.condition_after:.4g} (optimised), {ex.t.size} samples")
    print(f"wrote {plan.path}: {', '.join(names)}")
    return 0


def _cmd_identify(args: argparse.Namespace) -> int:
    m = load_model(args.robot)
    opts = IdentifyOptions(method=args.method, cutoff=args.cutoff, margin=args.margin)
    log = read_log(args.log, m.n)
    val = read_log(args.validate, m.n) if args.validate else None
    names = ["identified.yaml", "report.json", "report.md", "torques.png"]
    if m.manifest.get("urdf") is not None or m.manifest["spec"]["copy"].endswith(".urdf"):
        names.append("identified.urdf")
    plan = plan_output(args.out or f"out/{m.name}-identified", force=args.force, expect=names,
                       inputs=[m.folder, args.log, args.validate])
    bar = ProgressBar(args.quiet, "identify")
    try:
        res = identify(m, log, method=args.method, options=opts, progress=bar)
    finally:
        bar.close()
    for w in res.warnings:
        print(f"forcectrl: warning: {w}", file=sys.stderr)
    if val is not None:
        res.data["validation"] = {"log": str(args.validate),
                                  "relative_error": validate(m, val, res.beta, opts)}
    theta = res.theta
    if theta is None:  # ols/wls estimate beta only: the spec takes the nearest consistent theta
        theta = identify(m, log, method="lmi", options=opts, check_realisable=False).theta
    files = identified_files(m, np.asarray(theta), str(args.log), args.method)
    rep = report(m, res, str(args.log))
    if res.theta is None:
        rep["identified_spec"] = ("the spec holds the physically consistent (lmi) estimate: an "
                                  f"{args.method} estimate of the base parameters is no spec")

    def fill(tmp: Path) -> None:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        write_report(rep, tmp)
        plot_torques(m, res, tmp / "torques.png")

    write_folder(plan, fill)
    print(f"{m.name}: {res.method} on {res.samples} samples, cond {res.condition:.4g}, relative "
          f"torque residual {res.relative_error:.4g}, OLS realisable: {res.ols_realisable}")
    if val is not None:
        print(f"  validation on {args.validate}: relative torque error "
              f"{res.data['validation']['relative_error']:.4g}")
    print(f"wrote {plan.path}: {', '.join(sorted(files) + names[1:4])}")
    return 0


def _count(lo: int, hi: int):
    def parse(text: str) -> int:
        try:
            x = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
        if not lo <= x <= hi:
            raise argparse.ArgumentTypeError(f"must be {lo} ... {hi}, got {x}")
        return x
    return parse


def _bounded(hi: float, unit: str):
    """An argparse type: a finite number in (0, hi], named with its unit."""
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not (math.isfinite(x) and 0 < x <= hi):
            raise argparse.ArgumentTypeError(f"must be in (0, {hi:g}] {unit}, got {text}")
        return x
    return parse


_seconds, _hz = _bounded(3600, "s"), _bounded(1e6, "Hz")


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
    exc.add_argument("--harmonics", type=_count(1, 50), default=5, help="harmonics (5)")
    exc.add_argument("--period", type=_seconds, default=10.0, help="period, s (10)")
    exc.add_argument("--duration", type=_seconds, help="length written, s (one period)")
    exc.add_argument("--rate", type=_hz, default=1000.0, help="sample rate, Hz (1000)")
    exc.add_argument("--position-range", type=float, default=1.5, metavar="RAD",
                     help="half-range around 0 of a joint without URDF limits, rad (1.5; a "
                          "prismatic joint gets 0.1 m)")
    exc.add_argument("--velocity-limit", type=float, default=1.5, metavar="RAD_S",
                     help="largest |qd|, rad/s (1.5; below a URDF's velocity limit)")
    exc.add_argument("--acceleration-limit", type=float, default=5.0, metavar="RAD_S2",
                     help="largest |qdd|, rad/s^2 (5)")
    exc.add_argument("--iterations", type=_count(0, 10000), default=60,
                     help="optimiser iterations (60; 0 keeps the random start)")
    exc.add_argument("--seed", type=_count(0, 2**32 - 1), default=0,
                     help="seed of the start coefficients and of the noise (0)")
    exc.add_argument("--simulate", metavar="PLANT_ROBOT",
                     help="also write log.csv: the torques (rnea + friction) of this generated "
                          "model, the 'true' arm, along the trajectory")
    exc.add_argument("--noise", type=float, default=0.01,
                     help="noise on the simulated torques, fraction of each joint's RMS (0.01)")
    exc.add_argument("--out", help="output folder (default out/<robot>-excitation)")
    exc.add_argument("--force", action="store_true", help=_FORCE)
    exc.add_argument("--quiet", action="store_true", help="no progress lines")
    exc.set_defaults(func=_cmd_excite)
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
    idf.add_argument("log", help="CSV (t, q1..qn, tau1..taun[, qd*, qdd*]) or NPZ (t, q, tau"
                                 "[, qd, qdd])")
    idf.add_argument("--method", choices=METHODS, default="lmi", help="lmi (default), ols, wls")
    idf.add_argument("--cutoff", type=_hz, help="low-pass cutoff of q and tau, Hz (default "
                                                "min(20, rate / 5))")
    idf.add_argument("--margin", type=float, default=1e-6,
                     help="smallest pseudo-inertia eigenvalue, kg m^2 (1e-6)")
    idf.add_argument("--validate", metavar="LOG2",
                     help="a second log: the report gives the identified model's torque error "
                          "on it")
    idf.add_argument("--out", help="output folder (default out/<robot>-identified)")
    idf.add_argument("--force", action="store_true", help=_FORCE)
    idf.add_argument("--quiet", action="store_true", help="no progress bar")
    idf.set_defaults(func=_cmd_identify)
