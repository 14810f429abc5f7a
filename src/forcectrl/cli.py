"""Command line of the runtime: ``forcectrl simulate|paper|analyze|export-c|info``.

Exit status: 0 on success, 2 for a bad scenario or model folder, 3 for a run that stopped
(singular Jacobian, divergence). Outputs are written to a temporary folder and moved into
place only when complete, so a failed run leaves previous results intact.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from forcectrl.atomic import replace_folder
from forcectrl.model import ModelError, load_model
from forcectrl.scenario import SCENARIOS_DIR, ScenarioError, load_scenario
from forcectrl.simulate import GainWarning, Result, SimulationError, simulate

__all__ = ["main", "write_result"]

_PAPER = ("paper_known_stiffness", "paper_adaptive")


def write_result(r: Result, folder: Path) -> None:
    """trajectory.npz, metrics.json and figure.png of one run into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(folder / "trajectory.npz", **r.arrays())
    (folder / "metrics.json").write_text(json.dumps(r.metrics, indent=2) + "\n")
    r.plot(folder / "figure.png")


def _print_metrics(name: str, m: dict) -> None:
    print(f"{name}:")
    for k, v in m.items():
        print(f"  {k:<24} {v if v is None or isinstance(v, list) else f'{v:.6g}'}")


def _simulate(scenario: str | Path) -> Result:
    """simulate() with its GainWarnings printed as ``warning:`` lines on stderr."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GainWarning)
        r = simulate(scenario)
    for w in caught:
        if issubclass(w.category, GainWarning):
            print(f"forcectrl: warning: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return r


def _cmd_simulate(args: argparse.Namespace) -> int:
    r = _simulate(args.scenario)
    out = Path(args.out or f"out/{r.scenario.name}")
    replace_folder(out, lambda tmp: write_result(r, tmp))
    _print_metrics(r.scenario.name, r.metrics)
    print(f"wrote {out}/trajectory.npz, metrics.json, figure.png")
    return 0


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

    results = []
    for name in _PAPER:
        print(f"running {name} ...", flush=True)
        results.append(_simulate(SCENARIOS_DIR / f"{name}.yaml"))

    def fill(tmp: Path) -> None:
        for r in results:
            write_result(r, tmp / r.scenario.name)
        plot_comparison(results, tmp / "paper_comparison.png")
        (tmp / "metrics.md").write_text("# Paper experiments (section 6)\n\n" + _table(results))

    out = Path(args.out or "out/paper")
    replace_folder(out, fill)
    print(_table(results))
    print(f"wrote {out}/paper_comparison.png, {out}/metrics.md and one folder per run")
    return 0


def _cmd_analyze(args: argparse.Namespace) -> int:
    from forcectrl.analysis import analyze, plot_spr

    sc = load_scenario(args.scenario)
    rep = analyze(sc)
    if args.json:
        print(json.dumps(rep.to_dict(), indent=2))
    else:
        print(rep.to_markdown(), end="")
    if rep.spr is not None and not args.no_figure:
        fig = Path(args.figure or f"out/{sc.name}/spr.png")
        fig.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".png", dir=fig.parent)
        os.close(fd)
        try:
            plot_spr(rep.spr, tmp)
            os.replace(tmp, fig)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        print(f"wrote {fig}", file=sys.stderr if args.json else sys.stdout)
    return 0


def _cmd_export_c(args: argparse.Namespace) -> int:
    from forcectrl.export import export_c

    res = export_c(args.scenario, args.out, real=args.real,
                   progress=lambda m: print(f"  .. {m}", flush=True))
    sizes = (f"Cortex-M4F text {res.sizes['text']} B, data {res.sizes['data']} B, "
             f"bss {res.sizes['bss']} B, stack {res.sizes['stack']} B" if res.sizes else
             "Cortex-M4F sizes not measured (install gcc-arm-none-eabi)")
    print(f"wrote {res.out}: {', '.join(res.files)}")
    print(f"  {res.real}: {res.flops} floating-point operations per step; {sizes}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    m = load_model(args.robot)
    print(f"{m.name}: {m.n} joints, {m.backend} functions from {m.folder}")
    for name, info in m.manifest["functions"].items():
        print(f"  {name:<9} {info['op_count']:>6} ops  {info['doc']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser."""
    parser = argparse.ArgumentParser(prog="forcectrl", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="run a scenario; write trajectory, metrics, figure")
    sim.add_argument("scenario", help="scenario YAML, or a shipped scenario name")
    sim.add_argument("--out", help="output folder (default out/<scenario>)")
    sim.set_defaults(func=_cmd_simulate)
    pap = sub.add_parser("paper", help="run both experiments of the paper, side by side")
    pap.add_argument("--out", help="output folder (default out/paper)")
    pap.set_defaults(func=_cmd_paper)
    ana = sub.add_parser("analyze", help="check a scenario's gains: theorems, SPR/KYP, poles",
                         description="Theorem 1/2 hypotheses (with the corrected (40)), "
                                     "strict positive realness of G(s) of eq. (37) and a KYP "
                                     "pair, position/force loop poles and their forward-Euler "
                                     "discretization at Ts. Markdown to stdout, or JSON.")
    ana.add_argument("scenario", help="scenario YAML, or a shipped scenario name")
    ana.add_argument("--json", action="store_true", help="print the report as JSON")
    ana.add_argument("--figure", help="Re G(jw) figure (default out/<scenario>/spr.png; "
                                      "adaptive law only)")
    ana.add_argument("--no-figure", action="store_true", help="do not write the figure")
    ana.set_defaults(func=_cmd_analyze)
    exp = sub.add_parser("export-c", help="write a self-contained C controller for a board",
                         description="The scenario's force law with references, the robot "
                                     "model baked in, a fixed C99 API (fc_init/fc_step), "
                                     "Makefile, CMakeLists.txt and README.")
    exp.add_argument("scenario", help="scenario YAML, or a shipped scenario name")
    exp.add_argument("--out", required=True, help="output folder (replaced as a whole)")
    exp.add_argument("--real", choices=("double", "float"), default="double",
                     help="floating-point type (float for single-precision FPUs)")
    exp.set_defaults(func=_cmd_export_c)
    info = sub.add_parser("info", help="load a generated model and list its functions")
    info.add_argument("robot", help="robot name (generated/<robot>) or folder")
    info.set_defaults(func=_cmd_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``forcectrl`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, ModelError) as exc:
        print(f"forcectrl: error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"forcectrl: error: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
