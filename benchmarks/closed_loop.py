"""Wall time of a 10-s scenario: one compiled mapaccum call vs a Python loop.

Both use the same per-sample closed-loop function (controller + 4 RK4 substeps); the
compiled run's one-off code generation and compilation are excluded (printed apart); the
compiled time is the best of 20 calls (the shared machine is noisy).
Run: ``python benchmarks/closed_loop.py [scenario ...]`` (default: paper_adaptive, the
6-joint puma560_adaptive and the 7-joint panda_adaptive). CPU time of this thread
(``CLOCK_THREAD_CPUTIME_ID``) beside the wall time.
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np

from forcectrl import load_model, load_scenario, simulate
from forcectrl.closedloop import closed_loop_step, initial_closed_loop_state, run_params
from forcectrl.runs import CHUNK, compiled_run


def main() -> None:
    for name in sys.argv[1:] or ["paper_adaptive", "puma560_adaptive", "panda_adaptive"]:
        bench(name)


def bench(name: str) -> None:
    """Print the figures of one scenario."""
    sc = load_scenario(name)
    model = load_model(sc.robot)
    s0, prm = initial_closed_loop_state(sc), np.array(run_params(sc))
    t0 = time.perf_counter()
    run = compiled_run(model, sc)
    print(f"{name}: {sc.steps} samples; build/load of the compiled run "
          f"{time.perf_counter() - t0:.2f} s (cached after the first time)")
    P = np.asfortranarray(np.repeat(prm[:, None], CHUNK, axis=1))
    chunks = -(-sc.steps // CHUNK)

    def bare() -> None:  # the compiled chunks back to back, nothing else
        s = s0
        for _ in range(chunks):
            S, _log = run(s, P)
            s = S[-1]

    best = min(_timed(bare) for _ in range(20))
    cpu = min(_cpu(bare) for _ in range(20))
    print(f"  compiled run ({chunks} calls of {CHUNK} samples): {best * 1e3:.1f} ms wall, "
          f"{cpu * 1e3:.1f} ms CPU per scenario "
          f"({cpu / sc.steps * 1e9:.0f} ns CPU per sample)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate(sc)
        api = min(_cpu(lambda: simulate(sc, gamma=sc.gains.gamma * 1.01 or None,
                                        stiffness=sc.environment.stiffness * 1.01))
                  for _ in range(10))
    print(f"  repeated forcectrl.simulate() with other gains: {api * 1e3:.1f} ms CPU "
          f"({api / cpu:.2f}x the bare compiled call; target <= 1.2x)")
    step = closed_loop_step(model, sc)

    def loop():
        s = s0
        for _ in range(sc.steps):
            s, _log = step(s, prm)
    t_loop = _timed(loop)
    print(f"  Python loop over the same step: {t_loop * 1e3:.0f} ms per scenario "
          f"(x{t_loop / best:.0f})")


def _cpu(fn) -> float:
    t0 = time.clock_gettime(time.CLOCK_THREAD_CPUTIME_ID)
    fn()
    return time.clock_gettime(time.CLOCK_THREAD_CPUTIME_ID) - t0


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
