"""The exported board controller (forcectrl export-c) against the Python simulation.

Host builds (double and float) replay the sensor readings recorded from the simulation and
run in closed loop over the Python plant; the float build also runs on an emulated
Cortex-M4F (QEMU mps2-an386) and is compared with the host float build.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from forcectrl import load_model, load_scenario, simulate
from forcectrl.cli.commands import main
from forcectrl.closedloop.integrators import dopri5_step, rk4_step
from forcectrl.closedloop.plant import plant_dynamics
from forcectrl.export import ARM_FLAGS, REALS, TEMPLATES, export_c
from forcectrl.simulate import Result, compute_metrics
from forcectrl.symbolic.orientation import orientation_error

HERE = Path(__file__).resolve().parents[1] / "embedded"  # tests/embedded
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wno-unused-parameter", "-pedantic", "-Werror"]
PAPER = ("paper_known_stiffness", "paper_adaptive")
#: the 6- and 7-joint full-pose runs, the UR5 one from its URDF (cut to the first tooth)
ARMS = ("puma560_adaptive", "panda_adaptive", "ur5_adaptive")
#: measured largest per-sample relative torque error of the float build against Python
#: over both paper scenarios is ~2e-6 (see the README); the stated bound leaves margin
FLOAT_BOUND = 3e-4
#: the plane fit drifts further in single precision (measured 6.4e-3 at the end of the
#: paper_estimated replay, where the float controller sees the double run's readings and
#: nothing corrects its own rounding; in closed loop the force RMS error agrees to 1e-5)
FLOAT_BOUNDS = {"paper_estimated": 1e-2}
#: the plane the controller is not told (tilted 10 degrees about x, with friction): the
#: estimated force axes, and the normal ones on the 7-joint arm's approach-axis task
TILTED = {"environment.normal": [0.0, -math.sin(math.radians(10)), math.cos(math.radians(10))],
          "environment.friction": {"coefficient": 0.5, "slip_velocity": 0.001}}
VARIANTS = {"paper_estimated": ("paper_adaptive", {**TILTED, "controller.force_axes": "estimated",
                                                   "controller.normal0": [0, 0, 1]}),
            "panda_axis_normal": ("panda_adaptive", {**TILTED, "controller.force_axes": "normal",
                                                     "task.orientation": "axis",
                                                     "duration": 4.0})}
#: the board harness export-c ships (start-up code and linker script of mps2-an386)
BOARD = TEMPLATES / "board"
QEMU_SAMPLES = 4000  # 0 .. 4 s: free motion, the contact at 2.94 s and the first tooth
CROSS_HINT = ("install the cross toolchain and the emulator: "
              "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm")


def _cc() -> str:
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler: install gcc")
    return cc


def _cross() -> tuple[str, str]:
    cc, qemu = shutil.which("arm-none-eabi-gcc"), shutil.which("qemu-system-arm")
    if cc is None or qemu is None:
        pytest.skip(f"arm-none-eabi-gcc or qemu-system-arm missing: {CROSS_HINT}")
    probe = subprocess.run([cc, "--specs=rdimon.specs", "-print-file-name=rdimon-crt0.o",
                            *ARM_FLAGS], capture_output=True, text=True, check=False)
    if probe.returncode != 0 or probe.stdout.strip() == "rdimon-crt0.o":
        pytest.skip(f"newlib's rdimon specs missing: {CROSS_HINT}")
    return cc, qemu


def _scenario(name: str):
    if name in VARIANTS:
        base, kw = VARIANTS[name]
        return load_scenario(base).with_overrides(**kw)
    return name


@pytest.fixture(scope="module")
def runs():
    out = {name: simulate(name) for name in PAPER}
    out |= {name: simulate(_scenario(name)) for name in VARIANTS}
    return out | {name: simulate(name, duration=4.0) for name in ARMS}


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    cache: dict[tuple[str, str], Path] = {}

    def get(name: str, real: str) -> Path:
        if (name, real) not in cache:
            cache[(name, real)] = export_c(_scenario(name), root / f"{name}-{real}",
                                           real=real).out
        return cache[(name, real)]

    return get


def _inputs(r: Result, n: int | None = None) -> np.ndarray:
    return np.hstack([r.q, r.qd, r.f])[:n]


def _data_header(path: Path, sets: list[tuple[np.ndarray, str]]) -> None:
    """replay_data.h: ``sets`` of (inputs N x (2 n + 3), fc_params initializer)."""
    n, width = sets[0][0].shape
    lines = [f"#define REPLAY_SETS {len(sets)}", f"#define REPLAY_N {n}",
             "static const fc_params replay_params[REPLAY_SETS] = {"
             + ", ".join(init for _, init in sets) + "};",
             f"static const fc_real replay_in[REPLAY_SETS][REPLAY_N][{width}] = {{"]
    for data, _ in sets:
        lines.append("{" + ",\n".join("{" + ",".join(repr(float(v)) for v in row) + "}"
                                      for row in data) + "},")
    lines.append("};")
    path.write_text("\n".join(lines) + "\n")


def _init_of(folder: Path) -> str:
    text = (folder / "fc_scenario.h").read_text()
    return text.split("#define FC_SCENARIO_PARAMS_INIT ", 1)[1].splitlines()[0]


def _parse(out: str, sets: int) -> list[np.ndarray]:
    rows = np.array([[float(x) for x in line.split()] for line in out.strip().splitlines()])
    assert np.all(rows[:, 2] == 0), "fc_step returned an error code"
    return [rows[rows[:, 0] == s][:, 3:] for s in range(sets)]


def _replay_host(folder: Path, sets: list[tuple[np.ndarray, str]], tmp: Path,
                 tag: str = "replay") -> list[np.ndarray]:
    work = tmp / tag
    work.mkdir()
    _data_header(work / "replay_data.h", sets)
    exe = work / "replay"
    proc = subprocess.run([_cc(), "-std=c99", "-O2", "-I", str(folder), "-I", str(work),
                           str(HERE / "replay.c"), str(folder / "fc_core.c"),
                           str(folder / "fc_controller.c"), "-o", str(exe), "-lm"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, check=True, timeout=120)
    return _parse(run.stdout, len(sets))


def _rel_err(u: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Per-sample ||u - ref||_inf / ||ref||_inf."""
    return np.abs(u - ref).max(axis=1) / np.abs(ref).max(axis=1)


