"""The ``forcectrl`` argument parser: one ``_add_<verb>`` per verb, built from the shared
flags and number types of :mod:`forcectrl.cli.options`."""

from __future__ import annotations

import argparse

import numpy as np

from forcectrl.cli import identify as identcli
from forcectrl.cli import verbs
from forcectrl.cli.options import (
    FORCE_HELP,
    RenamedFlag,
    add_figure,
    add_output,
    add_scenario,
    count,
    positive,
    whole,
)
from forcectrl.io.errors import REMOVED_IN
from forcectrl.io.exprs import angle_arg

__all__ = ["build_parser"]


def _version() -> str:
    import casadi as ca

    from forcectrl import __version__

    return f"forcectrl {__version__} (CasADi {ca.__version__}, numpy {np.__version__})"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser."""
    parser = argparse.ArgumentParser(
        prog="forcectrl",
        description="Simulate, analyse and export the adaptive parallel force/position "
                    "controller on generated robot models.",
        epilog="Exit status: 0 success, 2 bad input (scenario, model folder, output), 3 a run "
               "that stopped (singular Jacobian, divergence), 130 interrupted.")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True)
    _add_simulate(sub)
    _add_sweep(sub)
    _add_paper(sub)
    _add_analyze(sub)
    _add_export_c(sub)
    _add_pose(sub)
    _add_show(sub)
    _add_explore(sub)
    identcli.add_parsers(sub)
    _add_info(sub)
    _add_cache(sub)
    return parser


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    """The ``simulate`` verb's arguments."""
    sim = sub.add_parser("simulate", help="run a scenario; write trajectory, metrics, figure")
    add_scenario(sim)
    add_output(sim, "out/<scenario>", quiet="no progress bar")
    add_figure(sim)
    sim.add_argument("--log-every", type=whole, default=1, metavar="N",
                     help="keep every N-th sample in trajectory.npz (the run is checked at "
                          "every sample; metrics use the kept ones)")
    sim.set_defaults(func=verbs._cmd_simulate)


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    """The ``sweep`` verb's arguments."""
    swp = sub.add_parser("sweep", help="run a scenario over a grid of values; tabulate",
                         description="One run per combination of the --vary values (or "
                                     "per position, --mode zip), on all cores or a Dask "
                                     "cluster: results.csv, results.parquet, one figure "
                                     "per metric and a summary table.")
    add_scenario(swp, "override a field for every run")
    swp.add_argument("--vary", action="append", required=True, metavar="KEY=RANGE",
                     help="a field and its values: a:b:n (linear), a:b:n:log, or v1,v2,...; "
                          "repeatable")
    swp.add_argument("--mode", choices=("grid", "zip"), default="grid",
                     help="every combination (grid) or the i-th values together (zip)")
    swp.add_argument("--workers", type=whole, help="local threads (default: CPU count) or "
                                                   "LocalCluster processes")
    swp.add_argument("--scheduler", help="Dask scheduler: local, or tcp://HOST:8786")
    add_output(swp, "out/<scenario>-sweep", quiet="no progress bar")
    swp.set_defaults(func=verbs._cmd_sweep)


def _add_paper(sub: argparse._SubParsersAction) -> None:
    """The ``paper`` verb's arguments."""
    pap = sub.add_parser("paper", help="run both experiments of the paper, side by side")
    add_scenario(pap, "override a field of both runs", positional=False)
    add_output(pap, "out/paper")
    pap.set_defaults(func=verbs._cmd_paper)


def _add_analyze(sub: argparse._SubParsersAction) -> None:
    """The ``analyze`` verb's arguments."""
    ana = sub.add_parser("analyze", help="check a scenario's gains: theorems, SPR/KYP, poles",
                         description="Theorem 1/2 hypotheses (with the corrected (40)), "
                                     "strict positive realness of G(s) of eq. (37) and a KYP "
                                     "pair, the position and contact loop poles, continuous and "
                                     "as sampled at Ts (plant under a zero-order hold, "
                                     "controller by forward Euler) with the largest stable Ts. "
                                     "Markdown to stdout, or JSON.")
    add_scenario(ana)
    ana.add_argument("--json", action="store_true", help="print the report as JSON")
    add_figure(ana, "out/<scenario>/spr.png; the Re G(jw) figure, adaptive law only",
               file=True)
    ana.add_argument("--force", action="store_true", help=FORCE_HELP)
    ana.set_defaults(func=verbs._cmd_analyze)


def _add_export_c(sub: argparse._SubParsersAction) -> None:
    """The ``export-c`` verb's arguments."""
    exp = sub.add_parser("export-c", help="write a self-contained C controller for a board",
                         description="The scenario's force law with references, the robot "
                                     "model baked in, a fixed C99 API (fc_init/fc_step), "
                                     "Makefile, CMakeLists.txt and README.")
    add_scenario(exp, "override a scenario field before export")
    add_output(exp, None, "output folder (replaced as a whole when it is new, empty or "
                          "written by forcectrl)", required=True)
    exp.add_argument("--u-max", type=positive,
                     help="largest |torque| fc_step accepts, N m (default: the largest effort "
                          "limit of the model's joints, else 1e5; set the actuators' limit)")
    exp.add_argument("--f-max", type=positive, help="largest |force reading| fc_step accepts, "
                                                     "N (default 100 x the task's largest force)")
    exp.add_argument("--real", choices=("double", "float"), default="double",
                     help="floating-point type (float for single-precision FPUs)")
    exp.add_argument("--board", choices=("auto", "none", "mps2-an386"), default="auto",
                     help="write board/ for `make qemu`: start-up and linker script of a "
                          "Cortex-M4F (default auto: mps2-an386 where arm-none-eabi-gcc is "
                          "found, else none)")
    exp.add_argument("--torque-side", choices=("joint", "motor"), default="joint",
                     help="what fc_step returns: joint torques, or the motors' tau_m = R^-T "
                          "tau behind the spec's transmission (default: joint)")
    exp.add_argument("--check", action="store_true",
                     help="build the export on the host, replay the scenario's simulated run "
                          "through fc_step and compare the torques (exit 1 beyond 1e-9 in "
                          "double, 3e-4 in float)")
    exp.set_defaults(func=verbs._cmd_export_c)


