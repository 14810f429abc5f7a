"""Cost of one exported controller step (forcectrl export-c), double and float.

Prints the step's floating-point operation count, host ns per fc_step for both precisions
(a C loop over the sensor readings recorded from the simulation, timed inside the
program, best of 7) with callgrind's instruction count per step (repeatable on a busy
machine, where wall time is not), the same step evaluated by CasADi's virtual machine
from Python as a baseline, and the Cortex-M4F code sizes when arm-none-eabi-gcc is
installed.
Run: ``python benchmarks/embedded.py [scenario ...]`` (default: paper_adaptive,
puma560_adaptive, panda_adaptive).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from forcectrl import load_model, simulate
from forcectrl.closedloop.controller import reference_controller_step
from forcectrl.export import export_c
from forcectrl.simulate import controller_params, initial_controller_state

HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "fc_scenario.h"
#include "data.h"
int main(void) {
    fc_controller c;
    fc_params p = FC_SCENARIO_PARAMS_INIT;
    fc_inputs in;
    fc_outputs out;
    struct timespec t0, t1;
    double best = 1e30, sink = 0;
    int rep, k, i;
    for (rep = 0; rep < 7; ++rep) {
        fc_init(&c, &p);
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (k = 0; k < N; ++k) {
            for (i = 0; i < FC_N_JOINTS; ++i) {
                in.q[i] = DATA[k][i]; in.qd[i] = DATA[k][FC_N_JOINTS + i];
            }
            for (i = 0; i < 3; ++i) in.f[i] = DATA[k][2 * FC_N_JOINTS + i];
            if (fc_step(&c, &in, &out) != FC_OK) return 1;
            sink += (double)out.u[0];
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        {
            double ns = ((double)(t1.tv_sec - t0.tv_sec) * 1e9
                         + (double)(t1.tv_nsec - t0.tv_nsec)) / N;
            if (ns < best) best = ns;
        }
    }
    printf("%.1f %g\n", best, sink);
    return 0;
}
"""


def _instructions(exe: Path, tmp: Path, steps: int) -> str:
    """x86 instructions per step counted by callgrind (repeatable, unlike wall time)."""
    if shutil.which("valgrind") is None:
        return "no valgrind for an instruction count"
    proc = subprocess.run(["valgrind", "--tool=callgrind",
                           f"--callgrind-out-file={tmp / 'cg.out'}", str(exe)],
                          capture_output=True, text=True, check=True)
    total = next(int(line.split()[-1].replace(",", "")) for line in proc.stderr.splitlines()
                 if "Collected" in line)
    return f"{total / steps:.0f} instructions per step (callgrind, whole program)"


def main() -> None:
    for name in sys.argv[1:] or ["paper_adaptive", "puma560_adaptive", "panda_adaptive"]:
        bench(name)


def bench(name: str) -> None:
    """Print the figures of one scenario's export."""
    r = simulate(name)
    data = np.hstack([r.q, r.qd, r.f])
    cc = shutil.which("gcc") or shutil.which("cc")
    print(f"{name}: {data.shape[0]} recorded samples")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "data.h").write_text(
            f"#define N {data.shape[0]}\nstatic const double DATA[N][{data.shape[1]}] = {{"
            + ",\n".join("{" + ",".join(repr(float(v)) for v in row) + "}" for row in data)
            + "};\n")
        (tmp / "bench.c").write_text(HARNESS)
        for real in ("double", "float"):
            res = export_c(name, tmp / real, real=real)
            exe = tmp / f"bench-{real}"
            subprocess.run([cc, "-std=c99", "-O2", "-I", str(res.out), "-I", str(tmp),
                            str(tmp / "bench.c"), str(res.out / "fc_core.c"),
                            str(res.out / "fc_controller.c"), "-o", str(exe), "-lm"],
                           check=True)
            ns = float(subprocess.run([str(exe)], capture_output=True, text=True,
                                      check=True).stdout.split()[0])
            instr = _instructions(exe, tmp, 7 * data.shape[0])
            size = (f"Cortex-M4F text {res.sizes['text']} B, data {res.sizes['data']} B, "
                    f"bss {res.sizes['bss']} B, stack {res.sizes['stack']} B" if res.sizes
                    else "no arm-none-eabi-gcc")
            print(f"  C {real:<6}: {res.flops} flops per step, {ns:6.1f} ns per fc_step "
                  f"(gcc -O2, host), {instr}; {size}")
    sc = r.scenario
    step = reference_controller_step(load_model(sc.robot), sc.gains.law, sc.force,
                                     orientation=sc.orientation)
    s, prm = np.array(initial_controller_state(sc)), np.array(controller_params(sc))
    n, nq = 2000, r.q.shape[1]
    t0 = time.perf_counter()
    for k in range(n):
        _, s_next, _, _ = step(data[k, :nq], data[k, nq:2 * nq], data[k, 2 * nq:], s, prm)
        s = np.asarray(s_next).ravel()
    vm = (time.perf_counter() - t0) / n
    print(f"  baseline, the same step in CasADi's virtual machine from Python: "
          f"{vm * 1e9:8.0f} ns per step")


if __name__ == "__main__":
    main()
