"""Command line of the runtime: ``forcectrl simulate|sweep|paper|analyze|export-c|info|cache``.

Exit status: 0 on success, 2 for a bad scenario, model folder or output location, 3 for a
run that stopped (singular Jacobian, divergence). Output locations are checked before the
work starts and written by the rules of :mod:`forcectrl.io.outputs`: nothing the tool did not
write is deleted, and a failed run leaves previous results intact.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from forcectrl.cli import identify as identcli
from forcectrl.closedloop.fields import MAGNITUDES
from forcectrl.closedloop.scenario import (
    SCENARIOS_DIR,
    Scenario,
    ScenarioError,
    load_scenario,
    override_path,
    scenario_file,
)
from forcectrl.closedloop.stiffness import resolve_substeps
from forcectrl.identification.excitation import ExcitationError
from forcectrl.identification.identify import LogError
from forcectrl.io import interrupt
from forcectrl.io.errors import one_line, quiet_broken_pipe
from forcectrl.io.exprs import angle_arg, negative_angles
from forcectrl.io.outputs import OutputError, plan_file, plan_output, write_file, write_folder
from forcectrl.io.progress import ProgressBar
from forcectrl.io.safeyaml import YamlError, load_yaml
from forcectrl.model import cache
from forcectrl.model.cache import CacheWarning
from forcectrl.model.loader import (
    ModelError,
    RobotModel,
    StaleSpecWarning,
    load_model,
    read_model_manifest,
)
from forcectrl.simulate import GainWarning, Result, RunWarning, SimulationError, simulate
from forcectrl.sweeps import METRICS, SweepError, parse_range, sweep

__all__ = ["main", "one_line", "quiet_broken_pipe", "write_result"]

_PAPER = ("paper_known_stiffness", "paper_adaptive")


def write_result(r: Result, folder: Path, figure: bool = True) -> None:
    """trajectory.npz, metrics.json and (unless ``figure`` is false) figure.png of one run
    into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(folder / "trajectory.npz", **r.arrays())
    (folder / "metrics.json").write_text(json.dumps(r.metrics, indent=2) + "\n")
    if figure:
        r.plot(folder / "figure.png")
        if r.theta_dyn is not None:
            from forcectrl.plots import plot_dynamics

            plot_dynamics(r, folder / "dynamics.png")


def _print_metrics(name: str, m: dict) -> None:
    print(f"{name}:")
    for k, v in m.items():
        if k in ("warnings", "limits", "start"):
            continue  # printed as warning: lines while the run went
        if k == "integration":
            how = "given" if v["substeps_given"] else "chosen to resolve the contact"
            print(f"  {k:<24} {v['integrator']}, {v['substeps']} substeps ({how})")
            continue
        if isinstance(v, dict):  # dynamics: its numbers one a line, the Lyapunov's too
            flat = {f"{k}.{a}": b for a, b in v.items() if not isinstance(b, dict)}
            flat.update({f"{k}.{a}.{c}": d for a, b in v.items() if isinstance(b, dict)
                         for c, d in b.items()})
            for name, x in flat.items():
                print(f"  {name:<24} {_shown(x)}")
            continue
        print(f"  {k:<24} {_shown(v)}")


def _shown(x: object) -> str:
    """A metric as printed: numbers to 6 digits, a vector's each, words as they are."""
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_shown(v) for v in x) + "]"
    if x is None or isinstance(x, bool | str):
        return str(x)
    return f"{x:.6g}"


#: warnings of ours, printed as one ``forcectrl: warning:`` line each
_OUR_WARNINGS = (GainWarning, CacheWarning, StaleSpecWarning, RunWarning)


@contextlib.contextmanager
def _one_line_warnings() -> Iterator[None]:
    """Print each warning of forcectrl once, as it happens, as a ``forcectrl: warning:`` line."""
    said: set[str] = set()
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        default = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if not issubclass(category, _OUR_WARNINGS):
                default(message, category, filename, lineno, file, line)
            elif str(message) not in said:
                said.add(str(message))
                print(f"forcectrl: warning: {message}", file=sys.stderr, flush=True)

        warnings.showwarning = show
        yield


