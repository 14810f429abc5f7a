"""Wall time of a 10-s scenario: one compiled mapaccum call vs a Python loop.

Both use the same per-sample closed-loop function (controller + 4 RK4 substeps); the
compiled run's one-off code generation and compilation are excluded (printed apart); the
compiled time is the best of 20 calls (the shared machine is noisy).
Run from the repository top: ``python -m benchmarks.closed_loop [scenario ...]``
(default: paper_adaptive, the 6-joint puma560_adaptive and the 7-joint panda_adaptive).
CPU time of this thread
(``CLOCK_THREAD_CPUTIME_ID``) beside the wall time.

For the paper's setting, the same closed loop on Pinocchio + NumPy
(``benchmarks/reference_loop.py``) in the same process, against a repeated
``forcectrl.simulate()``, and where the time of such a call goes (cProfile on the thread's
CPU clock).

Then the single run's joints on glibc's vector libm against the scalar libm (issue 39,
:func:`vector_call_costs`), and the cost of the world that pushes back (issue 28), per
sample of the compiled run against the plain loop in the same process: friction at the
contact, the force loop on the normal, and the normal estimator on a tilted plane with
friction; and the operations of one controller step (the exported C's) per force-axes mode.

Last, the controller step with adapted dynamics (``controller.dynamics``, issue 35) against
the fixed-model step, both compiled to C and timed in a C loop on the thread's CPU clock,
and per sample of the whole compiled closed loop (``python -m benchmarks.closed_loop``
prints all; ``dynamics_costs`` alone: ``python -c "from benchmarks.closed_loop import
dynamics_costs; dynamics_costs('paper_adaptive')"``).
"""

from __future__ import annotations

import dataclasses
import sys
import time
import warnings

import numpy as np

from forcectrl import load_model, load_scenario, simulate
from forcectrl.closedloop.controller import reference_controller_step
from forcectrl.closedloop.runs import CHUNK, compiled_run
from forcectrl.closedloop.sample import closed_loop_step, initial_closed_loop_state, run_params
from forcectrl.closedloop.stiffness import resolve_substeps


def main() -> None:
    names = sys.argv[1:] or ["paper_adaptive", "puma560_adaptive", "panda_adaptive"]
    for name in names:
        bench(name)
    for name in [*dict.fromkeys([*names, "ur5_adaptive"])]:
        vector_call_costs(name)
    for name in names:
        contact_costs(name)
    for name in [*dict.fromkeys([*names, "ur5_adaptive"])]:
        dynamics_costs(name)


#: the adaptive-dynamics settings timed by :func:`dynamics_costs` (``controller.dynamics``)
DYNAMICS = {"logdet": {"law": "logdet"}, "gradient": {"law": "gradient"},
            "projection": {"law": "projection"}, "none": {"law": "none"},
            "logdet + composite": {"law": "logdet", "composite": {"kappa": 1e-3}}}

#: a C loop timing one controller step: best of 7 runs of `reps` calls, thread CPU time
_STEP_TIMER = r"""#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "step.h"
static double cpu_s(void) {
    struct timespec t; clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}
int main(void) {
    static double q[NQ], qd[NQ], f[3], s[NS], prm[NP], u[NQ], s_next[NS], o1[3], o2[3],
        o3[NQ], w[step_SZ_W + 1], sink = 0;
    static const double s0[NS] = S0, p0[NP] = P0;
    static casadi_int iw[step_SZ_IW + 1];
    double best = 1e30;
    for (int run = 0; run < 7; ++run) {
        double t0 = cpu_s();
        for (long r = 0; r < REPS; ++r) {
            for (int i = 0; i < NQ; ++i) { q[i] = 0.3 + 0.1 * i + 1e-7 * r; qd[i] = 0.01 * i; }
            f[2] = -1e-6 * (r % 1000);
            for (int i = 0; i < NS; ++i) s[i] = s0[i];
            for (int i = 0; i < NP; ++i) prm[i] = p0[i];
            const double *arg[5] = {q, qd, f, s, prm};
            double *res[5] = {u, s_next, o1, o2, o3};
            step(arg, res, iw, w, 0);
            sink += u[0];
        }
        double dt = (cpu_s() - t0) / REPS;
        if (dt < best) best = dt;
    }
    printf("%.1f %g\n", 1e9 * best, sink);
    return 0;
}
"""


