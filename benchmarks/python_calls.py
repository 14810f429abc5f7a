"""The model's Python face against Pinocchio's Python bindings, in one process.

Per call (CPU us, best of 7 runs of 2000 calls over 64 random states): ``m.B``, ``m.nle``,
``m.rnea``, ``m.fd`` (the compiled C called directly, :mod:`forcectrl.model.calls`) beside
``pin.crba``, ``pin.nonLinearEffects``, ``pin.rnea`` and ``pin.aba`` on the same arm, and
the CasADi ``Function`` call the methods made before (``m.functions[name]``). Batched: ``rnea``
over 20,000 states in one call (one thread; and the wall time of ``workers=2`` and of the
default ``workers="auto"``) beside a Python loop of
``pin.rnea`` over the same states. ``CLOCK_THREAD_CPUTIME_ID`` for the single-thread
figures.

Run from the repository top: ``python -m benchmarks.python_calls [robot ...]`` (default: the
shipped ``puma560`` and the dense 6-joint test arm ``dense6``, generated into a temporary
folder).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from benchmarks.model import _pinocchio_model
from forcectrl import load_model
from forcectrl.model.calls import auto_workers
from modelgen.emit import generate
from modelgen.robot import load_robot
from tests.helpers import spec_path

STATES, CALLS, RUNS, BATCH = 64, 2000, 7, 20_000


def _cpu() -> float:
    return time.clock_gettime(time.CLOCK_THREAD_CPUTIME_ID)


def _best(fn, calls: int = CALLS) -> float:
    """Best CPU seconds per call of ``fn(i)`` over :data:`RUNS` runs."""
    best = float("inf")
    for _ in range(RUNS):
        t = _cpu()
        for i in range(calls):
            fn(i % STATES)
        best = min(best, (_cpu() - t) / calls)
    return best


def bench(robot: str, folder: Path | None) -> None:
    """Print the table of one robot."""
    m = load_model(folder or robot)
    chain = load_robot(spec_path(robot))
    pm, _ = _pinocchio_model(robot, chain)
    pd = pm.createData()
    n = m.n
    rng = np.random.default_rng(0)
    Q, QD, QDD = (rng.uniform(-1.5, 1.5, (STATES, n)) for _ in range(3))
    F = m.functions
    rows = [
        ("B / crba", lambda i: m.B(Q[i]), lambda i: pin.crba(pm, pd, Q[i]),
         lambda i: F["B"](Q[i])),
        ("nle / nonLinearEffects", lambda i: m.nle(Q[i], QD[i]),
         lambda i: pin.nonLinearEffects(pm, pd, Q[i], QD[i]), lambda i: F["nle"](Q[i], QD[i])),
        ("rnea / rnea", lambda i: m.rnea(Q[i], QD[i], QDD[i]),
         lambda i: pin.rnea(pm, pd, Q[i], QD[i], QDD[i]),
         lambda i: F["rnea"](Q[i], QD[i], QDD[i])),
        ("fd / aba", lambda i: m.fd(Q[i], QD[i], QDD[i]),
         lambda i: pin.aba(pm, pd, Q[i], QD[i], QDD[i]), lambda i: F["fd"](Q[i], QD[i], QDD[i])),
    ]
    print(f"\n{robot} ({n} joints, {m.backend}), CPU us per call from Python:\n")
    print("| call | forcectrl | Pinocchio Python | ratio | CasADi Function (before) |")
    print("|---|---|---|---|---|")
    for label, ours, theirs, casadi in rows:
        a, b, c = _best(ours), _best(theirs), _best(casadi, CALLS // 4)
        print(f"| {label} | {a * 1e6:.2f} | {b * 1e6:.2f} | {a / b:.2f} | {c * 1e6:.1f} |")
    Qb, QDb, QDDb = (rng.uniform(-1.5, 1.5, (BATCH, n)) for _ in range(3))
    t = _cpu()
    for i in range(BATCH):
        pin.rnea(pm, pd, Qb[i], QDb[i], QDDb[i])
    loop = _cpu() - t
    batch = min(_timed_cpu(lambda: m.rnea(Qb, QDb, QDDb, workers=1)) for _ in range(5))
    wall1 = min(_timed_wall(lambda: m.rnea(Qb, QDb, QDDb, workers=1)) for _ in range(5))
    wall2 = min(_timed_wall(lambda: m.rnea(Qb, QDb, QDDb, workers=2)) for _ in range(5))
    auto = min(_timed_wall(lambda: m.rnea(Qb, QDb, QDDb)) for _ in range(5))
    print(f"\nrnea over {BATCH} states: one batched call on one thread {batch * 1e3:.2f} ms CPU "
          f"({batch / BATCH * 1e9:.0f} ns per state); a Python loop of pin.rnea "
          f"{loop * 1e3:.1f} ms CPU: ratio {batch / loop:.3f} (target <= 0.1)")
    print(f"  wall time: one thread {wall1 * 1e3:.2f} ms, workers=2 {wall2 * 1e3:.2f} ms, "
          f"workers='auto' (the default, {auto_workers(BATCH)} thread(s) now) "
          f"{auto * 1e3:.2f} ms")


def _timed_cpu(fn) -> float:
    t = _cpu()
    fn()
    return _cpu() - t


def _timed_wall(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> None:
    robots = sys.argv[1:] or ["puma560", "dense6"]
    with tempfile.TemporaryDirectory() as tmp:
        for robot in robots:
            folder = None
            if not (Path("generated") / robot).is_dir():
                folder = Path(tmp) / robot
                generate(load_robot(spec_path(robot)), folder)
            bench(robot, folder)


if __name__ == "__main__":
    main()