# --------------------------------------------------------------------------- builds

@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("name", PAPER)
def test_builds_warning_free_on_host(name, real, exports, tmp_path):
    folder = exports(name, real)
    extra = ["-Wdouble-promotion"] if real == "float" else []
    for src in ("fc_core.c", "fc_controller.c"):
        proc = subprocess.run([_cc(), *STRICT, *extra, "-O2", "-c", str(folder / src), "-o",
                               str(tmp_path / (src + ".o"))], capture_output=True, text=True,
                              check=False)
        assert proc.returncode == 0, proc.stderr


@pytest.mark.needs_arm
@pytest.mark.parametrize("real", ["double", "float"])
def test_builds_warning_free_for_cortex_m4f_without_mutable_data(real, exports, tmp_path):
    cc, _ = _cross()
    folder = exports("paper_adaptive", real)
    extra = ["-Wdouble-promotion"] if real == "float" else []
    objs = []
    for src in ("fc_core.c", "fc_controller.c"):
        obj = tmp_path / (src + ".o")
        proc = subprocess.run([cc, *ARM_FLAGS, *STRICT, *extra, "-c", str(folder / src), "-o",
                               str(obj)], capture_output=True, text=True, check=False)
        assert proc.returncode == 0, proc.stderr
        objs.append(str(obj))
    size = subprocess.run(["arm-none-eabi-size", *objs], capture_output=True, text=True,
                          check=True).stdout
    for line in size.splitlines()[1:]:
        text, data, bss = (int(v) for v in line.split()[:3])
        assert text > 0 and data == 0 and bss == 0, line
    if real == "float":  # single precision only: no soft-float double helpers
        dump = subprocess.run(["arm-none-eabi-objdump", "-d", *objs], capture_output=True,
                              text=True, check=True).stdout
        assert "__aeabi_d" not in dump


