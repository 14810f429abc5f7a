"""Wall time of the 10-s paper scenario: one compiled mapaccum call vs a Python loop.

Both use the same per-sample closed-loop function (controller + 4 RK4 substeps); the
compiled run's one-off code generation and compilation are excluded (printed apart); the
compiled time is the best of 20 calls (the shared machine is noisy).
Run: ``python benchmarks/closed_loop.py [scenario]``.
"""

from __future__ import annotations

import sys
import time

import casadi as ca
import numpy as np

from forcectrl import load_model, load_scenario
from forcectrl.simulate import _compiled_run, _initial, _key, _params, closed_loop_step


def main() -> None:
    name = sys.argv[1] if len(sys.argv) > 1 else "paper_adaptive"
    sc = load_scenario(name)
    model = load_model(sc.robot)
    step = closed_loop_step(model, sc)
    s0, prm = _initial(sc), np.array(_params(sc))
    t0 = time.perf_counter()
    run = _compiled_run(step, sc.steps, _key(step, sc.steps))
    print(f"{name}: {sc.steps} samples; build/load of the compiled run "
          f"{time.perf_counter() - t0:.2f} s (cached after the first time)")
    P = ca.repmat(ca.DM(prm), 1, sc.steps)
    best = min(_timed(lambda: run(s0, P)) for _ in range(20))
    print(f"  compiled mapaccum: {best * 1e3:.1f} ms per scenario "
          f"({best / sc.steps * 1e9:.0f} ns per sample)")
    def loop():
        s = s0
        for _ in range(sc.steps):
            s, _log = step(s, prm)
    t_loop = _timed(loop)
    print(f"  Python loop over the same step: {t_loop * 1e3:.0f} ms per scenario "
          f"(x{t_loop / best:.0f})")


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
