"""What each ``forcectrl`` verb does with its parsed arguments (``_cmd_<verb>``): the
policy lives in the API (:mod:`forcectrl.simulate`, :mod:`forcectrl.sweeps`,
:mod:`forcectrl.export`, ...); a verb reads its inputs, calls it, prints and writes."""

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
from forcectrl.io.outputs import plan_file, plan_output, write_file, write_folder
from forcectrl.io.progress import ProgressBar
from forcectrl.io.safeyaml import YamlError, load_yaml
from forcectrl.model import cache
from forcectrl.model.cache import CacheWarning
from forcectrl.model.loader import (
    RobotModel,
    StaleSpecWarning,
    load_model,
    read_model_manifest,
)
from forcectrl.simulate import GainWarning, Result, RunWarning, simulate
from forcectrl.sweeps import METRICS, parse_range, sweep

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
            how = ("given" if v["substeps_given"] else
                   f"chosen by simulation.tolerance = {v['tolerance']:g}"
                   if v["integrator"] == "dopri5" else "chosen to resolve the plant")
            est = ("" if v.get("error_estimate") is None
                   else f"; error estimate {v['error_estimate']:.3g}")
            print(f"  {k:<24} {v['integrator']}, {v['substeps']} substeps ({how}{est})")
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
    out = [scenario_file(scenario), sc.model.folder]
    if sc.arm is not sc.model:
        out.append(sc.arm.folder)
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
    plan = plan_file(args.figure or f"out/{sc.name}/start.png", force=args.force,
                     inputs=scenario_inputs(args.scenario, sc))
    scene = start_scene(sc)
    print(describe(scene))
    write_file(plan, lambda tmp: plot_start(scene, tmp))
    print(f"wrote {plan.path}")
    return 0


def _say(_done: int, _total: int, message: str = "") -> None:
    """A stage's line (the progress protocol of :mod:`forcectrl.io.progress`)."""
    if message:
        print(f"  .. {message}", flush=True)


def _cmd_export_c(args: argparse.Namespace) -> int:
    from forcectrl.export import check_export, export_c, replayable

    sc = _scenario(args)
    if args.check and not replayable(sc):
        raise ScenarioError(args.scenario, "plant", "--check replays the simulated readings, "
                                                    "which a plant section's delays, noise "
                                                    "and saturation keep from the controller")
    res = export_c(sc if args.set else args.scenario, args.out, real=args.real,
                   progress=_say, force=args.force,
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


_LOCAL = ("127.0.0.1", "localhost", "::1")


def _cmd_explore(args: argparse.Namespace) -> int:
    """Serve the explorer until interrupted."""
    from forcectrl.explore import ExploreError, serve

    if args.host not in _LOCAL and not args.allow_remote:
        raise ExploreError(f"--host {args.host}: serving beyond this machine needs "
                           f"--allow-remote (anyone who reaches it can run simulations here)")
    if args.host not in _LOCAL:
        print(f"forcectrl: warning: serving on {args.host}: anyone who reaches this address "
              f"can run simulations on this machine", file=sys.stderr)
    sc = _scenario(args)  # checked before the server starts: a bad scenario is exit 2
    save = _save_target(args, sc)
    serve(sc if args.set else args.scenario, host=args.host, port=args.port,
          show=not args.no_browser, save=save)
    return 0


def _save_target(args: argparse.Namespace, sc: Scenario) -> Path | None:
    """``--save FILE``, checked up front: a .yaml or .yml, not an input of the run, not a
    folder, and not someone's existing file without --force."""
    if args.save is None:
        return None
    from forcectrl.explore import ExploreError

    path = Path(args.save)
    if path.suffix.lower() not in (".yaml", ".yml"):
        raise ExploreError(f"--save {path}: a scenario is written as YAML; give a name ending "
                           f"in .yaml")
    if path.is_dir():
        raise ExploreError(f"--save {path}: is a folder; give a file name")
    if path.exists() and any(path.resolve() == p.resolve() for p in
                             scenario_inputs(args.scenario, sc) if p.is_file()):
        raise ExploreError(f"--save {path}: is the scenario being explored; give another name")
    if path.exists() and not args.force:
        raise ExploreError(f"--save {path}: exists; choose another name, or pass --force to "
                           f"let Save replace it")
    if not path.parent.resolve().is_dir():
        raise ExploreError(f"--save {path}: its folder does not exist")
    return path
