"""Export of a scenario's controller as a self-contained C99 folder for a controller board.

``forcectrl export-c SCENARIO --out DIR [--real float|double]`` writes::

    fc_config.h        robot, force law, precision, sizes (state, parameters, work), flops
    fc_core.c/.h       the generated step: contact trigger, references of section 6 and the
                       controller step of the scenario's force law, with the robot model
                       baked in (CasADi code generation; single-precision math for float)
    fc_controller.h/.c the small hand-written API: fc_init(), fc_step() on fixed-size structs
    fc_example.c       a replay loop of fc_init/fc_step at the start configuration (make example)
    fc_scenario.h      FC_SCENARIO_PARAMS_INIT: the scenario's parameters as an initializer
    fc_math.h          (float only) sin, cos, exp, tanh in plain float arithmetic
    Makefile, CMakeLists.txt, README.md
    manifest.json      inputs (scenario and model manifest sha256), flops, sizes, file hashes

``--torque-side motor`` (an arm behind a transmission ``q_m = R q``,
:mod:`modelgen.transmission`) makes ``fc_step`` return the motors' torques
``tau_m = R^-T tau`` for a drive that takes them, the same power ``tau_m^T qd_m = tau^T qd``;
``u_max`` then bounds them, and the replay compares them.

The step is :func:`forcectrl.closedloop.controller.reference_controller_step`, the function the
simulation runs, so the board computes what ``forcectrl simulate`` computed.

Examples
--------
>>> import tempfile, pathlib
>>> from forcectrl.export import export_c
>>> out = pathlib.Path(tempfile.mkdtemp()) / "fc"
>>> res = export_c("paper_adaptive", out, real="float")
>>> res.files[:3]
('CMakeLists.txt', 'Makefile', 'README.md')
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from string import Template

import casadi as ca
import numpy as np

from forcectrl.closedloop.controller import (
    AXES_PARAMS,
    FORCE_AXES,
    N_PARAMS,
    N_STATE,
    ORIENTATIONS,
    PARAMS,
    REFERENCE_PARAMS,
    force_axes_state,
    reference_controller_step,
)
from forcectrl.closedloop.dynamics import PER_JOINT, Adapt, DynamicsSettings, dynamics_state_size
from forcectrl.closedloop.scenario import ForceAxes, Scenario, load_scenario, scenario_file
from forcectrl.io.integrity import seal
from forcectrl.io.outputs import MARKER, plan_output, write_folder
from forcectrl.io.progress import as_progress
from forcectrl.io.textsafe import code_text
from forcectrl.model.cache import compiler
from forcectrl.model.locate import _sha256
from forcectrl.model.parameters import required_transmission
from forcectrl.simulate import controller_params

__all__ = ["BOARDS", "MAX_REPLAY", "REALS", "REPLAY_TOLERANCE", "TORQUE_SIDES", "ExportResult",
           "ReplayCheck", "arm_sizes", "check_export", "default_bounds", "export_c",
           "motor_torque_map", "replay_tolerance", "replayable", "resolve_board"]

REALS = ("double", "float")
#: where ``fc_outputs.u`` acts: at the joints, or at the motors behind a transmission
TORQUE_SIDES = ("joint", "motor")
TEMPLATES = Path(__file__).resolve().parent / "embedded"
_MATH = ("sin", "cos", "tan", "tanh", "sinh", "cosh", "exp", "log", "sqrt", "floor", "ceil",
         "fabs", "fmin", "fmax", "fmod", "pow", "atan", "atan2", "asin", "acos", "erf")
#: template fields that carry text (the scenario's name, the robot's name and the chosen
#: options): written through :func:`forcectrl.io.textsafe.code_text` into C, Make and CMake
_TEXT_FIELDS = ("robot", "law", "real", "scenario", "orientation", "axes", "dynamics_law",
                "torque_side")
#: target flags of the single-precision build (Cortex-M4F)
ARM_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-O2"]


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_c` wrote."""

    out: Path
    """The folder."""
    real: str
    """``double`` or ``float``."""
    flops: int
    """Floating-point operations of one step (CasADi's operation count of the step)."""
    files: tuple[str, ...]
    """Files written."""
    sizes: dict[str, int] | None
    """text/data/bss bytes of the Cortex-M4F object files and the stack of one fc_step
    (gcc -fstack-usage, libm leaves excluded); None without arm-none-eabi-gcc."""


