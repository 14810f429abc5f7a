"""Cost of identification: ``identify`` on a 10-s, 1-kHz log of a 7-joint arm, and the
regressor's Python calls beside Pinocchio's.

For the Panda (and the Puma 560) this prints, in one process, CPU seconds
(``time.process_time``, every thread of the process: BLAS may use both cores) of

* the optimised excitation (``forcectrl excite``'s default 60 iterations, with its exact
  gradient), beside the same L-BFGS on finite differences of the exact objective;
* stacking the base regressor over the 10,000 samples: one batched call of the generated C
  (what ``identify`` does) beside a Python loop over the CasADi Function (the baseline);
* ``identify`` with each method (OLS and WLS without and with the realisability check, an
  SDP; LMI), each the best of 3;
* one regressor call from Python: the generated C's direct call beside Pinocchio's
  ``computeJointTorqueRegressor`` (10 columns per joint, no friction or rotor), CPU ns on
  ``CLOCK_THREAD_CPUTIME_ID``, best of 5 runs;
* a 20-s log as an asynchronous logger writes it (uneven steps, repeats, states 7 ms behind
  the torques, sensor offsets, 10-20 Hz noise on the measured qd; the generator of
  ``tests/identification/test_logger_logs.py``): ``identify`` with the defaults (offsets) and
  ``delay="auto"``, beside the same call on the even 1-kHz log without the scan.

The C-to-C comparison with Pinocchio C++ is in ``benchmarks/model.py`` (``regressor``).

Run from the repository top: ``python -m benchmarks.identification [robot ...]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from forcectrl import load_model
from forcectrl.identification.excitation import ExcitationOptions, excite, simulate_log
from forcectrl.identification.identify import Log, identify


def _cpu(f, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        f()
        best = min(best, time.process_time() - t0)
    return best


def _per_call_ns(f, args_list, repeat: int = 5) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.thread_time()
        for a in args_list:
            f(*a)
        best = min(best, (time.thread_time() - t0) / len(args_list))
    return 1e9 * best


def _excite_by_differences(m) -> tuple[float, float]:
    """The excitation as it was optimised before its gradient: L-BFGS on scipy's finite
    differences of log cond, from the same start (CPU s, the final cond)."""
    import math

    import scipy.optimize
    import threadpoolctl

    from forcectrl.identification import excitation as exc

    opts = ExcitationOptions()
    n, H = m.n, opts.harmonics
    ranges = exc.joint_ranges(m, opts)
    grid = exc._Basis(H, opts.period, np.linspace(0, opts.period, 1000, endpoint=False))
    ts = exc._Basis(H, opts.period, np.linspace(0, opts.period, opts.samples, endpoint=False))
    T = exc.weak_directions(m).T
    x0 = np.random.default_rng(opts.seed).normal(size=2 * n * H)

    def cost(x):
        a, b = x[:n * H].reshape(n, H), x[n * H:].reshape(n, H)
        return math.log(exc._condition(m, *exc._fit(a, b, ranges, grid), ts, T))

    t0 = time.process_time()
    with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
        res = scipy.optimize.minimize(cost, x0, method="L-BFGS-B",
                                      options={"maxiter": opts.max_iterations})
    return time.process_time() - t0, math.exp(res.fun)


def _pinocchio(name: str):
    try:
        import pinocchio as pin

        from modelgen.spec import load_spec, shipped_spec_path
        from tests.pinocchio_ref import PinocchioArm
    except ImportError:
        return None
    arm = PinocchioArm(load_spec(shipped_spec_path(name)))
    data = arm.model.createData()
    return lambda q, qd, qdd: pin.computeJointTorqueRegressor(arm.model, data, q, qd, qdd)


def bench(name: str) -> None:
    m = load_model(name)
    t0 = time.process_time()
    ex = excite(m, ExcitationOptions())
    t_exc = time.process_time() - t0
    _, noisy = simulate_log(m, ex, 0.01, 0)
    log = Log(ex.t, ex.q, noisy)
    print(f"== {name} ({m.n} joints, {len(m.base_parameters.names)} base parameters), "
          f"{ex.t.size} samples")
    print(f"  excitation (60 iterations): {t_exc:.1f} s CPU, cond(W_b) "
          f"{ex.condition_before:.4g} -> {ex.condition_after:.4g}")
    t_fd, c_fd = _excite_by_differences(m)
    print(f"  the baseline, L-BFGS on finite differences of the exact cond (one BLAS thread): "
          f"{t_fd:.1f} s CPU, cond(W_b) -> {c_fd:.4g}")
    batched = _cpu(lambda: m.base_regressor(ex.q, ex.qd, ex.qdd))
    f = m.functions["base_regressor"]
    k = 1000
    loop = _cpu(lambda: [f(ex.q[i], ex.qd[i], ex.qdd[i]) for i in range(k)], 1) * ex.t.size / k
    print(f"  stacking W_b: batched C {batched:.3f} s, CasADi Function loop {loop:.2f} s "
          f"(ratio {batched / loop:.3f})")
    for method, check in (("ols", False), ("ols", True), ("wls", False), ("lmi", False)):
        res = [None]

        def run(method=method, check=check, res=res):
            res[0] = identify(m, log, method=method, check_realisable=check)

        t = _cpu(run)
        extra = " + realisability SDP" if check else ""
        print(f"  identify {method}{extra}: {t:.2f} s CPU, cond {res[0].condition:.4g}, "
              f"residual {res[0].relative_error:.3g}")
    rng = np.random.default_rng(0)
    args = [tuple(rng.normal(size=m.n) for _ in range(3)) for _ in range(2000)]
    ours = _per_call_ns(m.regressor, args)
    pin_call = _pinocchio(name)
    theirs = _per_call_ns(pin_call, args) if pin_call else float("nan")
    print(f"  regressor from Python: generated {ours:.0f} ns, Pinocchio Python "
          f"{theirs:.0f} ns, ratio {ours / theirs:.2f}")


def bench_recorded(name: str) -> None:
    """identify on a recorded 20-s log (offsets, the delay scan) beside the even log."""
    from forcectrl.identification.identify import IdentifyOptions
    from tests.identification.test_logger_logs import recorded

    m = load_model(name)
    ex = excite(m, ExcitationOptions(max_iterations=10, period=10.0, duration=20.0))
    tau, _ = simulate_log(m, ex, 0.0, 0)
    offsets = np.random.default_rng(7).uniform(-0.5, 0.5, m.n)
    rec = recorded(ex, tau, np.random.default_rng(0), offsets=offsets)
    even = Log(ex.t, ex.q, tau, ex.qd)
    res = [None, None]

    def run_even():
        res[0] = identify(m, even)

    def run_rec():
        res[1] = identify(m, rec, options=IdentifyOptions(delay="auto"))

    base, t = _cpu(run_even), _cpu(run_rec)
    print(f"  recorded 20-s log ({rec.t.size} samples, uneven, offsets, 7-ms delay): identify "
          f"lmi + offsets + delay scan {t:.2f} s CPU (delay {res[1].delay * 1e3:.2f} ms); "
          f"the even log, no scan: {base:.2f} s CPU")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robots", nargs="*", default=["panda", "puma560"])
    for name in parser.parse_args().robots:
        bench(name)
        if load_model(name).n >= 6:
            bench_recorded(name)


if __name__ == "__main__":
    main()