def _add_pose(sub: argparse._SubParsersAction) -> None:
    """The ``pose`` verb's arguments."""
    pose = sub.add_parser("pose", help="joint solutions of a tool point (and orientation)",
                          description="Inverse kinematics from several seeded initial "
                                      "guesses: every distinct solution, its revolute angles "
                                      "moved by whole turns into the limits, best first "
                                      "(inside the joint limits, then the largest margin to "
                                      "a limit, then the lowest cond(J); for a redundant arm "
                                      "nearest the limits' middle), and the tool frame. A "
                                      "full pose with no solution inside the limits is "
                                      "tried with the tool turned about its own z axis.")
    pose.add_argument("robot", help="robot name (generated/<robot>) or folder")
    pose.add_argument("--point", nargs=3, type=float, required=True, metavar=("X", "Y", "Z"),
                      help="tool point in the base frame, m")
    pose.add_argument("--rpy", nargs=3, type=angle_arg, metavar=("R", "P", "Y"),
                      help="tool frame, rad, R = Rz(Y) Ry(P) Rx(R) (default: position only)")
    pose.add_argument("--seed", nargs="+", type=angle_arg, metavar="Q",
                      help="an initial guess tried first (n joint values; angles may be "
                           "expressions of pi)")
    pose.add_argument("--along", nargs=3, type=float, metavar=("DX", "DY", "DZ"),
                      help="the task's stroke from the point, m (a scenario's "
                           "motion.displacement): solutions are ranked by the margin they "
                           "keep to the limits along it")
    pose.add_argument("--max", type=whole, default=8, help="solutions printed (default 8)")
    pose.set_defaults(func=verbs._cmd_pose)


def _add_show(sub: argparse._SubParsersAction) -> None:
    """The ``show`` verb's arguments."""
    show = sub.add_parser("show", help="picture of a scenario's start: arm, tool frame, plane",
                          description="A 3-D picture (PNG) of the arm at the scenario's start "
                                      "configuration: the links, the tool frame's axes (x red, "
                                      "y green, z blue), the plane and the reference path; the "
                                      "tool axes are printed against the plane's normal.")
    add_scenario(show, "override a scenario field before validation")
    show.add_argument("--figure", metavar="FILE",
                      help="the picture's PNG file (default out/<scenario>/start.png)")
    show.add_argument("--out", dest="figure", action=RenamedFlag, new="--figure",
                      metavar="FILE", help=f"old spelling of --figure (removed in {REMOVED_IN})")
    show.add_argument("--force", action="store_true", help=FORCE_HELP)
    show.set_defaults(func=verbs._cmd_show)


def _add_info(sub: argparse._SubParsersAction) -> None:
    """The ``info`` verb's arguments."""
    info = sub.add_parser("info", help="a generated model's functions (and its joints)",
                          description="Reads and checks a generated folder's manifest (nothing "
                                      "is compiled): its functions with their operation "
                                      "counts; --joints adds, per joint, the type, axis, "
                                      "limits, mass, centre of mass, rotor inertia and "
                                      "friction, and the tool frame at q = 0.")
    info.add_argument("robot", help="robot name (generated/<robot>) or folder")
    info.add_argument("--joints", action="store_true",
                      help="print the arm joint by joint and the tool frame at q = 0")
    info.set_defaults(func=verbs._cmd_info)


def _add_cache(sub: argparse._SubParsersAction) -> None:
    """The ``cache`` verb's arguments."""
    cch = sub.add_parser("cache", help="show or clear the cache of compiled libraries",
                         description="The per-user cache of compiled model and closed-loop "
                                     "libraries: where it is, its size bound and use "
                                     "(info), or remove every library in it (clear).")
    cch.add_argument("action", choices=("info", "clear"))
    cch.set_defaults(func=verbs._cmd_cache)


def _add_explore(sub: argparse._SubParsersAction) -> None:
    """The ``explore`` verb's arguments."""
    exp = sub.add_parser("explore", help="explore a scenario live in the browser",
                         description="A local web app (Panel): every run-time value of the "
                                     "scenario as a slider and an exact field; a change "
                                     "re-runs and redraws the force, the in-plane error, the "
                                     "height, theta_hat and the joints, with the metrics and "
                                     "warnings. Needs the [explore] extra.")
    exp.add_argument("scenario", nargs="?", default="paper_adaptive",
                     help="scenario YAML, or a shipped scenario name (default paper_adaptive)")
    add_scenario(exp, "start from a scenario field's override", positional=False)
    exp.add_argument("--port", type=count(1, 65535), help="port (default: a free one)")
    exp.add_argument("--host", default="127.0.0.1",
                     help="address to bind (default 127.0.0.1; another needs --allow-remote)")
    exp.add_argument("--allow-remote", action="store_true",
                     help="allow a --host other than localhost (anyone who reaches it can run "
                          "simulations on this machine)")
    exp.add_argument("--no-browser", action="store_true", help="do not open a browser")
    exp.add_argument("--save", metavar="FILE",
                     help="the scenario YAML the page's Save writes (the only file it writes)")
    exp.add_argument("--force", action="store_true", help=FORCE_HELP)
    exp.set_defaults(func=verbs._cmd_explore)