_DOUBLE_LITERAL = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])")


#: functions taken from fc_math.h in the float export (identical results on every target)
_OWN_MATH = ("sin", "cos", "exp", "tanh")


def _single_precision_math(src: str) -> str:
    """Float literals and float math so that no double arithmetic remains.

    sin, cos, exp and tanh come from ``fc_math.h`` (plain float arithmetic, bit-identical
    on every target); the exactly rounded ones (sqrt, floor, fmin, ...) from libm's
    float variants.
    """
    unsupported = sorted(set(re.findall(r"\b(" + "|".join(_MATH) + r")\(", src))
                         - set(_OWN_MATH) - {"sqrt", "floor", "ceil", "fabs", "fmin", "fmax"})
    if unsupported:
        raise RuntimeError(f"float export: no single-precision implementation of "
                           f"{', '.join(unsupported)} in fc_math.h")
    src = re.sub(r"\b(" + "|".join(_OWN_MATH) + r")\(", r"fc_\1f(", src)
    src = re.sub(r"\b(" + "|".join(_MATH) + r")\(", r"\1f(", src)
    src = src.replace("#include <math.h>\n", '#include <math.h>\n#include "fc_math.h"\n', 1)
    return _DOUBLE_LITERAL.sub(r"\1f", src)


def _c_number(x: float, real: str) -> str:
    text = repr(float(x))
    if "e" not in text and "." not in text and "inf" not in text and "nan" not in text:
        text += ".0"
    return text + ("f" if real == "float" else "")


def motor_torque_map(model, torque_side: str = "motor") -> np.ndarray | None:
    """``R^-T``, which takes joint torques to the motors' (``tau_m = R^-T tau``), for
    ``torque_side`` ``motor``; None for ``joint``.

    Raises
    ------
    ValueError
        For an unknown side, or ``motor`` on a model without a transmission
        (:class:`forcectrl.model.parameters.ParameterError`).
    """
    if torque_side not in TORQUE_SIDES:
        raise ValueError(f"torque_side must be one of {TORQUE_SIDES}, got {torque_side!r}")
    if torque_side == "joint":
        return None
    return np.linalg.inv(required_transmission(model.manifest, "--torque-side motor")).T


def default_bounds(sc: Scenario, torque_side: str = "joint") -> tuple[float, float]:
    """Default ``u_max`` (N m) and ``f_max`` (N) of an export: the largest effort limit of
    the model's joints where every joint has one (a URDF's ``<limit effort>``, ``limits`` in
    a DH spec), else 1e5 N m; and 100 times the largest force of the task. On the motor
    side, the largest motor torque those joint limits allow, ``max_i sum_j |R^-T_ij| e_j``.
    ``u_max`` is one number in ``fc_params``: set it, and ``f_max``, to the actuators' and
    the force sensor's limits."""
    f_task = max(float(np.linalg.norm(sc.force.peak)), sc.contact_threshold)
    model = sc.model
    limits = model.joint_limits
    efforts = [limits.get(j, {}).get("effort") for j in model.joint_names]
    if not all(e is not None for e in efforts):
        return 1e5, 100.0 * f_task
    to_motor = motor_torque_map(model, torque_side)
    u_max = (max(efforts) if to_motor is None
             else float(np.max(np.abs(to_motor) @ np.asarray(efforts, dtype=float))))
    return float(u_max), 100.0 * f_task