def step_ns(step, s0: np.ndarray, p0: np.ndarray, reps: int = 20000, rounds: int = 3) -> float:
    """CPU ns per call of a controller step compiled to C (gcc -O3 -march=native, the flags
    of the compiled runs), timed in C (best of 7 runs of ``reps`` calls, over ``rounds``
    runs of the program); the inputs change a little at every call."""
    import subprocess
    import tempfile
    from pathlib import Path

    import casadi as ca

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        cg = ca.CodeGenerator("step.c", {"with_header": True})
        ins = step.sx_in()
        cg.add(ca.Function("step", ins, step(*ins), {"cse": True}))
        cg.generate(str(work) + "/")
        nums = lambda a: "{" + ", ".join(repr(float(x)) for x in a) + "}"  # noqa: E731
        (work / "main.c").write_text(
            f"#define NQ {step.size1_in(0)}\n#define NS {s0.size}\n#define NP {p0.size}\n"
            f"#define REPS {reps}\n#define S0 {nums(s0)}\n#define P0 {nums(p0)}\n"
            + _STEP_TIMER)
        exe = work / "t"
        subprocess.run(["gcc", "-O3", "-march=native", "-std=c99", str(work / "main.c"),
                        str(work / "step.c"), "-lm", "-o", str(exe)], check=True)
        runs = [subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
                for _ in range(rounds)]  # the best of whole runs: load spikes hit one
    return min(float(out.split()[0]) for out in runs)


def dynamics_costs(name: str) -> None:
    """The controller step with adapted dynamics (:data:`DYNAMICS`) against the fixed-model
    step of eq. (8), each compiled to C and timed there (issue 35's bound: 3x), and per
    sample of the whole compiled closed loop."""
    from forcectrl.closedloop.sample import controller_params, initial_controller_state

    base = load_scenario(name)
    model = load_model(base.robot)
    n = model.n
    print(f"{name}: the controller step with adapted dynamics (lambda 50, kd 50)")
    first = None
    for label, dyn in {"fixed model (eq. (8))": None, **DYNAMICS}.items():
        sc = base if dyn is None else base.with_overrides(**{
            "controller.dynamics": {"gamma": 1, "lambda": 50, "kd": 50, **dyn}})
        step = reference_controller_step(
            model, sc.gains.law, sc.force, orientation=sc.orientation, axes=sc.force_axes.mode,
            dynamics=sc.dynamics, theta0=model.parameters.values if sc.dynamics else None)
        ops = step.n_instructions() - step.nnz_in() - step.nnz_out()
        ns = step_ns(step, np.array(initial_controller_state(sc)),
                     np.array(controller_params(sc)))
        sc = resolve_substeps(sc)
        run = compiled_run(model, sc)
        s0, prm = initial_closed_loop_state(sc), np.array(run_params(sc))
        P = np.asfortranarray(np.repeat(prm[:, None], CHUNK, axis=1))
        cpu = min(_cpu(lambda run=run, s0=s0, P=P: run(s0, P)) for _ in range(10)) / CHUNK
        first = first or (ns, cpu)
        print(f"  {label:24s} step {ns:7.0f} ns CPU ({ns / first[0]:4.2f}x), {ops:6d} "
              f"operations; closed loop {cpu * 1e9:6.0f} ns per sample "
              f"({cpu / first[1]:4.2f}x); n = {n}")


#: the variants of :func:`contact_costs`: overrides on the scenario
_TILT = np.radians(10)
VARIANTS = {
    "plain (the paper)": {},
    "friction, force on all axes": {"environment.friction": {"coefficient": 0.5}},
    "friction, force on the normal": {"environment.friction": {"coefficient": 0.5},
                                      "controller.force_axes": "normal"},
    "friction, tilted plane, estimated normal": {
        "environment.friction": {"coefficient": 0.5},
        "environment.normal": [0.0, -float(np.sin(_TILT)), float(np.cos(_TILT))],
        "controller.force_axes": "estimated", "controller.normal0": [0, 0, 1]},
}


