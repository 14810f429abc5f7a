"""CPU time per sample of the compiled run with each plant integrator, interleaved in one
process (the machine is shared and noisy): the shipped form (auto: RK4 with its 4-substep
body inlined), the previous form (RK4 unrolled into the sample's one SX graph, built
here as the baseline), ROS2 at the same substeps, and RK4 / ROS2 at 16 substeps (a loop
of 4-substep bodies).

Run: ``python benchmarks/integrators.py [scenario ...]`` (default: paper_adaptive,
puma560_adaptive, panda_adaptive). Median and best of 30 calls of 1000 samples,
``CLOCK_THREAD_CPUTIME_ID``.
"""

from __future__ import annotations

import sys
import time
import warnings

import casadi as ca
import numpy as np

from forcectrl import load_model, load_scenario
from forcectrl.closedloop import runs as sim
from forcectrl.closedloop import sample as closedloop
from forcectrl.closedloop.plant import plant_dynamics


def _unrolled_step(model, sc) -> ca.Function:
    """The previous closed-loop sample: RK4's substeps written out in one SX graph."""
    sample = closedloop._sample_function(model, model, sc)
    s, prm = sample.sx_in()
    out = sample(s, prm)
    dyn = plant_dynamics(model)
    h, x = sc.Ts / sc.substeps, out[0]
    for _ in range(sc.substeps):
        k1 = dyn(x, out[1], out[2])
        k2 = dyn(x + h / 2 * k1, out[1], out[2])
        k3 = dyn(x + h / 2 * k2, out[1], out[2])
        k4 = dyn(x + h * k3, out[1], out[2])
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("closed_loop_step", [s, prm], [ca.vertcat(x, out[-2]), out[-1]],
                       {"cse": True})


def _cpu(fn) -> float:
    t0 = time.clock_gettime(time.CLOCK_THREAD_CPUTIME_ID)
    fn()
    return time.clock_gettime(time.CLOCK_THREAD_CPUTIME_ID) - t0


def bench(name: str) -> None:
    """Print the figures of one scenario."""
    sc = load_scenario(name)
    model = load_model(sc.robot)
    key = sim._key(sim.run_structure(model, sc))
    runs = {
        "shipped (auto = rk4, 4 substeps)": sim.compiled_run(model, sc),
        "baseline: rk4 unrolled (before)": sim._compiled_run(
            lambda: _unrolled_step(model, sc), sim.CHUNK, "bench-unrolled-" + key),
    }
    for integ, sub in (("rosenbrock", sc.substeps), ("rk4", 16), ("rosenbrock", 16)):
        v = sc.with_overrides(integrator=integ, substeps=sub)
        runs[f"{integ}, {sub} substeps"] = sim.compiled_run(model, v)
    s0 = closedloop.initial_closed_loop_state(sc)
    prm = np.array(closedloop.run_params(sc))
    P = np.asfortranarray(np.repeat(prm[:, None], sim.CHUNK, axis=1))
    times: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(30):
        for k, run in runs.items():
            times[k].append(_cpu(lambda run=run: run(s0, P)))
    base = np.median(times["baseline: rk4 unrolled (before)"])
    print(f"{name} ({model.n} joints), CPU ns per sample, median (best):")
    for k, t in times.items():
        med = np.median(t)
        print(f"  {k:36s} {med / sim.CHUNK * 1e9:7.0f} ({min(t) / sim.CHUNK * 1e9:6.0f})  "
              f"{med / base:5.2f}x the baseline")


def main() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in sys.argv[1:] or ["paper_adaptive", "puma560_adaptive", "panda_adaptive"]:
            bench(name)


if __name__ == "__main__":
    main()