def _scenario_init(sc: Scenario, real: str, u_max: float, f_max: float) -> str:
    """``FC_SCENARIO_PARAMS_INIT``: the scenario's :func:`controller_params` as a designated
    initializer of ``fc_params`` (the force axes' fields at harmless values where the
    scenario's force loop acts on all axes)."""
    n = len(sc.q0)
    v = controller_params(sc)
    na = len(sc.force_axes.vector())
    axes = (v[N_PARAMS + len(REFERENCE_PARAMS) + n:N_PARAMS + len(REFERENCE_PARAMS) + n + na]
            or ForceAxes("estimated", (0.0, 0.0, 1.0)).vector())
    d = sc.dynamics
    # without the section, the fields at harmless values: a placeholder law's
    dyn = (d or DynamicsSettings("none", 1.0, 1.0, tuple(map(tuple, np.eye(n))), None,
                                 Adapt(()))).vector()
    theta0 = (sc.model.parameters.values.tolist()
              if d is not None else [0.0])
    fields: list[tuple[str, list[float] | float]] = [*zip(PARAMS, v[:N_PARAMS], strict=True)]
    r = N_PARAMS
    fields += [("contact_threshold", v[r]), ("force_peak", v[r + 1:r + 4]),
               ("motion_start", v[r + 4:r + 7]), ("motion_displacement", v[r + 7:r + 10]),
               ("motion_duration", v[r + 10]), ("R_d", v[r + 11:r + 20]),
               ("q_post", v[r + 20:r + 20 + n]), ("normal0", axes[:3]),
               *zip(AXES_PARAMS[3:], axes[3:], strict=True),
               ("theta0", sc.gains.theta0), ("dyn_gamma", dyn[0]), ("dyn_lambda", dyn[1]),
               ("dyn_K_D", dyn[2:2 + n * n]), ("dyn_epsilon", dyn[2 + n * n]),
               ("dyn_kappa", dyn[3 + n * n]), ("dyn_filter_a", dyn[4 + n * n]),
               ("dyn_theta0", theta0), ("u_max", u_max), ("f_max", f_max)]

    def text(x: list[float] | float) -> str:
        if isinstance(x, list):
            return "{" + ", ".join(_c_number(e, real) for e in x) + "}"
        return _c_number(x, real)

    return "{ " + ", ".join(f".{k} = {text(x)}" for k, x in fields) + " }"


def arm_sizes(folder: Path) -> dict[str, int] | None:
    """text/data/bss and stack (bytes) of the controller built for Cortex-M4F, or None.

    Compiles ``fc_core.c`` and ``fc_controller.c`` with :data:`ARM_FLAGS`, sums
    ``arm-none-eabi-size`` over the two objects and adds up the ``-fstack-usage`` frames
    of the call chain of one ``fc_step``.
    """
    cc, size = shutil.which("arm-none-eabi-gcc"), shutil.which("arm-none-eabi-size")
    if cc is None or size is None:
        return None
    frames: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        objs = []
        for name in ("fc_core.c", "fc_controller.c"):
            obj = Path(tmp) / (name[:-2] + ".o")
            proc = subprocess.run([cc, *ARM_FLAGS, "-std=c99", "-fstack-usage", "-c",
                                   str(folder / name), "-o", str(obj)], capture_output=True,
                                  text=True, check=False)
            if proc.returncode != 0:
                raise RuntimeError(f"arm-none-eabi-gcc failed on {name}:\n{proc.stderr}")
            objs.append(str(obj))
            for line in obj.with_suffix(".su").read_text().splitlines():
                where, nbytes = line.split("\t")[:2]
                # gcc's clones (fc_core_f0.constprop.0, .isra, .part) are the function
                name = where.rsplit(":", 1)[-1].split(".")[0]
                frames[name] = max(frames.get(name, 0), int(nbytes))
        out = subprocess.run([size, *objs], capture_output=True, text=True, check=True).stdout
    # the call chain fc_step -> fc_core -> fc_core_f0 (inlined at -O2 when it is absent)
    total = {"text": 0, "data": 0, "bss": 0,
             "stack": sum(frames.get(f, 0) for f in ("fc_step", "fc_core", "fc_core_f0"))}
    for line in out.splitlines()[1:]:
        text, data, bss = (int(x) for x in line.split()[:3])
        total["text"] += text
        total["data"] += data
        total["bss"] += bss
    return total


def _scenario_sha(sc: Scenario) -> str | None:
    path = Path(sc.source)
    return _sha256(path) if path.is_file() else None