def test_makefile_and_cmake_build(exports, tmp_path):
    folder = tmp_path / "fc"
    shutil.copytree(exports("paper_adaptive", "double"), folder)
    _cc()
    subprocess.run(["make", "-s", "-C", str(folder)], check=True, capture_output=True)
    assert (folder / "libforcectrl_fc.a").is_file()
    # the example replay loop builds warning-free and runs its 1000 samples
    flags = "CFLAGS=" + " ".join(STRICT)
    subprocess.run(["make", "-s", "-C", str(folder), "example", flags], check=True,
                   capture_output=True)
    run = subprocess.run([str(folder / "fc_example")], capture_output=True, text=True,
                         timeout=60, check=False)
    assert run.returncode == 0 and "1000 samples at Ts = 0.001 s: ok" in run.stdout, run.stdout
    if shutil.which("cmake") is None:
        pytest.skip("cmake missing: apt-get install cmake (the Makefile build passed)")
    build = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(folder), "-B", str(build)], check=True,
                   capture_output=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True)
    assert (build / "libforcectrl_fc.a").is_file()


# --------------------------------------------------------------------------- replay

@pytest.mark.parametrize("name", [*PAPER, *ARMS, *VARIANTS])
def test_double_replay_reproduces_python_torques(name, runs, exports, tmp_path):
    """The exported step on the host against the simulation's torques, sample by sample:
    the paper's 3-joint runs, the 6- and 7-joint full-pose runs, the estimated force axes
    on a plane the controller is not told, and the normal ones on the approach-axis task."""
    r = runs[name]
    folder = exports(name, "double")
    n = r.q.shape[1]
    (out,) = _replay_host(folder, [(_inputs(r), _init_of(folder))], tmp_path)
    assert out.shape == (r.t.size, n + 4)
    assert _rel_err(out[:, :n], r.u).max() <= 1e-9
    if r.scenario.gains.law == "adaptive":
        # fc_step reports theta_hat after the sample, the simulation logs it before
        assert np.abs(out[:-1, n] - r.theta_hat[1:]).max() <= 1e-9 * r.theta_hat.max()
    axes = r.scenario.force_axes
    if axes.mode == "normal":
        assert np.array_equal(out[:, n + 1:], np.tile(axes.normal0, (r.t.size, 1)))
    if axes.mode == "estimated":  # the board found the plane it was not told
        true = np.array(r.scenario.environment.normal)
        after = r.t > r.metrics["t_contact"] + 0.5
        assert np.allclose(np.linalg.norm(out[:, n + 1:], axis=1), 1, atol=1e-12)
        assert np.degrees(np.arccos(np.clip(out[after, n + 1:] @ true, -1, 1))).max() < 0.05


@pytest.mark.parametrize("name", [*PAPER, "paper_estimated"])
def test_float_replay_within_stated_bound(name, runs, exports, tmp_path):
    r = runs[name]
    folder = exports(name, "float")
    (out,) = _replay_host(folder, [(_inputs(r), _init_of(folder))], tmp_path)
    err = _rel_err(out[:, :3], r.u)
    print(f"{name}: float replay, max relative torque error {err.max():.2e}")
    assert err.max() <= FLOAT_BOUNDS.get(name, FLOAT_BOUND)