def _add_set(parser: argparse.ArgumentParser,
             what: str = "override a scenario field") -> None:
    """``--set KEY=VALUE``, as every verb that reads a scenario takes it."""
    parser.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help=f"{what} (short name or dotted YAML path; the value is YAML, "
                             f"validated as in the file); repeatable")


def _scenario(args: argparse.Namespace):
    """The command's scenario with ``--set key=value`` applied to the document before it is
    validated (values parsed as YAML; an override may add a field the file lacks)."""
    values = {}
    for item in getattr(args, "set", None) or ():
        key, text = _key_value(args.scenario, item, "--set takes key=value (a short override "
                                                    "name or a dotted YAML path)")
        try:
            values[key] = load_yaml(text) if text.strip() else None
        except YamlError as exc:
            raise ScenarioError(args.scenario, key, f"--set value: {exc}") from None
    return load_scenario(args.scenario, values)


def scenario_inputs(scenario: str | Path, sc: Scenario) -> list[Path]:
    """What a command on a scenario reads: the scenario file and the model folders of the
    controller and the plant (an output is never one of them, nor holds one)."""
    out = [scenario_file(scenario), load_model(sc.robot).folder]
    if sc.plant is not None and sc.plant.robot is not None:
        out.append(load_model(sc.plant.robot).folder)
    return out


def _key_value(source: str, item: str, usage: str) -> tuple[str, str]:
    """``KEY=TEXT`` of a --set or --vary argument, or a ScenarioError naming it."""
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ScenarioError(source, item, usage)
    return key.strip(), text