def vector_call_costs(name: str) -> None:
    """CPU per sample of a compiled run whose joints' sin, cos and tanh go four to a call
    of glibc's vector libm (the default where it links, :mod:`forcectrl.model.vcalls`)
    against the same run built on the scalar libm, alternated in one process, best of 15
    chunks each; and the largest difference of their logs over a chunk, relative to each
    signal's scale (at least 1e-6: a signal at rest, 1e-17 N m, differs by its rounding)."""
    from forcectrl.closedloop import runs as R
    from forcectrl.closedloop.sample import closed_loop_step

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chosen = simulate(name).metrics["integration"]["substeps"]
    sc = dataclasses.replace(resolve_substeps(load_scenario(name)), substeps=chosen)
    model = load_model(sc.robot)
    key = R._key(R.run_structure(model, sc))
    vector = R.compiled_run(model, sc)
    flags = R._RUN_CFLAGS
    try:
        R._RUN_CFLAGS = R._SCALAR_CFLAGS  # the same run on the scalar libm, its own entry
        scalar = R._compiled_run(lambda: closed_loop_step(model, sc), CHUNK,
                                 "scalar" + key[:14])
    finally:
        R._RUN_CFLAGS = flags
    s0, prm = initial_closed_loop_state(sc), np.array(run_params(sc))
    P = np.asfortranarray(np.repeat(prm[:, None], CHUNK, axis=1))
    best = {"vector": np.inf, "scalar": np.inf}
    for _ in range(15):
        for label, run in (("vector", vector), ("scalar", scalar)):
            best[label] = min(best[label], _cpu(lambda run=run: run(s0, P)))
    La, Lb = vector(s0, P)[1], scalar(s0, P)[1]
    scale = np.maximum(np.abs(Lb).max(axis=0), 1e-6)  # a signal at rest: its rounding
    diff = float((np.abs(La - Lb).max(axis=0) / scale).max())
    print(f"{name}: sin, cos, tanh four joints to a libmvec call "
          f"(built so: {getattr(vector, 'libmvec', False)}): "
          f"{best['vector'] / CHUNK * 1e9:.0f} ns CPU per sample against "
          f"{best['scalar'] / CHUNK * 1e9:.0f} on the scalar libm "
          f"({1 - best['vector'] / best['scalar']:.0%} less); logs within {diff:.1e} of each "
          f"signal's scale (>= 1e-6) after {CHUNK} samples")


def contact_costs(name: str) -> None:
    """CPU per sample of the compiled run for each of :data:`VARIANTS`, best of 10, and the
    operations of the controller step for each force-axes mode."""
    base = load_scenario(name)
    model = load_model(base.robot)
    print(f"{name}: cost per sample of friction and of the normal estimator")
    first = None
    for label, kw in VARIANTS.items():
        sc = resolve_substeps(base.with_overrides(**kw))
        run = compiled_run(model, sc)
        s0, prm = initial_closed_loop_state(sc), np.array(run_params(sc))
        P = np.asfortranarray(np.repeat(prm[:, None], CHUNK, axis=1))

        def chunk(run=run, s0=s0, P=P) -> None:
            run(s0, P)
        cpu = min(_cpu(chunk) for _ in range(10)) / CHUNK
        first = first or cpu
        step = reference_controller_step(model, sc.gains.law, sc.force,
                                         orientation=sc.orientation,
                                         axes=sc.force_axes.mode)
        ops = step.n_instructions() - step.nnz_in() - step.nnz_out()
        print(f"  {label:42s} {cpu * 1e9:7.0f} ns CPU per sample ({cpu / first:.2f}x); "
              f"controller step {ops} operations; {sc.substeps} substeps")


def bench(name: str) -> None:
    """Print the figures of one scenario."""
    sc = load_scenario(name)
    model = load_model(sc.robot)
    with warnings.catch_warnings():  # the substeps simulate() chooses (simulation.tolerance)
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        chosen = simulate(sc).metrics["integration"]
    sc = dataclasses.replace(resolve_substeps(sc), substeps=chosen["substeps"])
    s0, prm = initial_closed_loop_state(sc), np.array(run_params(sc))
    run = compiled_run(model, sc)
    print(f"{name}: {sc.steps} samples, {chosen['integrator']} at {sc.substeps} substep(s) "
          f"(chosen for tolerance {chosen['tolerance']:g}); first simulate() with the build or "
          f"load of the compiled run {time.perf_counter() - t0:.2f} s (cached after the first "
          "time)")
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
          f"({api / cpu:.2f}x the bare compiled call; target <= 1.1x)")
    breakdown(sc)
    reference(sc, api)
    step = closed_loop_step(model, sc)

    def loop():
        s = s0
        for _ in range(sc.steps):
            s, _log = step(s, prm)
    t_loop = _timed(loop)
    print(f"  Python loop over the same step: {t_loop * 1e3:.0f} ms per scenario "
          f"(x{t_loop / best:.0f})")


#: the parts of a simulate() call timed by :func:`breakdown` (function, label)
PARTS = (("_run_compiled", "compiled run (chunks, their checks, the log)"),
         ("__call__", "  of which the compiled chunks themselves"),
         ("_check_run", "  of which the per-chunk checks"),
         ("load_scenario", "scenario (cached parse, overrides, validation)"),
         ("load_model", "model lookups (read and checked once per call)"),
         ("resolve_substeps", "substeps for the contact (plant modes)"),
         ("gain_warnings", "stability analysis (Theorem 2, sampled loops)"),
         ("compute_metrics", "metrics"),
         ("limit_events", "joint limit events"))