def test_two_controllers_in_one_program(runs, exports, tmp_path):
    folder = exports("paper_adaptive", "double")
    other = simulate("paper_adaptive", gamma=8e-5, stiffness=8000.0, duration=4.0)
    init_b = _init_of(folder).replace("4e-05", "8e-05")
    n = other.t.size
    a = (_inputs(runs["paper_adaptive"], n), _init_of(folder))
    b = (_inputs(other), init_b)
    alone_a = _replay_host(folder, [a], tmp_path, "a")[0]
    alone_b = _replay_host(folder, [b], tmp_path, "b")[0]
    both = _replay_host(folder, [a, b], tmp_path, "ab")
    assert np.array_equal(both[0], alone_a) and np.array_equal(both[1], alone_b)
    assert not np.array_equal(alone_a, alone_b)
    assert _rel_err(alone_b[:, :3], other.u).max() <= 1e-9  # B's gains really were used


# --------------------------------------------------------------------------- closed loop

def _shim(folder: Path, tmp: Path) -> ctypes.CDLL:
    lib = tmp / f"shim-{folder.name}.so"
    proc = subprocess.run([_cc(), "-std=c99", "-O2", "-fPIC", "-shared", "-I", str(folder),
                           str(HERE / "shim.c"), str(folder / "fc_core.c"),
                           str(folder / "fc_controller.c"), "-o", str(lib), "-lm"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    dll = ctypes.CDLL(str(lib))
    dll.shim_size.restype = ctypes.c_size_t
    return dll


def _closed_loop(name: str, real: str, runs, exports, tmp: Path) -> Result:
    """The exported controller (via ctypes) over the Python plant of the simulation: the
    integrator and substeps the run used (its ``integration`` record)."""
    ref = runs[name]
    sc = ref.scenario
    dll = _shim(exports(name, real), tmp)
    ctype = ctypes.c_float if real == "float" else ctypes.c_double
    mem = ctypes.create_string_buffer(dll.shim_size())
    dll.shim_init(mem)
    model = load_model(sc.robot)
    env = sc.environment
    scheme = {"rk4": rk4_step, "dopri5": dopri5_step}[ref.metrics["integration"]["integrator"]]
    rk4 = scheme(plant_dynamics(model, friction=env.friction is not None), sc.Ts,
                 ref.metrics["integration"]["substeps"])
    z = np.array([*sc.q0, 0.0, 0.0, 0.0])
    buf_in, buf_out = (ctype * 9)(), (ctype * 16)()
    logs = {k: [] for k in ("t", "q", "qd", "p", "p_d", "f", "f_d", "u", "theta_hat", "xi",
                            "e_o", "n_hat")}
    for k in range(sc.steps):
        q, qd = z[:3], z[3:]
        p = model.fk(q)
        f = np.asarray(env.force(p, model.J(q) @ qd), dtype=float).ravel()
        buf_in[:] = [*q, *qd, *f]
        assert dll.shim_step(mem, buf_in, buf_out) == 0
        y = np.array(buf_out[:], dtype=float)
        for key, val in (("t", k * sc.Ts), ("q", q), ("qd", qd), ("p", p), ("p_d", y[3:6]),
                         ("f", f), ("f_d", y[6:9]), ("u", y[:3]), ("theta_hat", y[9]),
                         ("xi", y[10:13]), ("e_o", orientation_error(sc.R_d, model.R(q))),
                         # the board says zeros where the loop acts on all axes, the log NaN
                         ("n_hat", y[13:16] if sc.force_axes.mode != "all"
                          else np.full(3, np.nan))):
            logs[key].append(val)
        z = np.asarray(rk4(z, y[:3], env.vector())).ravel()
    res = Result(sc, **{k: np.array(v) for k, v in logs.items()})
    res.metrics = compute_metrics(res)
    return res


@pytest.mark.slow
@pytest.mark.parametrize("name", [*PAPER, "paper_estimated"])
def test_double_closed_loop_reproduces_metrics(name, runs, exports, tmp_path):
    ref = runs[name]
    res = _closed_loop(name, "double", runs, exports, tmp_path)
    assert np.abs(res.f - ref.f).max() <= 1e-6
    for key, val in ref.metrics.items():
        if isinstance(val, float):
            assert res.metrics[key] == pytest.approx(val, rel=1e-6, abs=1e-12), key


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_adaptive", "paper_estimated"])
def test_float_closed_loop_keeps_force_rms_within_1_percent(name, runs, exports, tmp_path):
    """The single-precision board in the loop: the paper's run, and the plane it is not
    told (the plane fit in float, with friction), against the double-precision run."""
    res = _closed_loop(name, "float", runs, exports, tmp_path)
    ref = runs[name].metrics
    print(f"{name}: float closed loop: force RMS {res.metrics['force_rms_error']:.6f} N, "
          f"double {ref['force_rms_error']:.6f} N; in-plane error "
          f"{res.metrics['tangential_max_error']:.3g} m, double "
          f"{ref['tangential_max_error']:.3g} m")
    assert res.metrics["force_rms_error"] == pytest.approx(ref["force_rms_error"], rel=0.01)
    assert res.metrics["tangential_max_error"] <= max(2 * ref["tangential_max_error"], 1e-5)


# --------------------------------------------------------------------------- emulated target

@pytest.mark.needs_arm
@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_adaptive", "puma560_adaptive", "paper_estimated"])
def test_cortex_m4f_under_qemu_matches_host_float_and_python(name, runs, exports, tmp_path):
    """The float export on an emulated Cortex-M4F (the 3-joint paper run and the 6-joint
    full-pose Puma) equals the host's float build and stays within the float bound of the
    double simulation."""
    cc, qemu = _cross()
    r = runs[name]
    n = r.q.shape[1]
    folder = exports(name, "float")
    sets = [(_inputs(r, QEMU_SAMPLES), _init_of(folder))]
    host = _replay_host(folder, sets, tmp_path, "host")[0]
    work = tmp_path / "m4"
    work.mkdir()
    _data_header(work / "replay_data.h", sets)
    elf = work / "replay.elf"
    proc = subprocess.run([cc, *ARM_FLAGS, "-std=c99", "--specs=rdimon.specs",
                           "-T", str(BOARD / "mps2_an386.ld"), "-I", str(folder), "-I",
                           str(work), str(BOARD / "startup_m4.c"), str(HERE / "replay.c"),
                           str(folder / "fc_core.c"), str(folder / "fc_controller.c"),
                           "-o", str(elf), "-lm"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    run = subprocess.run([qemu, "-M", "mps2-an386", "-nographic", "-semihosting-config",
                          "enable=on,target=native", "-kernel", str(elf)],
                         capture_output=True, text=True, timeout=600, check=False)
    assert run.returncode == 0, run.stderr[-2000:]
    (target,) = _parse(run.stdout, 1)
    assert target.shape == (QEMU_SAMPLES, n + 4)
    vs_host = _rel_err(target[:, :n], host[:, :n])
    vs_python = _rel_err(target[:, :n], r.u[:QEMU_SAMPLES])
    print(f"{name}: Cortex-M4F (QEMU) vs host float: {vs_host.max():.2e}; vs Python: "
          f"{vs_python.max():.2e}")
    assert vs_host.max() <= 1e-6
    assert vs_python.max() <= FLOAT_BOUNDS.get(name, FLOAT_BOUND)


# --------------------------------------------------------------------------- CLI

def test_export_cli_and_bad_input(tmp_path, capsys):
    out = tmp_path / "fc"
    assert main(["export-c", "paper_adaptive", "--out", str(out), "--real", "float"]) == 0
    assert "floating-point operations per step" in capsys.readouterr().out
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["law"] == "adaptive" and manifest["real"] == "float"
    for name, digest in manifest["files"].items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest, name
    before = (out / "fc_core.c").read_bytes()
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: smart3\n")
    assert main(["export-c", str(bad), "--out", str(out)]) == 2
    assert "bad.yaml" in capsys.readouterr().err
    assert (out / "fc_core.c").read_bytes() == before  # previous export intact
    with pytest.raises(SystemExit) as exc:
        main(["export-c", "paper_adaptive", "--out", str(out), "--real", "half"])
    assert exc.value.code == 2


def test_float_math_accuracy(tmp_path):
    """fc_math.h against double-precision NumPy on a grid (sin/cos in ulps, tanh absolute)."""
    src = tmp_path / "m.c"
    src.write_text('#include <stdio.h>\n#include "fc_math.h"\n'
                   "int main(void) { int i; for (i = -200000; i <= 200000; ++i) {\n"
                   "  float x = (float)i * 1e-4f;\n"
                   '  printf("%.9e %.9e %.9e %.9e %.9e\\n", (double)x, (double)fc_sinf(x),'
                   " (double)fc_cosf(x), (double)fc_tanhf(x * 0.6f), (double)fc_expf(x * 4.0f));"
                   "\n} return 0; }\n")
    exe = tmp_path / "m"
    subprocess.run([_cc(), *STRICT, "-Wdouble-promotion", "-O2", "-I",
                    str(Path(__file__).resolve().parents[2] / "src/forcectrl/embedded"),
                    str(src), "-o", str(exe)], check=True)
    out = np.loadtxt(subprocess.run([str(exe)], capture_output=True, text=True,
                                    check=True).stdout.splitlines())
    x = out[:, 0].astype(np.float32).astype(float)  # the exact float arguments
    ulp = np.spacing(np.abs(np.float32(np.sin(x)))).astype(float)
    assert np.max(np.abs(out[:, 1] - np.sin(x)) / np.maximum(ulp, 2**-126)) <= 2.0
    ulp = np.spacing(np.abs(np.float32(np.cos(x)))).astype(float)
    assert np.max(np.abs(out[:, 2] - np.cos(x)) / np.maximum(ulp, 2**-126)) <= 2.0
    assert np.max(np.abs(out[:, 3] - np.tanh(x * 0.6))) <= 2e-7
    assert np.max(np.abs(out[:, 4] / np.exp(x * 4.0) - 1)) <= 3e-7


# ------------------------------------------------------------------ hostile inputs (issue 10)
_VALUES = (math.nan, math.inf, -math.inf, "huge", "-huge", "denormal", 0.0, -1.0)
_POSITIVE = {"kP", "kD", "lambda1", "lambda2", "contact_threshold", "motion_duration", "u_max",
             "f_max"}
_LAW_POSITIVE = {"adaptive": {"lambda3", "gamma", "theta0"}, "known_stiffness": {"k_hat"}}
_NONNEG = {"lambda3", "gamma", "k_hat", "theta0", "kP_o", "kD_o", "kN", "kq"}
_ESTIMATOR_POSITIVE = {"normal_memory", "normal_velocity", "normal_position_noise",
                       "normal_direction_noise", "normal_compliance"}


def _valid(field: str, v, law: str, full: bool = False, redundant: bool = False,
           axes: str = "all", normal0: tuple = (0.0, 0.0, 1.0)) -> bool:
    """The scenario validation's ranges, written out independently of fc_controller.c.

    ``R_d`` is the first entry of the desired rotation: any finite value for the position
    task, and none of the test values (R_d[0] = 1 in the scenarios) keeps a rotation.
    ``normal0`` is its first entry: a unit vector for the normal and estimated axes."""
    x = {"huge": 1e30, "-huge": -1e30, "denormal": 1e-320}.get(v, v)
    if not math.isfinite(x):
        return False
    if field == "R_d":
        return not full
    if field == "normal0":
        return axes == "all" or abs(x * x + normal0[1] ** 2 + normal0[2] ** 2 - 1) <= 1e-4
    if axes == "estimated" and field in _ESTIMATOR_POSITIVE:
        return x > 0
    if axes == "estimated" and field == "normal_tilt":
        return 0 < x <= 1.5
    if (field in _POSITIVE or field in _LAW_POSITIVE.get(law, ())
            or (full and field in ("kP_o", "kD_o")) or (redundant and field == "kN")):
        return x > 0
    if field in _NONNEG:
        return x >= 0
    if field == "Ts":
        return 1e-6 <= x <= 1
    return True


def _sanitizers_available(cc: str, tmp: Path) -> bool:
    src = tmp / "probe.c"
    src.write_text("int main(void) { return 0; }\n")
    return subprocess.run([cc, "-fsanitize=address,undefined", str(src), "-o",
                           str(tmp / "probe")], capture_output=True, check=False).returncode == 0


@pytest.mark.parametrize(("name", "real"), [(name, real) for name in PAPER for real in REALS]
                         + [("puma560_adaptive", "double"), ("panda_adaptive", "double"),
                            ("paper_estimated", "double"), ("panda_axis_normal", "double")])
def test_c_api_refuses_hostile_parameters_and_readings(exports, name, real, tmp_path):
    """fc_init refuses every non-finite or out-of-range parameter and names it; fc_step
    refuses non-finite or out-of-range readings and torques without advancing the state, a
    single force spike leaves no trace; ASan and UBSan see nothing wrong."""
    cc = _cc()
    if not _sanitizers_available(cc, tmp_path):
        pytest.skip("gcc without ASan/UBSan runtimes (libasan, libubsan)")
    folder = exports(name, real)
    sc = _scenario(name)
    sc = load_scenario(sc) if isinstance(sc, str) else sc
    (tmp_path / "hostile_data.h").write_text(
        "static const fc_real HOSTILE_Q0[FC_N_JOINTS] = {"
        + ", ".join(repr(float(v)) for v in sc.q0) + "};\n")
    exe = tmp_path / "hostile"
    proc = subprocess.run([cc, "-std=c99", "-g", "-O1", "-fno-omit-frame-pointer",
                           "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                           "-I", str(folder), "-I", str(tmp_path), str(HERE / "hostile.c"),
                           str(folder / "fc_core.c"), str(folder / "fc_controller.c"),
                           "-o", str(exe), "-lm"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300, check=False,
                         env={**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
                              "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"})
    assert run.returncode == 0 and "runtime error" not in run.stderr \
        and "Sanitizer" not in run.stderr, run.stderr[-3000:]
    law, n = sc.gains.law, len(sc.q0)
    full, redundant = sc.orientation != "none", n > sc.m
    lines = [line.split() for line in run.stdout.splitlines()]
    inits = [row for row in lines if row[0] == "init"]
    assert len(inits) == 35 * len(_VALUES)
    for _, field, vi, rc, named in inits:
        ok = _valid(field, _VALUES[int(vi)], law, full, redundant, sc.force_axes.mode,
                    sc.force_axes.normal0 or (0.0, 0.0, 1.0))
        assert (int(rc) == 0) is ok, (field, _VALUES[int(vi)], rc)
        assert named == ("-" if ok else field), (field, vi, named)
    assert all(int(row[3]) == 3 for row in lines if row[0] == "after")  # FC_ERR_PARAM
    assert [row for row in lines if row[0] == "uninit"] == [["uninit", "3"]]
    steps = [row for row in lines if row[0] == "step"]
    assert len(steps) == (2 * n + 3) * len(_VALUES)
    for _, slot, vi, rc, unchanged, finite in steps:
        v, rc = _VALUES[int(vi)], int(rc)
        is_force = int(slot) >= 2 * n
        non_finite = not isinstance(v, str) and not math.isfinite(v)
        if non_finite or (is_force and v in ("huge", "-huge")):
            assert rc == 4, (slot, v, rc)  # FC_ERR_INPUT
        else:
            assert rc in (0, 2, 5), (slot, v, rc)
        assert finite == "1" and (rc == 0 or unchanged == "1"), (slot, v, rc)
    spike = next(row for row in lines if row[0] == "spike")
    assert spike[1:] == ["4", "0", "1"]  # refused, then exactly as if it never came
    assert next(row for row in lines if row[0] == "bound")[1:] == ["5", "1"]
    assert next(row for row in lines if row[0] == "param")[1:] == ["3", "1"]