def _cmd_simulate(args: argparse.Namespace) -> int:
    sc = _scenario(args)
    names = ["trajectory.npz", "metrics.json"] + ([] if args.no_figure else ["figure.png"]) + (
        ["dynamics.png"] if sc.dynamics is not None and not args.no_figure else [])
    plan = plan_output(args.out or f"out/{sc.name}", force=args.force, expect=names,
                       inputs=scenario_inputs(args.scenario, sc))
    bar = ProgressBar(args.quiet)
    try:
        r = simulate(sc, log_every=args.log_every, progress=bar)
    finally:
        bar.close()
    write_folder(plan, lambda tmp: write_result(r, tmp, figure=not args.no_figure))
    _print_metrics(r.scenario.name, r.metrics)
    print(f"wrote {plan.path}: {', '.join(names)}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from forcectrl.plots import plot_sweep

    sc = _scenario(args)
    vary: dict = {}
    fields: dict[tuple[str, ...], str] = {}
    for item in args.vary:
        key, text = _key_value(sc.source, item,
                               "--vary takes key=a:b:n[:log] or key=v1,v2,...")
        path = override_path(key, sc.source)
        if path in fields:
            raise ScenarioError(sc.source, key, f"--vary names {'.'.join(path)} twice (as "
                                                f"{fields[path]} and {key}); give each field "
                                                f"once, with all its values")
        fields[path] = key
        try:
            vary[key] = parse_range(text)
        except ValueError as exc:
            raise ScenarioError(sc.source, key, f"--vary: {exc}") from None
    plan = plan_output(args.out or f"out/{sc.name}-sweep", force=args.force,
                       inputs=scenario_inputs(args.scenario, sc))
    df = sweep(sc, vary, mode=args.mode, workers=args.workers, scheduler=args.scheduler,
               progress=not args.quiet)
    invalid = df[df["status"] == "invalid"]
    if len(invalid) == len(df):
        raise ScenarioError(sc.source, "--vary", f"every one of the {len(df)} runs is invalid "
                                                 f"(nothing written); the first: "
                                                 f"{invalid['message'].iloc[0]}")
    if len(invalid):
        print(f"forcectrl: warning: {len(invalid)} of {len(df)} runs are invalid (results.csv "
              f"says why); the first: {invalid['message'].iloc[0]}", file=sys.stderr)

    def fill(tmp: Path) -> None:
        df.to_csv(tmp / "results.csv", index=False)
        # a varied field of mixed kinds (1 and "abc") is one column of text in Parquet
        mixed = {k: df[k].astype(str) for k in vary if df[k].dtype == object}
        df.assign(**mixed).to_parquet(tmp / "results.parquet", index=False)
        for metric in METRICS:
            if metric != "contact" and df[metric].notna().any():
                plot_sweep(df, list(vary), metric, tmp / f"{metric}.png", scenario=sc.name)

    write_folder(plan, fill)
    counts = df["status"].value_counts().to_dict()
    print(f"{len(df)} runs: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    cols = [*vary, "force_rms_error", "second_tooth_rms_error", "theta_final_k", "status"]
    with pd_options():
        print(df[cols].to_string(index=False, max_rows=40))
    print(f"wrote {plan.path}: results.csv, results.parquet and one figure per metric")
    return 0


@contextlib.contextmanager
def pd_options() -> Iterator[None]:
    """Compact floats in the printed summary."""
    import pandas as pd

    with pd.option_context("display.float_format", "{:.5g}".format, "display.width", 120):
        yield


_METRIC_ROWS = ("t_contact", "force_rms_error", "force_max_error", "second_tooth_rms_error",
                "force_min", "theta_final", "tangential_max_error")


def _table(results: list[Result]) -> str:
    head = "| metric | " + " | ".join(r.scenario.name for r in results) + " |"
    lines = [head, "|---" * (len(results) + 1) + "|"]
    for k in _METRIC_ROWS:
        vals = [r.metrics[k] for r in results]
        lines.append(f"| {k} | " + " | ".join("-" if v is None else f"{v:.6g}" for v in vals)
                     + " |")
    return "\n".join(lines) + "\n"


def _cmd_paper(args: argparse.Namespace) -> int:
    from forcectrl.plots import plot_comparison

    files = [SCENARIOS_DIR / f"{name}.yaml" for name in _PAPER]
    scenarios = [_scenario(argparse.Namespace(scenario=str(f), set=args.set)) for f in files]
    inputs = [x for f, sc in zip(files, scenarios, strict=True) for x in scenario_inputs(f, sc)]
    plan = plan_output(args.out or "out/paper", force=args.force, inputs=inputs)
    results = []
    for sc in scenarios:
        print(f"running {sc.name} ...", flush=True)
        results.append(simulate(sc))

    def fill(tmp: Path) -> None:
        for r in results:
            write_result(r, tmp / r.scenario.name)
        plot_comparison(results, tmp / "paper_comparison.png")
        (tmp / "metrics.md").write_text("# Paper experiments (section 6)\n\n" + _table(results))

    write_folder(plan, fill)
    print(_table(results))
    print(f"wrote {plan.path}: paper_comparison.png, metrics.md and one folder per run")
    return 0


def _cmd_analyze(args: argparse.Namespace) -> int:
    from forcectrl.analysis import analyze
    from forcectrl.plots import plot_spr

    sc = _scenario(args)
    if not sc.substeps_given:  # what a run takes (a stiff plane: more substeps)
        sc = resolve_substeps(sc)
    rep = analyze(sc)
    fig = None
    if rep.spr is not None and not args.no_figure:
        fig = plan_file(args.figure or f"out/{sc.name}/spr.png", force=args.force,
                        inputs=scenario_inputs(args.scenario, sc))
    if args.json:
        print(json.dumps(rep.to_dict(), indent=2))
    else:
        print(rep.to_markdown(), end="")
    if fig is not None:
        spr = rep.spr
        write_file(fig, lambda tmp: plot_spr(spr, tmp))
        print(f"wrote {fig.path}", file=sys.stderr if args.json else sys.stdout)
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from forcectrl.scene import describe, plot_start, start_scene

    sc = _scenario(args)
    plan = plan_file(args.out or f"out/{sc.name}/start.png", force=args.force,
                     inputs=scenario_inputs(args.scenario, sc))
    scene = start_scene(sc)
    print(describe(scene))
    write_file(plan, lambda tmp: plot_start(scene, tmp))
    print(f"wrote {plan.path}")
    return 0


def _cmd_export_c(args: argparse.Namespace) -> int:
    from forcectrl.export import check_export, export_c, replayable

    sc = _scenario(args)
    if args.check and not replayable(sc):
        raise ScenarioError(args.scenario, "plant", "--check replays the simulated readings, "
                                                    "which a plant section's delays, noise "
                                                    "and saturation keep from the controller")
    res = export_c(sc if args.set else args.scenario, args.out, real=args.real,
                   progress=lambda m: print(f"  .. {m}", flush=True), force=args.force,
                   u_max=args.u_max, f_max=args.f_max, board=args.board,
                   torque_side=args.torque_side)
    sizes = (f"Cortex-M4F text {res.sizes['text']} B, data {res.sizes['data']} B, "
             f"bss {res.sizes['bss']} B, stack {res.sizes['stack']} B" if res.sizes else
             "Cortex-M4F sizes not measured (install gcc-arm-none-eabi)")
    print(f"wrote {res.out}: {', '.join(res.files)}")
    print(f"  {res.real}: {res.flops} floating-point operations per step; {sizes}")
    if (res.out / "board").is_dir():
        print(f"  board/: run the replay on a Cortex-M4F under QEMU with: make -C {res.out} "
              f"qemu")
    if not args.check:
        return 0
    print("  .. building the replay on the host and running it")
    try:
        check = check_export(res.out)
    except RuntimeError as exc:
        print(f"forcectrl: error: check: {exc}", file=sys.stderr)
        return 1
    print(f"check: {check.samples} samples of the simulated run through fc_step: worst "
          f"torque difference {check.worst_abs:.3e} N m, {check.worst:.3e} of the largest "
          f"torque {check.scale:.4g} N m, tolerance {check.tolerance:g}: "
          f"{'ok' if check.ok else 'FAILED'}")
    return 0 if check.ok else 1


def _cmd_info(args: argparse.Namespace) -> int:
    # the manifest alone, checked: nothing is loaded or compiled
    folder, manifest = read_model_manifest(args.robot)
    n = len(manifest["chain"]["joints"])
    print(f"{manifest['robot']}: {n} joints, generated functions in {folder}")
    width = max(len(name) for name in manifest["functions"])
    for name, info in manifest["functions"].items():
        print(f"  {name:<{width}} {info['op_count']:>6} ops  {info['doc']}")
    if args.joints:
        _print_joints(folder, manifest)
    return 0


def _print_joints(folder: Path, manifest: dict) -> None:
    """``info --joints``: per joint type, axis at q = 0, limits, mass, com, rotor inertia
    and friction; the tool frame at q = 0."""
    from forcectrl.model.describe import describe_joints, tool_frame_at_zero

    def vec(v: tuple | None) -> str:
        return "-" if v is None else "[" + ", ".join(f"{x:.4g}" for x in v) + "]"

    joints = describe_joints(folder, manifest)
    width = max(len(j.name) for j in joints)
    print("\njoints at q = 0 (axis in the base frame; com in the link's frame; limits lower "
          "upper in rad or m, velocity, effort):")
    print(f"  {'#':>2} {'name':<{width}} {'type':<9} {'axis':<22} {'lower':>8} {'upper':>8} "
          f"{'vel':>6} {'effort':>7} {'mass kg':>8} {'com m':<24} {'Ia':>8} {'fv':>7} "
          f"{'fc':>7}")
    for i, j in enumerate(joints, 1):
        lim = j.limits or {}
        cells = [f"{lim[k]:.4g}" if isinstance(lim.get(k), int | float) else "-"
                 for k in ("lower", "upper", "velocity", "effort")]
        print(f"  {i:>2} {j.name:<{width}} {j.type:<9} {vec(j.axis):<22} {cells[0]:>8} "
              f"{cells[1]:>8} {cells[2]:>6} {cells[3]:>7} {j.mass:8.4g} {vec(j.com):<24} "
              f"{j.rotor_inertia:8.3g} {j.viscous:7.3g} {j.coulomb:7.3g}")
    tool = tool_frame_at_zero(folder, manifest)
    print(f"tool frame at q = 0: p = {vec(tool.p)} m, rpy = {vec(tool.rpy)} rad")
    std = manifest["parameters"]["standard"]
    if std.get("transmission"):  # motors behind gears: q_m = R q, their parameters last
        n = int(manifest["n"])
        motors = np.asarray(std["values"][13 * n:]).reshape(-1, 3)
        print("motors (q_m = R q; inertia kg m^2, viscous N m s/rad, Coulomb N m, motor "
              "side):")
        speed = std.get("motor_speed_limit") or [None] * n
        for i, (row, (im, fv, fc)) in enumerate(zip(std["transmission"], motors,
                                                    strict=True)):
            top = "" if speed[i] is None else f"  speed <= {speed[i]:g} rad/s"
            print(f"  m{i + 1}: R row {vec(tuple(row))}  Im {im:.3g}  fvm {fv:.3g}  "
                  f"fcm {fc:.3g}{top}")


def _cmd_pose(args: argparse.Namespace) -> int:
    from forcectrl.closedloop.pose import Motion, find_poses, turned_poses

    m = load_model(args.robot)
    _check_pose_args(args, m.n)
    seeds = [args.seed] if args.seed else None
    motion = Motion.along(args.point, args.along) if args.along else None
    found = find_poses(m, args.point, args.rpy, seeds, motion=motion)
    what = f"point {list(args.point)}" + (f" with rpy {list(args.rpy)}" if args.rpy else "")
    if not found:
        raise ScenarioError("pose", "--point", f"no joint solution of {m.name} reaches the "
                                               f"{what}")
    task = "6 x n" if args.rpy else "3 x n"
    _print_poses(m, found, what, task, args.max)
    best = found_first = found[0]
    if args.rpy and not best.within_limits:
        turned = turned_poses(m, args.point, args.rpy, seeds)
        if turned is None:
            print("no solution inside the limits; nor with the tool turned about its own z "
                  "axis (by pi, pi/2 or -pi/2: the same approach axis)")
        else:
            angle, rpy, found = turned
            turn = {np.pi: "pi", np.pi / 2: "pi/2", -np.pi / 2: "-pi/2"}[angle]
            print(f"\nno solution inside the limits: turned by {turn} about its own z axis "
                  f"(the same approach axis), the tool frame rpy "
                  f"[{', '.join(f'{a:.6g}' for a in rpy)}] has solutions inside them:")
            _print_poses(m, found, f"point {list(args.point)} with rpy "
                                   f"[{', '.join(f'{a:.6g}' for a in rpy)}]", task, args.max)
            best = found[0]
            print(f"start.rpy for a scenario: [{', '.join(f'{a:.6g}' for a in rpy)}]")
    R = np.array(best.R)
    print(f"tool frame of #1{' of the turned pose' if best is not found_first else ''} in the base "
          f"frame (columns of R):")
    for k, axis in enumerate("xyz"):
        print(f"  {axis}: [{', '.join(f'{v:7.4f}' for v in R[:, k])}]")
    print(f"start.seed for a scenario: [{', '.join(f'{x:.6g}' for x in best.q)}]")
    return 0


def _check_pose_args(args: argparse.Namespace, n: int) -> None:
    """``pose``'s numbers: finite, within any arm's task, n values for ``--seed``."""
    for flag, v, kind in (("--point", args.point, "length"), ("--rpy", args.rpy, "angle"),
                          ("--seed", args.seed, "angle")):
        if v is not None and not all(math.isfinite(x) for x in v):
            raise ScenarioError("pose", flag, f"every value must be finite, got {v}")
        bound, unit = MAGNITUDES[kind]
        if v is not None and max(abs(x) for x in v) > bound:
            raise ScenarioError("pose", flag, f"{max(abs(x) for x in v):g} {unit} is beyond "
                                              f"the {bound:g} {unit} of any arm's task (SI "
                                              f"units are expected)")
    if args.seed is not None and len(args.seed) != n:
        raise ScenarioError("pose", "--seed", f"expected {n} joint values, got "
                                              f"{len(args.seed)}")


def _print_poses(m: RobotModel, found: list, what: str, task: str, most: int) -> None:
    """The header (how many found, inside the limits, printed) and the table of ``pose``."""
    inside = sum(f.within_limits for f in found)
    shown = min(most, len(found))
    more = f"; the best {shown} below (--max N for more)" if shown < len(found) else ""
    order = ("nearest the limits' middle" if m.n > int(task[0]) else
             "largest margin to a limit")
    print(f"{m.name}: {len(found)} joint solution{'s' if len(found) > 1 else ''} of the "
          f"{what}, {inside} inside the limits{more}; best first (inside the limits, links "
          f"clear of the base plane, the margin to a limit along --along's stroke up to "
          f"0.2, then {order}, then cond of the {task} task Jacobian; revolute angles by "
          f"whole turns into the limits)")
    print(f"  {'#':>2}  {'q (rad, m)':<{9 * m.n}}  {'cond(J)':>9}  limits  {'margin':>8}  "
          f"{'along':>8}  middle  links")
    for i, f in enumerate(found[:most], 1):
        q = " ".join(f"{x:8.4f}" for x in f.q)
        margin = "-" if not np.isfinite(f.margin) else f"{f.margin:8.4f}"
        along = ("lost" if f.path_margin == -np.inf else "-" if not np.isfinite(f.path_margin)
                 else f"{f.path_margin:8.4f}")
        print(f"  {i:>2}  {q:<{9 * m.n}}  {f.cond:9.3g}  {'in ' if f.within_limits else 'OUT'}"
              f"     {margin:>8}  {along:>8}  {f.middle:.3f}   "
              f"{'clear' if f.clear else 'BLOCKED: ' + f.blocked}")


def _mib(n: int) -> str:
    return f"{n / 2**20:.1f} MiB"


def _cmd_cache(args: argparse.Namespace) -> int:
    if args.action == "clear":
        count, freed = cache.cache_clear()
        print(f"removed {count} compiled libraries ({_mib(freed)}) from {cache.cache_root()}")
        return 0
    info = cache.cache_info()
    print(f"cache:   {info['root']}  (set FORCECTRL_CACHE to move it)")
    print(f"limit:   {_mib(info['limit'])}  (set FORCECTRL_CACHE_MAX_MB to change it; least "
          f"recently used libraries are removed past it)")
    kinds = ", ".join(f"{k} {v}" for k, v in info["entries"].items())
    print(f"entries: {sum(info['entries'].values())} ({kinds}), {_mib(info['bytes'])}")
    return 0


def _whole(text: str) -> int:
    try:
        x = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if x < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return x


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return x


_FORCE_HELP = ("write into an existing folder that holds files forcectrl did not write, "
               "beside them (nothing is deleted)")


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
    identcli.add_parsers(sub)
    _add_info(sub)
    _add_cache(sub)
    return parser


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    """The ``simulate`` verb's arguments."""
    sim = sub.add_parser("simulate", help="run a scenario; write trajectory, metrics, figure")
    sim.add_argument("scenario", help="scenario YAML, or a shipped scenario name")
    sim.add_argument("--out", help="output folder (default out/<scenario>)")
    sim.add_argument("--force", action="store_true", help=_FORCE_HELP)
    sim.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario field (short name or dotted YAML path; the "
                          "value is YAML, validated as in the file); repeatable")
    sim.add_argument("--no-figure", action="store_true", help="do not draw figure.png")
    sim.add_argument("--log-every", type=_whole, default=1, metavar="N",
                     help="keep every N-th sample in trajectory.npz (the run is checked at "
                          "every sample; metrics use the kept ones)")
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    sim.set_defaults(func=_cmd_simulate)


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    """The ``sweep`` verb's arguments."""
    swp = sub.add_parser("sweep", help="run a scenario over a grid of values; tabulate",
                         description="One run per combination of the --vary values (or "
                                     "per position, --mode zip), on all cores or a Dask "
                                     "cluster: results.csv, results.parquet, one figure "
                                     "per metric and a summary table.")
    swp.add_argument("scenario", help="scenario YAML, or a shipped scenario name")
    swp.add_argument("--vary", action="append", required=True, metavar="KEY=RANGE",
                     help="a field and its values: a:b:n (linear), a:b:n:log, or v1,v2,...; "
                          "repeatable")
    swp.add_argument("--mode", choices=("grid", "zip"), default="grid",
                     help="every combination (grid) or the i-th values together (zip)")
    swp.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a field for every run; repeatable")
    swp.add_argument("--workers", type=_whole, help="local threads (default: CPU count) or "
                                                    "LocalCluster processes")
    swp.add_argument("--scheduler", help="Dask scheduler: local, or tcp://HOST:8786")
    swp.add_argument("--out", help="output folder (default out/<scenario>-sweep)")
    swp.add_argument("--force", action="store_true", help=_FORCE_HELP)
    swp.add_argument("--quiet", action="store_true", help="no progress bar")
    swp.set_defaults(func=_cmd_sweep)


def _add_paper(sub: argparse._SubParsersAction) -> None:
    """The ``paper`` verb's arguments."""
    pap = sub.add_parser("paper", help="run both experiments of the paper, side by side")
    pap.add_argument("--out", help="output folder (default out/paper)")
    pap.add_argument("--force", action="store_true", help=_FORCE_HELP)
    _add_set(pap, "override a field of both runs")
    pap.set_defaults(func=_cmd_paper)


def _add_analyze(sub: argparse._SubParsersAction) -> None:
    """The ``analyze`` verb's arguments."""
    ana = sub.add_parser("analyze", help="check a scenario's gains: theorems, SPR/KYP, poles",
                         description="Theorem 1/2 hypotheses (with the corrected (40)), "
                                     "strict positive realness of G(s) of eq. (37) and a KYP "
                                     "pair, the position and contact loop poles, continuous and "
                                     "as sampled at Ts (plant under a zero-order hold, "
                                     "controller by forward Euler) with the largest stable Ts. "
                                     "Markdown to stdout, or JSON.")
    ana.add_argument("scenario", help="scenario YAML, or a shipped scenario name")
    ana.add_argument("--json", action="store_true", help="print the report as JSON")
    ana.add_argument("--figure", help="Re G(jw) figure (default out/<scenario>/spr.png; "
                                      "adaptive law only)")
    ana.add_argument("--no-figure", action="store_true", help="do not write the figure")
    ana.add_argument("--force", action="store_true",
                     help="overwrite an existing figure file that forcectrl did not write")
    _add_set(ana)
    ana.set_defaults(func=_cmd_analyze)


def _add_export_c(sub: argparse._SubParsersAction) -> None:
    """The ``export-c`` verb's arguments."""
    exp = sub.add_parser("export-c", help="write a self-contained C controller for a board",
                         description="The scenario's force law with references, the robot "
                                     "model baked in, a fixed C99 API (fc_init/fc_step), "
                                     "Makefile, CMakeLists.txt and README.")
    exp.add_argument("scenario", help="scenario YAML, or a shipped scenario name")
    exp.add_argument("--out", required=True, help="output folder (replaced as a whole when "
                                                  "it is new, empty or written by forcectrl)")
    exp.add_argument("--force", action="store_true", help=_FORCE_HELP)
    exp.add_argument("--u-max", type=_positive,
                     help="largest |torque| fc_step accepts, N m (default: the largest effort "
                          "limit of the model's joints, else 1e5; set the actuators' limit)")
    exp.add_argument("--f-max", type=_positive, help="largest |force reading| fc_step accepts, "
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
    exp.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario field before export (as simulate's --set; "
                          "repeatable)")
    exp.set_defaults(func=_cmd_export_c)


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
    pose.add_argument("--max", type=_whole, default=8, help="solutions printed (default 8)")
    pose.set_defaults(func=_cmd_pose)


def _add_show(sub: argparse._SubParsersAction) -> None:
    """The ``show`` verb's arguments."""
    show = sub.add_parser("show", help="picture of a scenario's start: arm, tool frame, plane",
                          description="A 3-D picture (PNG) of the arm at the scenario's start "
                                      "configuration: the links, the tool frame's axes (x red, "
                                      "y green, z blue), the plane and the reference path; the "
                                      "tool axes are printed against the plane's normal.")
    show.add_argument("scenario", help="scenario file or shipped name")
    show.add_argument("--out", help="PNG file (default out/<scenario>/start.png)")
    show.add_argument("--force", action="store_true",
                      help="overwrite --out even if forcectrl did not write it")
    show.add_argument("--set", action="append", metavar="KEY=VALUE",
                      help="override a scenario field before validation (repeatable)")
    show.set_defaults(func=_cmd_show)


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
    info.set_defaults(func=_cmd_info)


def _add_cache(sub: argparse._SubParsersAction) -> None:
    """The ``cache`` verb's arguments."""
    cch = sub.add_parser("cache", help="show or clear the cache of compiled libraries",
                         description="The per-user cache of compiled model and closed-loop "
                                     "libraries: where it is, its size bound and use "
                                     "(info), or remove every library in it (clear).")
    cch.add_argument("action", choices=("info", "clear"))
    cch.set_defaults(func=_cmd_cache)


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
    except (SweepError, LogError, ExcitationError) as exc:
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