#: boards :func:`export_c` writes a harness for (``board/``), and their template folders
BOARDS = {"mps2-an386": TEMPLATES / "board"}
#: the replay's tolerance on the worst relative torque difference, per precision (the float
#: build's plane fit drifts further: measured 6.4e-3 for the estimated force axes)
REPLAY_TOLERANCE = {"double": 1e-9, "float": 3e-4}
REPLAY_TOLERANCE_ESTIMATED_FLOAT = 1e-2
#: the float build's adaptation of the dynamic parameters (controller.dynamics) drifts from
#: the double simulation: the sliding variable s = qd - qd_r is a difference of velocities
#: near 1 rad/s with a float resolution near 1e-7, which the law integrates (measured
#: 2.6e-3 at 10 s on the payload case; the same readings rounded to float and run in double
#: give 9e-6, so it is the arithmetic, and a compensated sum of theta_hat does not help)
REPLAY_TOLERANCE_DYNAMICS_FLOAT = 1e-2
#: most samples of the simulated run the replay carries (the first ones)
MAX_REPLAY = 20_000


def resolve_board(board: str | None) -> str | None:
    """``auto``: ``mps2-an386`` where ``arm-none-eabi-gcc`` is found, else None; ``none``
    (or None): no board folder; a name of :data:`BOARDS`: that board.

    Raises
    ------
    ValueError
        For another name.
    """
    if board is None or board == "none":
        return None
    if board == "auto":
        return "mps2-an386" if shutil.which("arm-none-eabi-gcc") else None
    if board not in BOARDS:
        raise ValueError(f"board must be auto, none or one of {sorted(BOARDS)}, got {board!r}")
    return board


def replay_tolerance(sc: Scenario, real: str) -> float:
    """The documented bound of an export's replay (:data:`REPLAY_TOLERANCE`)."""
    if real == "float" and sc.force_axes.mode == "estimated":
        return REPLAY_TOLERANCE_ESTIMATED_FLOAT
    if real == "float" and sc.dynamics is not None and sc.dynamics.law != "none":
        return REPLAY_TOLERANCE_DYNAMICS_FLOAT
    return REPLAY_TOLERANCE[real]


def _replay_header(sc: Scenario, real: str, to_motor: np.ndarray | None = None
                   ) -> tuple[str | None, str]:
    """``fc_replay_data.h``: the scenario's simulated readings and torques (the first
    :data:`MAX_REPLAY` samples; the motors' ``R^-T u`` with ``to_motor``), and what it holds
    in words; None, and why, for a scenario
    with a ``plant`` section (the controller there sees delayed, noisy or saturated readings
    the log does not hold) or a run that stops (the export is still written)."""
    if not replayable(sc):
        return None, ("no replay: the scenario's plant section (delays, noise, saturation) "
                      "makes the controller see readings the simulation's log does not hold")
    import warnings

    from forcectrl.simulate import SimulationError, run_scenario

    run = sc if sc.steps <= MAX_REPLAY else sc.with_overrides(duration=MAX_REPLAY * sc.Ts)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = run_scenario(run)
    except SimulationError as exc:
        first = str(exc).split(";")[0].split(": ")[-1]  # "the simulation diverged at t = ..."
        return None, f"no replay: {first} (forcectrl simulate says why)"
    ins, u = np.hstack([r.q, r.qd, r.f]), (r.u if to_motor is None else r.u @ to_motor.T)
    rows_in = ",\n".join("{" + ", ".join(repr(float(v)) for v in row) + "}" for row in ins)
    rows_u = ",\n".join("{" + ", ".join(repr(float(v)) for v in row) + "}" for row in u)
    header = (f"/* The simulated run of {code_text(sc.name)} (forcectrl simulate, {len(u)} "
            f"samples): readings q, qd, f and torques u per sample. Written by forcectrl "
            f"export-c. */\n"
            f"#define FC_REPLAY_N {len(u)}\n"
            f"#define FC_REPLAY_TOL {replay_tolerance(sc, real)!r}\n"
            f"static const fc_real fc_replay_in[FC_REPLAY_N][{ins.shape[1]}] = {{\n{rows_in}}};\n"
            f"static const double fc_replay_u[FC_REPLAY_N][{u.shape[1]}] = {{\n{rows_u}}};\n")
    return header, f"the first {len(u)} samples of the simulated run"


