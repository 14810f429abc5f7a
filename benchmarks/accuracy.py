"""Speed at a stated accuracy (issue 39): for each scenario and integration setting, the
error against CVODES at 1e-10 (``engine="reference"``) and the CPU time of a repeated run.

Settings: ``simulation.tolerance`` 1e-4 ... 1e-9 (Dormand-Prince 5(4), the substeps chosen
by the run's summed error estimate) and RK4 at 1, 4 and 16 fixed substeps. Columns: the
substeps taken, the run's own error estimate, max |q - q_ref| (rad), the relative RMS error
of the normal force over the run, and the CPU time (``CLOCK_THREAD_CPUTIME_ID``, best of
three) of a repeated ``simulate()``. The scenarios: the shipped paper_adaptive, ur5_adaptive
and panda_adaptive, the paper's with friction mu 0.5 on the known normal, a plane tilted
10 degrees with the estimated normal, and the stick-slip case (mu 10, slip 1e-6, the force
loop on all axes; ROS2). Last, MuJoCo's UR5 per 1-ms sample (Euler and RK4, the peer's
figure) beside the project's compiled closed loop per sample.

Run from the repository top: ``python -m benchmarks.accuracy [scenario-label ...]``.
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np

from forcectrl import load_scenario, simulate

#: label -> (shipped scenario, overrides)
CASES = {
    "paper_adaptive": ("paper_adaptive", {}),
    "paper friction mu 0.5": ("paper_adaptive", {
        "environment.friction": {"coefficient": 0.5, "slip_velocity": 0.01},
        "controller.force_axes": "normal"}),
    "paper tilted 10 deg, estimated normal": ("paper_adaptive", {
        "environment.normal": [0.0, float(np.sin(np.radians(10))),
                               float(np.cos(np.radians(10)))],
        "controller.force_axes": "estimated"}),
    "ur5_adaptive": ("ur5_adaptive", {}),
    "panda_adaptive": ("panda_adaptive", {}),
    "stick-slip (mu 10, slip 1e-6)": ("paper_adaptive", {
        "environment.friction": {"coefficient": 10.0, "slip_velocity": 1e-6},
        "duration": 4.0}),
}

TOLERANCES = (1e-4, 1e-6, 1e-8, 1e-9)
FIXED = (1, 4, 16)


def _cpu(fn) -> float:
    best = float("inf")
    for _ in range(3):
        t0 = time.clock_gettime(time.CLOCK_THREAD_CPUTIME_ID)
        fn()
        best = min(best, time.clock_gettime(time.CLOCK_THREAD_CPUTIME_ID) - t0)
    return best


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def case(label: str) -> None:
    """Print the table of one case."""
    name, over = CASES[label]
    sc = load_scenario(name).with_overrides(**over)
    ref = simulate(sc, engine="reference")
    fn_ref = ref.f @ np.array(sc.environment.normal)
    print(f"{label}: {sc.steps} samples, CVODES reference")
    print(f"  {'setting':26s} {'substeps':>8s} {'estimate':>10s} {'max|dq| rad':>12s} "
          f"{'force rms rel':>13s} {'CPU ms':>8s}")
    settings = [(f"tolerance {tol:g}", {"tolerance": tol}) for tol in TOLERANCES]
    settings += [(f"rk4, {n} substeps", {"integrator": "rk4", "substeps": n}) for n in FIXED]
    for text, extra in settings:
        try:
            run = sc.with_overrides(**{f"simulation.{k}": v for k, v in extra.items()})
            r = simulate(run)
            cpu = _cpu(lambda run=run: simulate(run))
        except Exception as exc:  # a setting the scenario refuses: say so, go on
            print(f"  {text:26s} refused: {str(exc)[:80]}")
            continue
        integ = r.metrics["integration"]
        est = integ["error_estimate"]
        dq = float(np.abs(r.q - ref.q).max())
        fn = r.f @ np.array(sc.environment.normal)
        rel = _rms(fn - fn_ref) / max(_rms(fn_ref), 1e-300)
        print(f"  {text:26s} {integ['substeps']:8d} "
              f"{'-' if est is None else f'{est:.2e}':>10s} {dq:12.2e} {rel:13.2e} "
              f"{cpu * 1e3:8.1f}")


def mujoco_peer() -> None:
    """MuJoCo's UR5 per 1-ms sample (Euler and RK4), the peer's figure, beside the
    project's compiled closed loop of ur5_adaptive per sample."""
    try:
        import mujoco
    except ImportError:
        print("MuJoCo: not installed (pip install mujoco)")
        return
    from forcectrl.model.loader import shipped_root

    urdf = (shipped_root() / "ur5").parent.parent / "modelgen" / "robots" / "ur5.urdf"
    if not urdf.is_file():
        from modelgen.spec import ROBOTS_DIR

        urdf = ROBOTS_DIR / "ur5.urdf"
    m = mujoco.MjModel.from_xml_string(urdf.read_text())
    m.opt.timestep = 1e-3
    d = mujoco.MjData(m)
    for integ, label in ((mujoco.mjtIntegrator.mjINT_EULER, "Euler"),
                         (mujoco.mjtIntegrator.mjINT_RK4, "RK4")):
        m.opt.integrator = integ
        steps = 10000

        def run(steps=steps) -> None:
            mujoco.mj_resetData(m, d)
            for _ in range(steps):
                mujoco.mj_step(m, d)
        cpu = _cpu(run)
        print(f"  MuJoCo {mujoco.__version__} UR5, {label}: {cpu / steps * 1e6:.1f} us CPU per "
              f"1-ms sample (no contact, no controller)")
    sc = load_scenario("ur5_adaptive")
    simulate(sc)
    cpu = _cpu(lambda: simulate(sc))
    print(f"  forcectrl ur5_adaptive, the whole closed loop: {cpu / sc.steps * 1e6:.2f} us CPU "
          f"per sample (controller, contact, plant, checks, metrics)")


def main(labels: list[str]) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for label in labels or list(CASES):
            case(label)
        print("The peer:")
        mujoco_peer()


if __name__ == "__main__":
    main(sys.argv[1:])
