"""Throughput of forcectrl.sweep on the 10-s paper scenario.

Prints runs/s of a sweep of N runs (default 1000: 40 stiffness values x 25 adaptation gains)
on local threads (1 thread and one per core), the same for a loop of forcectrl.simulate()
calls over a sample of the runs, and the speed-up. Target: 1000 runs in < 30 s on the
2-core development machine. ``--dask`` also times a Dask LocalCluster (2 worker processes).
Run: ``python benchmarks/sweep.py [N] [--dask]``.
"""

from __future__ import annotations

import os
import sys
import time
import warnings

import numpy as np

from forcectrl import simulate
from forcectrl.sweeps import sweep


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    total = int(args[0]) if args else 1000
    n_k = 40 if total >= 40 else total
    n_g = max(1, total // n_k)
    vary = {"stiffness": np.linspace(2500, 20000, n_k).tolist(),
            "gamma": np.geomspace(1e-5, 1e-4, n_g).tolist()}
    runs = n_k * n_g
    sweep("paper_adaptive", {"gamma": [4e-5]}, progress=False)  # build/load the run once
    cores = os.cpu_count() or 1
    for workers in sorted({1, cores}):
        t0 = time.perf_counter()
        df = sweep("paper_adaptive", vary, workers=workers, progress=False)
        dt = time.perf_counter() - t0
        print(f"sweep, {workers} thread(s): {runs} runs in {dt:.1f} s = {runs / dt:.1f} runs/s "
              f"({(df.status == 'ok').sum()} ok)")
    sample = 20
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        for k, g in zip(vary["stiffness"][:sample], vary["gamma"] * sample, strict=False):
            simulate("paper_adaptive", stiffness=k, gamma=g)
        loop = (time.perf_counter() - t0) / sample
    print(f"loop of simulate(): {1 / loop:.1f} runs/s ({runs * loop:.1f} s for {runs} runs); "
          f"speed-up of the {cores}-thread sweep: x{loop * runs / dt:.1f}")
    if "--dask" in sys.argv:
        t0 = time.perf_counter()
        df = sweep("paper_adaptive", vary, scheduler="local", workers=2, progress=False)
        dt = time.perf_counter() - t0
        print(f"sweep, Dask LocalCluster (2 processes, start-up included): {runs} runs in "
              f"{dt:.1f} s = {runs / dt:.1f} runs/s")


if __name__ == "__main__":
    main()