def replayable(sc: Scenario) -> bool:
    """Whether the simulation's log holds what the controller read and sent: no plant
    section, or one that changes the plant alone (another model, a payload, scales), with
    no delays, noise or torque limit."""
    ps = sc.plant
    return ps is None or (ps.force_delay == 0 and ps.position_delay == 0
                          and ps.force_noise_std == 0 and ps.torque_limit is None)


def _replay_make(replay: bool) -> str:
    """The Makefile's ``replay`` target (a refusal where the export holds no replay)."""
    if not replay:
        return ("replay:\n\t@echo 'this export holds no replay (fc_replay.c): README.md says "
                "why'; exit 1\n")
    return ("fc_replay: fc_replay.c fc_replay_data.h libforcectrl_fc.a fc_scenario.h\n"
            "\t$(CC) $(CFLAGS) $(TARGET_FLAGS) fc_replay.c libforcectrl_fc.a -lm -o $@\n\n"
            "replay: fc_replay\n\t./fc_replay\n")


def _board_make(board: str | None, replay: bool = True) -> str:
    """The Makefile's ``qemu`` target for ``board`` (a refusal without one, or without a
    replay)."""
    if board is not None and not replay:
        return ("\nqemu:\n\t@echo 'this export holds no replay (fc_replay.c): README.md says "
                "why'; exit 1\n")
    if board is None:
        return ("\nqemu:\n\t@echo 'exported with --board none: no board/ folder (forcectrl "
                "export-c ... --board mps2-an386)'; exit 1\n")
    return ("\n# Cortex-M4F on QEMU's mps2-an386 (board/: start-up and linker script): the replay"
            "\n# with newlib's semihosting (printf and exit reach the host)\n"
            "ARM_CC ?= arm-none-eabi-gcc\n"
            f"ARM_FLAGS ?= {' '.join(ARM_FLAGS)}\n"
            "QEMU ?= qemu-system-arm\n\n"
            "board/fc_replay.elf: fc_replay.c fc_replay_data.h fc_core.c fc_controller.c "
            "board/startup_m4.c board/mps2_an386.ld\n"
            "\t$(ARM_CC) $(ARM_FLAGS) -std=c99 --specs=rdimon.specs -T board/mps2_an386.ld -I. "
            "board/startup_m4.c fc_replay.c fc_core.c fc_controller.c -lm -o $@\n\n"
            "qemu: board/fc_replay.elf\n"
            "\t$(QEMU) -M mps2-an386 -nographic -semihosting-config enable=on,target=native "
            "-kernel board/fc_replay.elf > board/qemu.log; status=$$?; cat board/qemu.log; "
            "test $$status -eq 0 && grep -q 'within tolerance' board/qemu.log\n")