def breakdown(sc, calls: int = 20) -> None:
    """Where a repeated simulate() call spends its CPU time: cProfile with the thread's CPU
    clock over ``calls`` calls (each with other gains), cumulative time per part."""
    import cProfile
    import pstats

    prof = cProfile.Profile(timer=time.thread_time)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prof.enable()
        for i in range(calls):
            simulate(sc.source if sc.source.endswith(".yaml") else sc,
                     gamma=sc.gains.gamma * (1 + 0.01 * i) or None)
        prof.disable()
    stats = pstats.Stats(prof).stats  # (file, line, name) -> (cc, nc, tt, ct, callers)
    total = sum(v[2] for v in stats.values()) / calls
    print(f"  one repeated call under the profiler, {total * 1e3:.1f} ms CPU:")
    for name, label in PARTS:
        ct = sum(v[3] for (f, _, fn), v in stats.items() if fn == name
                 and "forcectrl" in f) / calls
        print(f"    {label:52s} {ct * 1e3:6.2f} ms ({ct / total:5.1%})")


def reference(sc, api: float) -> None:
    """The same closed loop on Pinocchio + NumPy (benchmarks/reference_loop.py), timed in
    this process, against the repeated simulate() call's CPU time ``api``."""
    from benchmarks.reference_loop import ReferenceLoop

    try:
        loop = ReferenceLoop(resolve_substeps(sc))
    except ValueError as exc:
        print(f"  Pinocchio + NumPy reference loop: not for this scenario ({exc})")
        return
    t0 = time.clock_gettime(time.CLOCK_THREAD_CPUTIME_ID)
    ref = loop.run()
    t_ref = time.clock_gettime(time.CLOCK_THREAD_CPUTIME_ID) - t0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ours = simulate(sc)
    df = np.abs(ref["f"] - ours.f).max()
    print(f"  Pinocchio + NumPy reference loop at {sc.substeps} RK4 substep(s): {t_ref:.2f} s "
          f"CPU (forces agree to {df:.1e} N); repeated simulate() is x{t_ref / api:.0f} "
          f"faster (target x500)")
    # the loop as issue 39 measured it (the old default of 4 substeps), interleaved three
    # times with ten repeated simulate() calls and a 200-run sweep: the shared machine's
    # speed drifts by tens of percent over a minute, so each figure is the best of its own
    # samples, taken at the same times as the others'
    from forcectrl.sweeps import sweep

    loop4 = ReferenceLoop(dataclasses.replace(resolve_substeps(sc), substeps=4))
    vary = {"stiffness": np.linspace(2500, 20000, 200).tolist()}
    sweep(sc, {"stiffness": vary["stiffness"][:8]}, progress=False)
    sweep(sc, vary, progress=False)  # builds the lanes run, once per cache
    t4s, apis, walls = [], [], []
    g = sc.gains.gamma or 1.0
    for r in range(3):
        t0 = time.clock_gettime(time.CLOCK_THREAD_CPUTIME_ID)
        loop4.run()
        t4s.append(time.clock_gettime(time.CLOCK_THREAD_CPUTIME_ID) - t0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            apis += [_cpu(lambda j=10 * r + i: simulate(sc, gamma=g * (1 + 1e-4 * j)))
                     for i in range(10)]
        t0 = time.perf_counter()
        table = sweep(sc, vary, progress=False)
        walls.append(time.perf_counter() - t0)
    t4, api4, wall = min(t4s), min(apis), min(walls)
    print(f"  the same loop at 4 RK4 substeps (the issue's baseline), interleaved with "
          f"repeated simulate() calls: {min(t4s):.2f}-{max(t4s):.2f} s CPU against "
          f"{api4 * 1e3:.1f} ms: repeated simulate() is x{t4 / api4:.0f} faster (best of "
          f"each; target x500)")
    print(f"  200-run sweep (stiffness 2500-20000 N/m, runs in lanes of 4 on every core), "
          f"interleaved too: {min(walls):.2f}-{max(walls):.2f} s wall, best "
          f"{wall / 200 * 1e3:.2f} ms per run = 1/{t4 / (wall / 200):.0f} of the "
          f"4-substep loop's time per run (target 1/1000); {(table.status == 'ok').sum()} ok")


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
