"""Speed of the generated models: generation time, operation counts, ns per call in C.

For each shipped robot this prints

* the generation time (derivation and emission, into a temporary folder);
* the operation count of every generated function, and of the set (B, C, g, J, Jdot) beside
  the textbook baseline (``benchmarks/baseline.py``: B from link Jacobians, C from the
  Christoffel symbols of B, all five in one CasADi Function with cse);
* ns per evaluation of the set in compiled C (gcc -O2), timed in C over many calls with
  changing inputs: modelgen's five functions called one after another, modelgen's single
  ``terms`` function, and the baseline compiled the same way;
* Pinocchio's Python calls for the same set (crba, computeCoriolisMatrix,
  computeGeneralizedGravity, frame Jacobian and its time variation), for scale.

Run: ``python benchmarks/model.py [robot ...]``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from modelgen.emit import generate, op_count
from modelgen.spec import load_spec, shipped_robots, shipped_spec_path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline import baseline_function

SET = ("B", "C", "g", "J", "Jdot")

_HARNESS = r"""#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include <math.h>
#include "%(header)s"
#define N %(n)d
static double now(void) {
    struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec;
}
int main(void) {
    static double q[N], qd[N], out[%(nout)d][%(maxout)d];
    const double *arg[8]; double *res[8];
    static casadi_int iw[4096]; static double w[65536];
    double sink = 0.0, best[3] = {1e9, 1e9, 1e9};
    long reps = %(reps)d, r, k;
    int run, i;
    for (run = 0; run < 7; ++run) {
        double t0, t1;
        /* 1: the five functions one after another */
        t0 = now();
        for (r = 0; r < reps; ++r) {
            for (i = 0; i < N; ++i) { q[i] = 0.1 * i + 1e-6 * r; qd[i] = 0.2 - 0.05 * i; }
            arg[0] = q; arg[1] = qd;
%(set_calls)s
            sink += out[0][0];
        }
        t1 = now(); if ((t1 - t0) / reps < best[0]) best[0] = (t1 - t0) / reps;
        /* 2: the single terms function */
        t0 = now();
        for (r = 0; r < reps; ++r) {
            for (i = 0; i < N; ++i) { q[i] = 0.1 * i + 1e-6 * r; qd[i] = 0.2 - 0.05 * i; }
            arg[0] = q; arg[1] = qd;
            for (k = 0; k < 6; ++k) res[k] = out[k];
            %(terms)s(arg, res, iw, w, 0);
            sink += out[3][0];
        }
        t1 = now(); if ((t1 - t0) / reps < best[1]) best[1] = (t1 - t0) / reps;
        /* 3: the baseline */
        t0 = now();
        for (r = 0; r < reps; ++r) {
            for (i = 0; i < N; ++i) { q[i] = 0.1 * i + 1e-6 * r; qd[i] = 0.2 - 0.05 * i; }
            arg[0] = q; arg[1] = qd;
            for (k = 0; k < 5; ++k) res[k] = out[k];
            %(baseline)s(arg, res, iw, w, 0);
            sink += out[0][0];
        }
        t1 = now(); if ((t1 - t0) / reps < best[2]) best[2] = (t1 - t0) / reps;
    }
    printf("%%.1f %%.1f %%.1f %%g\n", 1e9 * best[0], 1e9 * best[1], 1e9 * best[2], sink);
    return 0;
}
"""


def time_c(robot: str, folder: Path, baseline: ca.Function, work: Path, n: int) -> list[float]:
    """ns per set evaluation: separate functions, terms, baseline (best of 7 runs)."""
    cg = ca.CodeGenerator("baseline.c", {"with_header": True})
    cg.add(baseline)
    cg.generate(str(work) + "/")
    calls = []
    for k, name in enumerate(SET):
        calls.append(f"            res[0] = out[{k}]; {robot}_{name}(arg, res, iw, w, 0);")
    src = _HARNESS % {
        "header": f"{robot}_model.h", "n": n, "nout": 7, "maxout": 64,
        "reps": 200000, "set_calls": "\n".join(calls),
        "terms": f"{robot}_terms", "baseline": "baseline",
    }
    src = src.replace("#include <stdio.h>", '#include <stdio.h>\n#include "baseline.h"')
    (work / "bench.c").write_text(src)
    exe = work / "bench"
    cmd = ["gcc", "-O2", "-std=c99", f"-I{folder}", f"-I{work}", str(work / "bench.c"),
           str(folder / f"{robot}_model.c"), str(work / "baseline.c"), "-o", str(exe), "-lm"]
    subprocess.run(cmd, check=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
    return [float(x) for x in out[:3]]


def time_pinocchio(spec, reps: int = 2000) -> float | None:
    """µs per Python call set in Pinocchio (None if pinocchio is not installed)."""
    try:
        import pinocchio as pin

        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        from tests.pinocchio_ref import PinocchioArm
    except ImportError:
        return None
    arm = PinocchioArm(spec)
    m, d, f = arm.model, arm.data, arm.frame_id
    q, v = np.linspace(0.1, 0.5, spec.n), np.linspace(0.2, -0.1, spec.n)
    t0 = time.perf_counter()
    for _ in range(reps):
        pin.crba(m, d, q)
        pin.computeCoriolisMatrix(m, d, q, v)
        pin.computeGeneralizedGravity(m, d, q)
        pin.computeJointJacobiansTimeVariation(m, d, q, v)
        pin.updateFramePlacements(m, d)
        pin.getFrameJacobian(m, d, f, pin.LOCAL_WORLD_ALIGNED)
        pin.getFrameJacobianTimeVariation(m, d, f, pin.LOCAL_WORLD_ALIGNED)
    return (time.perf_counter() - t0) / reps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robots", nargs="*", default=shipped_robots())
    args = parser.parse_args()
    have_cc = shutil.which("gcc") is not None
    for robot in args.robots:
        spec = load_spec(shipped_spec_path(robot))
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            t0 = time.perf_counter()
            res = generate(spec, tmp / robot)
            gen_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            base = baseline_function(spec)
            base_s = time.perf_counter() - t0
            q, qd = ca.SX.sym("q", spec.n), ca.SX.sym("qd", spec.n)
            outs = res.functions["terms"](q, qd)
            set_fn = ca.Function("set", [q, qd], [outs[3], outs[4], outs[5], outs[1], outs[2]],
                                 {"cse": True})
            print(f"== {robot} ({spec.n} joints)")
            print(f"  generation: {gen_s:.2f} s (baseline derivation {base_s:.2f} s)")
            print("  op count:   " + "  ".join(f"{k}={v}" for k, v in res.op_counts.items()))
            ours, theirs = op_count(set_fn), op_count(base)
            print(f"  set (B, C, g, J, Jdot): modelgen {ours} ops, baseline {theirs} ops, "
                  f"ratio {ours / theirs:.3f}")
            if have_cc:
                sep, terms, bl = time_c(robot, tmp / robot, base, tmp, spec.n)
                print(f"  C, ns per set: five functions {sep:.0f}, terms {terms:.0f}, "
                      f"baseline {bl:.0f}")
            pin_us = time_pinocchio(spec)
            if pin_us is not None:
                print(f"  Pinocchio Python calls for the set: {pin_us:.1f} us")
            sys.stdout.flush()


if __name__ == "__main__":
    main()