def _check_bounds(sc: Scenario, u_max: float | None, f_max: float | None,
                  torque_side: str = "joint") -> tuple[float, float]:
    du, df = default_bounds(sc, torque_side)
    u_max, f_max = (du if u_max is None else u_max), (df if f_max is None else f_max)
    for name, v in (("u_max", u_max), ("f_max", f_max)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    return u_max, f_max


def export_c(scenario: Scenario | str | Path, out: str | Path, real: str = "double",
             progress: bool | Callable | None = None,
             force: bool = False, u_max: float | None = None,
             f_max: float | None = None, board: str | None = "auto",
             torque_side: str = "joint") -> ExportResult:
    """Write the board folder for ``scenario`` (see the module docstring).

    Parameters
    ----------
    scenario : Scenario, str or Path
        The scenario whose robot, force law, tooth timing and parameters are exported.
    out : str or Path
        Target folder; replaced as a whole only when everything was written.
    real : {"double", "float"}
        Floating-point type of the generated code (``float`` for single-precision FPUs).
    progress : bool or callable, optional
        The package's progress protocol (:mod:`forcectrl.io.progress`): told
        ``(stage, 4, message)`` at each of the four stages (building the step, simulating
        the replay, generating C, measuring the code size).
    force : bool
        Write into a folder that holds files of someone else's, beside them (nothing is
        deleted; see :mod:`forcectrl.io.outputs`).
    u_max, f_max : float, optional
        Bounds of ``fc_params`` in ``FC_SCENARIO_PARAMS_INIT``: ``fc_step`` refuses a
        sample whose torque exceeds ``u_max`` (N m) or whose force reading exceeds ``f_max``
        (N) in magnitude. Defaults: :func:`default_bounds`.
    board : {"auto", "none", "mps2-an386"}
        The harness in ``board/`` (:func:`resolve_board`): start-up code and linker script of
        a Cortex-M4F, and ``make qemu`` to run the replay on it under QEMU.
    torque_side : {"joint", "motor"}
        What ``fc_outputs.u`` holds: joint torques, or the motors' ``tau_m = R^-T tau`` of
        an arm behind a transmission (:func:`motor_torque_map`).

    Raises
    ------
    forcectrl.io.outputs.OutputError
        If ``out`` cannot be used; checked before anything is built.
    ValueError
        For ``torque_side`` ``motor`` on an arm without a transmission, or a bad bound.
    """
    # longer than 80 lines with its docstring (the body is 40): the stages in the order they
    # run, each a call of its own helper
    if real not in REALS:
        raise ValueError(f"real must be one of {REALS}, got {real!r}")
    board = resolve_board(board)
    say = _stages(progress, 4)
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    model = sc.model
    to_motor = motor_torque_map(model, torque_side)
    u_max, f_max = _check_bounds(sc, u_max, f_max, torque_side)
    source = (scenario_file(scenario) if not isinstance(scenario, Scenario)
              else Path(sc.source) if Path(sc.source).is_file() else None)
    plan = plan_output(out, force=force, inputs=[source, model.folder])
    say(f"building the {sc.gains.law} step of {sc.robot} with references")
    step = reference_controller_step(model, sc.gains.law, sc.force, name="fc_core",
                                     orientation=sc.orientation, axes=sc.force_axes.mode,
                                     dynamics=sc.dynamics,
                                     theta0=model.parameters.values if sc.dynamics else None)
    if to_motor is not None:
        step = _on_the_motors(step, to_motor)
    flops = int(step.n_instructions() - step.nnz_in() - step.nnz_out())
    say("simulating the scenario for the replay")
    replay, replay_text = _replay_header(sc, real, to_motor)
    if replay is None:
        say(replay_text, next_stage=False)
    fields = _fields(sc, model, step, real, flops, u_max, f_max, board, replay_text,
                     replay is not None, torque_side)
    measured: dict[str, dict[str, int] | None] = {"sizes": None}

    def fill(tmp: Path) -> None:
        _write_sources(tmp, step, real, replay, board, say)
        for name in ("fc_config.h", "fc_scenario.h", "Makefile", "CMakeLists.txt"):
            text = Template((TEMPLATES / f"{name}.in").read_text()).substitute(fields)
            (tmp / name).write_text(text)
        say("measuring Cortex-M4F code size")
        measured["sizes"] = sizes = arm_sizes(tmp)
        fields["sizes"] = _size_text(sizes)
        (tmp / "README.md").write_text(
            Template((TEMPLATES / "README.md.in").read_text()).substitute(fields))
        _write_manifest(tmp, sc, model, real, flops, sizes, board, replay is not None,
                        torque_side)

    files = tuple(write_folder(plan, fill))
    return ExportResult(plan.path, real, flops, files, measured["sizes"])


def _stages(progress: bool | Callable | None, total: int) -> Callable[..., None]:
    """``say(message, next_stage=True)``: the progress protocol told ``(stage, total,
    message)``, the stage counted up unless the message belongs to the current one."""
    tell, stage = as_progress(progress, "export-c", "stage"), [0]

    def say(message: str, next_stage: bool = True) -> None:
        stage[0] += next_stage
        tell(stage[0], total, message)

    return say


def _on_the_motors(step: ca.Function, to_motor: np.ndarray) -> ca.Function:
    """The step with its torque output (the first) taken to the motors, ``R^-T u``."""
    sym = step.sx_in() if step.is_a("SXFunction") else step.mx_in()
    out = step.call(sym)
    out[0] = ca.mtimes(ca.DM(to_motor), out[0])
    return ca.Function(step.name(), sym, out, step.name_in(), step.name_out())


def _fields(sc: Scenario, model, step: ca.Function, real: str, flops: int, u_max: float,
            f_max: float, board: str | None, replay: str, has_replay: bool,
            torque_side: str = "joint") -> dict:
    """The template fields of an export (texts from outside escaped by one rule)."""
    fields = {
        "robot": model.name, "law": sc.gains.law, "real": real, "scenario": sc.name,
        "n": model.n, "n_state": (N_STATE + 2 + force_axes_state(sc.force_axes.mode)
                                  + dynamics_state_size(sc.dynamics, model.n)),
        "dynamics": int(sc.dynamics is not None),
        "dynamics_law": sc.dynamics.law if sc.dynamics is not None else "none",
        "n_theta": PER_JOINT * model.n if sc.dynamics is not None else 1,
        "theta_dyn_index": N_STATE + 2 + force_axes_state(sc.force_axes.mode),
        "n_params": step.size1_in(4), "normal_index": N_STATE + 2,
        "axes": sc.force_axes.mode, "axes_id": FORCE_AXES.index(sc.force_axes.mode),
        "theta_index": 9, "tc_index": N_STATE, "k_index": N_STATE + 1, "flops": flops,
        "orientation": sc.orientation, "m": sc.m,
        "orientation_id": ORIENTATIONS.index(sc.orientation),
        "init": _scenario_init(sc, real, u_max, f_max), "teeth": sc.force.teeth,
        "q0": "{ " + ", ".join(_c_number(x, real) for x in sc.q0) + " }",
        "law_id": {"regulation": 0, "known_stiffness": 1, "adaptive": 2}[sc.gains.law],
        "u_max": f"{u_max:g}", "f_max": f"{f_max:g}",
        "real_bytes": 4 if real == "float" else 8,
        "rise": sc.force.rise, "hold": sc.force.hold, "fall": sc.force.fall,
        "rest": sc.force.rest, "arm_flags": " ".join(ARM_FLAGS),
        "board_make": _board_make(board, has_replay), "board": board or "none",
        "replay_make": _replay_make(has_replay),
        "tolerance": f"{replay_tolerance(sc, real):g}",
        "replay": replay, "torque_side": torque_side,
        "torque_side_id": TORQUE_SIDES.index(torque_side),
    }
    # every text from outside (names, paths) goes through the one escaping rule
    fields.update({k: code_text(str(fields[k])) for k in _TEXT_FIELDS})
    return fields


def _write_sources(tmp: Path, step: ca.Function, real: str, replay: str | None,
                   board: str | None, say: Callable[[str], None]) -> None:
    """The generated step, the hand-written API and example, the replay and the board."""
    say(f"generating C ({real})")
    cg = ca.CodeGenerator("fc_core.c", {"with_header": True, "casadi_real": real,
                                        "casadi_int": "int", "verbose": False})
    cg.add(step)
    cg.generate(str(tmp) + "/")
    if real == "float":
        src = tmp / "fc_core.c"
        src.write_text(_single_precision_math(src.read_text()))
    for name in ("fc_controller.h", "fc_controller.c", "fc_example.c") + (
            ("fc_math.h",) if real == "float" else ()):
        shutil.copyfile(TEMPLATES / name, tmp / name)
    if replay is not None:
        shutil.copyfile(TEMPLATES / "fc_replay.c", tmp / "fc_replay.c")
        (tmp / "fc_replay_data.h").write_text(replay)
    if board is not None:
        (tmp / "board").mkdir()
        for f in sorted(BOARDS[board].iterdir()):
            shutil.copyfile(f, tmp / "board" / f.name)


def _size_text(sizes: dict[str, int] | None) -> str:
    if not sizes:
        return "not measured (arm-none-eabi-gcc not installed); run `make size`"
    return ("text {text} B, data {data} B, bss {bss} B (fc_core.o + fc_controller.o, "
            "arm-none-eabi-gcc " + " ".join(ARM_FLAGS) + "); stack of one fc_step "
            "{stack} B plus libm leaf calls (gcc -fstack-usage)").format(**sizes)


def _write_manifest(tmp: Path, sc: Scenario, model, real: str, flops: int,
                    sizes: dict[str, int] | None, board: str | None, replay: bool,
                    torque_side: str = "joint") -> None:
    files = sorted(p.relative_to(tmp).as_posix() for p in tmp.rglob("*")
                   if p.is_file() and p.name != MARKER)
    manifest = {
        "scenario": sc.name, "robot": sc.robot, "law": sc.gains.law, "real": real,
        "dynamics": sc.dynamics.law if sc.dynamics is not None else None,
        "n": model.n, "orientation": sc.orientation, "force_axes": sc.force_axes.mode,
        "flops": flops, "sizes_cortex_m4f": sizes, "board": board, "torque_side": torque_side,
        "replay_tolerance": replay_tolerance(sc, real) if replay else None,
        "inputs": {"scenario_sha256": _scenario_sha(sc),
                   "model_manifest_sha256": _sha256(model.folder / "manifest.json"),
                   "casadi_version": ca.__version__},
        "files": {name: _sha256(tmp / name) for name in files},
    }
    (tmp / "manifest.json").write_text(json.dumps(seal(manifest), indent=2,
                                                  sort_keys=True) + "\n")


@dataclass(frozen=True)
class ReplayCheck:
    """What :func:`check_export` measured."""

    samples: int
    """Samples replayed."""
    worst: float
    """The worst torque difference relative to the run's largest torque: max over samples
    and joints of |u - u_sim| over max |u_sim|."""
    worst_abs: float
    """The worst torque difference (N m)."""
    scale: float
    """The run's largest torque max |u_sim| (N m)."""
    tolerance: float
    """The bound (:data:`REPLAY_TOLERANCE`)."""
    line: str
    """The replay's own report."""

    @property
    def ok(self) -> bool:
        """Within the tolerance."""
        return self.worst <= self.tolerance


def check_export(folder: str | Path) -> ReplayCheck:
    """Build an export's replay (``fc_replay.c``) with the host's C compiler in a temporary
    folder, run it, and read its report: the scenario's simulated readings through
    ``fc_step`` against the simulation's torques.

    Raises
    ------
    RuntimeError
        Without a replay in the folder, a C compiler, or when the build or the run fails.
    """
    folder = Path(folder)
    if not (folder / "fc_replay.c").is_file() or not (folder / "fc_replay_data.h").is_file():
        raise RuntimeError(f"{folder} holds no replay (fc_replay.c, fc_replay_data.h): its "
                           f"README says why (a plant section, or a run that stopped)")
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler (cc) to build the replay with")
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "fc_replay"
        build = subprocess.run([cc, "-std=c99", "-O2", "-I", str(folder),
                                str(folder / "fc_replay.c"), str(folder / "fc_core.c"),
                                str(folder / "fc_controller.c"), "-lm", "-o", str(exe)],
                               capture_output=True, text=True, check=False)
        if build.returncode != 0:
            raise RuntimeError(f"the replay of {folder} does not build:\n{build.stderr[-2000:]}")
        run = subprocess.run([str(exe)], capture_output=True, text=True, check=False,
                             timeout=600)
    line = run.stdout.strip().splitlines()[-1] if run.stdout.strip() else ""
    m = re.search(r"fc_replay: (\d+) samples, worst torque difference (\S+) N m at sample "
                  r"\d+, (\S+) of the largest torque (\S+) N m, tolerance (\S+):", line)
    if run.returncode == 2 or m is None:
        raise RuntimeError(f"the replay of {folder} failed: {line or run.stderr[-500:]}")
    return ReplayCheck(int(m.group(1)), float(m.group(3)), float(m.group(2)),
                       float(m.group(4)), float(m.group(5)), line)
