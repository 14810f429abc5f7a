"""Speed of the generated models against Pinocchio C++, in one program.

For each robot this prints the generation time (CPU), the operation count and form of every
generated function, and CPU ns per call of the generated C (gcc -O3 -march=native) beside
Pinocchio C++ (header-only, g++ -O3 -march=native, -DBOOST_FUSION_INVOKE_MAX_ARITY=12) timed
in the same process, function against algorithm:

==========  =========================================================================
generated   Pinocchio
==========  =========================================================================
B           crba
C           computeCoriolisMatrix
g           computeGeneralizedGravity
nle         nonLinearEffects
rnea        rnea
fd          aba
regressor   computeJointTorqueRegressor (ours has 13 columns per joint: Pinocchio's 10 plus
            rotor inertia, viscous and Coulomb friction)
regressor_  computeJointTorqueRegressor: Pinocchio has no Slotine-Li regressor
sl          Y(q, qd, qd_r, qdd_r), so its plain regressor stands beside ours
B+C+g       crba + computeCoriolisMatrix + computeGeneralizedGravity
terms       the above + computeJointJacobiansTimeVariation + frame placement, Jacobian and
            its time variation (p, J, Jdot of the tool)
==========  =========================================================================

Each figure is the best of 7 runs of many calls with changing inputs, on
``CLOCK_THREAD_CPUTIME_ID`` (the machine is shared), over ``--rounds`` runs of the program
(3). The Pinocchio program is kept in the user cache (``forcectrl-benchmarks``) under a
hash of its source and flags, so only the first run pays its build. Without the Pinocchio
headers (the ``pin`` wheel carries them) or a C++ compiler, the generated functions are
timed from Python through the same C loops, beside Pinocchio's Python calls.

For a robot generated from a URDF (the shipped ``ur5``, and ``panda_urdf``: example-robot-data's
Panda to its hand's tool point, fingers locked) Pinocchio's own URDF parser reads the same
file, reduced to the same chain, and the program is given that model. Without a C++
compiler the baseline is Pinocchio's Python calls.

Run from the repository top: ``python -m benchmarks.model [robot ...]`` (shipped robots,
``panda_urdf``, or test arms such as ``dense7``; default: all of them but the small test arms).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import platformdirs

from modelgen.emit import generate
from modelgen.spec import load_spec, shipped_robots, shipped_spec_path
from tests.helpers import TEST_SPECS, example_robot_data

FUNCS = ("terms", "B", "C", "g", "nle", "rnea", "fd", "regressor", "regressor_sl")
PIN = {"B": "crba(model, data, q)", "C": "computeCoriolisMatrix(model, data, q, v)",
       "g": "computeGeneralizedGravity(model, data, q)",
       "nle": "nonLinearEffects(model, data, q, v)", "rnea": "rnea(model, data, q, v, a)",
       "fd": "aba(model, data, q, v, a)",
       "regressor": "computeJointTorqueRegressor(model, data, q, v, a)",
       # Pinocchio has no Slotine-Li regressor (four inputs): its own regressor stands beside
       "regressor_sl": "computeJointTorqueRegressor(model, data, q, v, a)",
       "B+C+g": "crba(model, data, q); computeCoriolisMatrix(model, data, q, v); "
                "computeGeneralizedGravity(model, data, q)",
       "terms": "crba(model, data, q); computeCoriolisMatrix(model, data, q, v); "
                "computeGeneralizedGravity(model, data, q); "
                "computeJointJacobiansTimeVariation(model, data, q, v); "
                "updateFramePlacements(model, data); "
                "getFrameJacobian(model, data, tool, LOCAL_WORLD_ALIGNED, Jf); "
                "getFrameJacobianTimeVariation(model, data, tool, LOCAL_WORLD_ALIGNED, dJf)"}
_DEFINES = ["-DNDEBUG", "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
            "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12"]

#: timing loop shared by both programs: best of 7 runs of `reps` calls, CPU time
_TIMING = r"""
#include <time.h>
static double cpu_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}
"""

#: per robot: the generated functions behind uniform entry points bench_<name>(reps, q0, v0)
_GEN = r"""#define _POSIX_C_SOURCE 199309L
%(timing)s
#include "%(robot)s_model.h"
#define N %(n)d
#define NRES %(nres)d
static double qq[N], vv[N], aa[N], out[NRES][N * 13 * N > 1024 ? N * 13 * N : 1024],
    w[1 << 16], sink;
static casadi_int iw[1 << 12];
static void inputs(long r, const double *q0, const double *v0) {
    int i;
    for (i = 0; i < N; ++i) {
        qq[i] = q0[i] + 1e-7 * r; vv[i] = v0[i] - 1e-7 * r; aa[i] = 0.3 - 0.1 * i;
    }
}
#define BENCH(NAME, BODY) double bench_##NAME(long reps, const double *q0, const double *v0) { \
    double best = 1e30; int run; long r; \
    for (run = 0; run < 7; ++run) { double t0 = cpu_s(), dt; \
        for (r = 0; r < reps; ++r) { const double *arg[4] = {qq, vv, aa, aa}; \
            double *res[NRES]; int k; for (k = 0; k < NRES; ++k) res[k] = out[k]; \
            inputs(r, q0, v0); BODY; sink += out[0][0]; } \
        dt = (cpu_s() - t0) / reps; if (dt < best) best = dt; } \
    return 1e9 * best; }
%(benches)s
double bench_sink(void) { return sink; }
"""

#: once per run: Pinocchio C++, reading the model from a file, and the generated library
_PIN = r"""
#include <cstdio>
#include <dlfcn.h>
#include <fstream>
#include <string>
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/regressor.hpp>
extern "C" {
%(timing)s
}
using namespace pinocchio;
int main(int argc, char **argv) {
    std::ifstream in(argv[1]);
    int n; long reps; in >> n >> reps;
    Model model; Eigen::Vector3d g; in >> g[0] >> g[1] >> g[2]; model.gravity.linear(g);
    Eigen::VectorXd arm(n), q0(n), v0(n);
    for (int j = 0; j < n; ++j) {
        int kind, parent; Eigen::Matrix3d R, I; Eigen::Vector3d p, c, ax; double m;
        in >> kind >> parent >> ax[0] >> ax[1] >> ax[2];
        for (int k = 0; k < 9; ++k) in >> R(k / 3, k %% 3);
        for (int k = 0; k < 3; ++k) in >> p[k];
        in >> m;
        for (int k = 0; k < 3; ++k) in >> c[k];
        for (int k = 0; k < 9; ++k) in >> I(k / 3, k %% 3);
        in >> arm[j];
        std::string name = "j" + std::to_string(j);
        // the joint types Pinocchio's URDF parser makes: about/along z, x, y or any axis
        JointIndex id = 0; SE3 M(R, p);
        switch (kind) {
            case 0: id = model.addJoint(parent, JointModelRZ(), M, name); break;
            case 1: id = model.addJoint(parent, JointModelPZ(), M, name); break;
            case 2: id = model.addJoint(parent, JointModelRX(), M, name); break;
            case 3: id = model.addJoint(parent, JointModelRY(), M, name); break;
            case 4: id = model.addJoint(parent, JointModelPX(), M, name); break;
            case 5: id = model.addJoint(parent, JointModelPY(), M, name); break;
            case 6: id = model.addJoint(parent, JointModelRevoluteUnaligned(ax), M, name); break;
            default: id = model.addJoint(parent, JointModelPrismaticUnaligned(ax), M, name);
        }
        model.appendBodyToJoint(id, Inertia(m, c, I), SE3::Identity());
    }
    model.armature = arm;
    { int parent; Eigen::Matrix3d R; Eigen::Vector3d p; in >> parent;
      for (int k = 0; k < 9; ++k) in >> R(k / 3, k %% 3);
      for (int k = 0; k < 3; ++k) in >> p[k];
      model.addFrame(Frame("tool", parent, 0, SE3(R, p), OP_FRAME)); }
    for (int k = 0; k < n; ++k) in >> q0[k];
    for (int k = 0; k < n; ++k) in >> v0[k];
    FrameIndex tool = model.getFrameId("tool");
    Data data(model);
    Eigen::VectorXd q(n), v(n), a(n);
    Data::Matrix6x Jf = Data::Matrix6x::Zero(6, n), dJf = Jf;
    double sink = 0;
    void *lib = dlopen(argv[2], RTLD_NOW);
    if (!lib) { std::printf("dlopen failed: %%s\n", dlerror()); return 1; }
    const char *names[] = {%(names)s};
    for (const char *name : names) {
        typedef double (*bench_t)(long, const double *, const double *);
        bench_t f = (bench_t)dlsym(lib, ("bench_" + std::string(name)).c_str());
        std::printf("gen %%s %%.1f\n", name, f(reps, q0.data(), v0.data()));
    }
%(pin_calls)s
    std::printf("sink %%g\n", sink);
    return 0;
}
"""


def _gen_benches(robot: str) -> str:
    nargs = {"terms": 2, "B": 1, "C": 2, "g": 1, "nle": 2, "rnea": 3, "fd": 3, "regressor": 3,
             "regressor_sl": 4}
    out = [f"BENCH({f}, {robot}_{f}(arg, res, iw, w, 0))" for f in FUNCS if f in nargs]
    out.append(f"BENCH(BCg, {robot}_B(arg, res, iw, w, 0); res[0] = out[1];"
               f" {robot}_C(arg, res, iw, w, 0); res[0] = out[2]; {robot}_g(arg, res, iw, w, 0))")
    return "\n".join(out)


def _pin_call(name: str, expr: str) -> str:
    return (f"    {{ double best = 1e30;\n"
            f"      for (int run = 0; run < 7; ++run) {{ double t0 = cpu_s();\n"
            f"        for (long r = 0; r < reps; ++r) {{ for (int i = 0; i < n; ++i) {{"
            f" q[i] = q0[i] + 1e-7 * r; v[i] = v0[i] - 1e-7 * r; a[i] = 0.3 - 0.1 * i; }}\n"
            f"          {expr}; sink += data.M(0, 0); }}\n"
            f"        double dt = (cpu_s() - t0) / reps; if (dt < best) best = dt; }}\n"
            f"      std::printf(\"pin {name} %.1f\\n\", 1e9 * best); }}\n")


_KINDS = {"JointModelRZ": 0, "JointModelPZ": 1, "JointModelRX": 2, "JointModelRY": 3,
          "JointModelPX": 4, "JointModelPY": 5, "JointModelRevoluteUnaligned": 6,
          "JointModelPrismaticUnaligned": 7}


def _model_file(m, frame_id: int, reps: int) -> str:
    """A Pinocchio model (tests/pinocchio_ref.py's of a DH spec, or Pinocchio's own of a URDF)
    as numbers for the program: joints, placements, inertias, armature, the tool frame."""

    def nums(a) -> str:
        return " ".join(repr(float(x)) for x in np.asarray(a).ravel())

    n = m.nv
    lines = [f"{n} {reps}", nums(m.gravity.linear)]
    for j in range(1, m.njoints):
        M, inertia, jm = m.jointPlacements[j], m.inertias[j], m.joints[j]
        kind = _KINDS.get(jm.shortname())
        if kind is None:
            raise SystemExit(f"the benchmark's Pinocchio program has no {jm.shortname()}")
        axis = jm.extract().axis if kind >= 6 else np.zeros(3)
        lines.append(f"{kind} {m.parents[j]} {nums(axis)} {nums(M.rotation)} "
                     f"{nums(M.translation)} {float(inertia.mass)!r} {nums(inertia.lever)} "
                     f"{nums(inertia.inertia)} {float(m.armature[j - 1])!r}")
    fr = m.frames[frame_id]
    lines.append(f"{fr.parentJoint} {nums(fr.placement.rotation)} {nums(fr.placement.translation)}")
    lines.append(nums([0.3 + 0.17 * i for i in range(n)]))
    lines.append(nums([0.5 - 0.11 * i for i in range(n)]))
    return "\n".join(lines) + "\n"


def _pinocchio_model(robot: str, chain):
    """Pinocchio's model of a robot and its tool frame: for a URDF robot, Pinocchio's own
    URDF parser on the same file, reduced to the same chain; for a DH spec, the reference
    model of tests/pinocchio_ref.py."""

    from tests.pinocchio_ref import PinocchioArm, urdf_model

    if chain.front_end == "urdf":
        model = urdf_model(chain)
        return model, model.getFrameId(chain.info["tip"])

    arm = PinocchioArm(_spec(robot))
    return arm.model, arm.frame_id


def _pin_python(model, frame_id: int, reps: int) -> dict[str, float]:
    """ns per call of Pinocchio's Python bindings (the baseline without a C++ compiler)."""
    import pinocchio as pin

    data, n = model.createData(), model.nv
    q0 = np.array([0.3 + 0.17 * i for i in range(n)])
    v0 = np.array([0.5 - 0.11 * i for i in range(n)])
    a = np.array([0.3 - 0.1 * i for i in range(n)])
    calls = {"B": lambda q, v: pin.crba(model, data, q),
             "C": lambda q, v: pin.computeCoriolisMatrix(model, data, q, v),
             "g": lambda q, v: pin.computeGeneralizedGravity(model, data, q),
             "nle": lambda q, v: pin.nonLinearEffects(model, data, q, v),
             "rnea": lambda q, v: pin.rnea(model, data, q, v, a),
             "fd": lambda q, v: pin.aba(model, data, q, v, a),
             "regressor": lambda q, v: pin.computeJointTorqueRegressor(model, data, q, v, a)}
    calls["regressor_sl"] = calls["regressor"]  # Pinocchio has no Slotine-Li regressor
    calls["B+C+g"] = lambda q, v: (calls["B"](q, v), calls["C"](q, v), calls["g"](q, v))

    def terms(q, v):
        calls["B+C+g"](q, v)
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        pin.updateFramePlacements(model, data)
        pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
        pin.getFrameJacobianTimeVariation(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)

    calls["terms"] = terms
    out = {}
    count = max(reps // 20, 100)
    for name, f in calls.items():
        best = np.inf
        for _ in range(5):
            t0 = time.thread_time()
            for r in range(count):
                f(q0 + 1e-7 * r, v0 - 1e-7 * r)
            best = min(best, (time.thread_time() - t0) / count)
        out[name] = 1e9 * best
    return out


def _headers() -> tuple[Path, Path] | None:
    """Pinocchio/Boost (the pin wheel's cmeel prefix) and Eigen (CasADi's copy) include dirs."""
    try:
        import casadi
        import pinocchio
    except ImportError:
        return None
    eigen = Path(casadi.__file__).parent / "include" / "eigen3"
    for parent in Path(pinocchio.__file__).resolve().parents:
        inc = parent / "include"
        if (inc / "pinocchio" / "algorithm" / "rnea.hpp").is_file() and (eigen / "Eigen").is_dir():
            return inc, eigen
    return None


_NAMES = (*FUNCS, "BCg")


def build_pinocchio(work: Path) -> tuple[Path | None, bool]:
    """The Pinocchio C++ program, and whether it was built now (header-only Pinocchio takes
    minutes, so the program is kept in the user cache under a hash of its source and flags
    and rebuilt only when they change)."""
    headers = _headers()
    if headers is None or shutil.which("g++") is None:
        return None, False
    source = _PIN % {"timing": _TIMING, "names": ", ".join(f'"{k}"' for k in _NAMES),
                     "pin_calls": "".join(_pin_call(k, v) for k, v in PIN.items())}
    flags = ["-O3", "-march=native", "-std=c++17", "-w", *_DEFINES,
             f"-I{headers[0]}", f"-isystem{headers[1]}"]
    key = hashlib.sha256("\0".join([source, *flags]).encode()).hexdigest()[:16]
    kept = Path(platformdirs.user_cache_dir("forcectrl-benchmarks")) / f"pin-{key}"
    if kept.is_file() and os.access(kept, os.X_OK):
        return kept, False
    src = work / "pin.cpp"
    src.write_text(source)
    exe = work / "pin"
    subprocess.run(["g++", *flags, str(src), "-o", str(exe), "-ldl"], check=True)
    try:
        kept.parent.mkdir(parents=True, exist_ok=True)
        tmp = kept.with_name(f".{kept.name}.{os.getpid()}")
        shutil.copy2(exe, tmp)
        os.replace(tmp, kept)
    except OSError:
        pass  # an unwritable cache only costs the next run the build
    return exe, True


def bench(robot: str, chain, folder: Path, work: Path, reps: int, pin_exe: Path | None,
          rounds: int = 3) -> dict[str, dict[str, float]]:
    """{"gen": {fn: ns}, "pin": {algorithm: ns}}, both timed in one process, best of
    ``rounds`` runs of that process; without the Pinocchio program, "pin" holds Pinocchio's
    Python calls (timed here) and "gen" stays empty."""
    name = chain.name
    nres = max(len(m["outputs"]) for m in json.loads(
        (folder / "manifest.json").read_text())["functions"].values())
    (work / "gen.c").write_text(_GEN % {"timing": _TIMING, "robot": name, "n": chain.n,
                                        "nres": nres, "benches": _gen_benches(name)})
    lib = work / "gen.so"
    subprocess.run(["gcc", "-O3", "-march=native", "-fPIC", "-shared", f"-I{folder}",
                    str(work / "gen.c"), str(folder / f"{name}_model.c"), "-o", str(lib),
                    "-lm"], check=True)
    res: dict[str, dict[str, float]] = {"gen": {}, "pin": {}}
    try:
        model, frame_id = _pinocchio_model(robot, chain)
    except ImportError:
        return res
    if pin_exe is None:
        res["pin"] = _pin_python(model, frame_id, reps)
        res["gen"] = _gen_python(lib, chain.n, reps)
        return res
    (work / "model.txt").write_text(_model_file(model, frame_id, reps))
    for _ in range(rounds):  # the best of each over whole rounds: load spikes hit one round
        out = subprocess.run([str(pin_exe), str(work / "model.txt"), str(lib)], check=True,
                             capture_output=True, text=True).stdout
        for line in out.splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[0] in res:
                key = parts[1].replace("BCg", "B+C+g")
                res[parts[0]][key] = min(float(parts[2]), res[parts[0]].get(key, np.inf))
    return res


def _gen_python(lib: Path, n: int, reps: int) -> dict[str, float]:
    """ns per call of the generated C, through the same timing loops, called from here."""
    import ctypes

    so = ctypes.CDLL(str(lib))
    vec = ctypes.c_double * n
    q0, v0 = vec(*[0.3 + 0.17 * i for i in range(n)]), vec(*[0.5 - 0.11 * i for i in range(n)])
    out = {}
    for name in _NAMES:
        f = getattr(so, f"bench_{name}")
        f.restype, f.argtypes = ctypes.c_double, [ctypes.c_long, vec, vec]
        out[name.replace("BCg", "B+C+g")] = float(f(reps, q0, v0))
    return out


#: robots from a URDF that are not shipped: (example-robot-data file, tip, model name)
URDF_ROBOTS = {"panda_urdf": ("panda_description/urdf/panda.urdf", "panda_hand_tcp")}


def _chain(robot: str):
    """The chain of a shipped robot (DH or URDF), a test arm, or a URDF_ROBOTS entry."""
    from modelgen.robot import load_robot

    if robot in URDF_ROBOTS:
        rel, tip = URDF_ROBOTS[robot]
        return load_robot(example_robot_data(rel), tip=tip, name=robot)
    if robot in TEST_SPECS:
        return load_robot(TEST_SPECS[robot])
    return load_robot(shipped_spec_path(robot))


def _spec(robot: str):
    return load_spec(TEST_SPECS[robot] if robot in TEST_SPECS else shipped_spec_path(robot))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robots", nargs="*",
                        default=[*shipped_robots(), *URDF_ROBOTS, "dense6", "dense7"])
    parser.add_argument("--reps", type=int, default=20000, help="calls per timing run")
    parser.add_argument("--python-baseline", action="store_true",
                        help="time Pinocchio's Python calls even where its C++ can be built")
    parser.add_argument("--rounds", type=int, default=3,
                        help="runs of the timing program; each figure is the best of all")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as root:
        root = Path(root)
        t0 = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
        pin_exe, fresh = (None, False) if args.python_baseline else build_pinocchio(root)
        built = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - t0
        state = (f"built (g++ {built:.0f} s CPU)" if fresh else f"reused ({pin_exe})"
                 ) if pin_exe else "not available"
        print(f"Pinocchio C++ {state}", flush=True)
        for robot in args.robots:
            t0 = time.process_time()
            spec = _chain(robot)
            tmp = root / robot
            tmp.mkdir()
            res = generate(spec, tmp / robot)
            gen_s = time.process_time() - t0
            forms = {k: v["form"] for k, v in json.loads(
                (tmp / robot / "manifest.json").read_text())["functions"].items()}
            origin = "URDF" if spec.front_end == "urdf" else "DH"
            print(f"== {robot} ({spec.n} joints, {origin}): generation {gen_s:.1f} s CPU",
                  flush=True)
            print("  ops:  " + "  ".join(f"{k}={res.op_counts[k]} ({forms[k][:3]})"
                                         for k in FUNCS), flush=True)
            times = bench(robot, spec, tmp / robot, tmp, args.reps, pin_exe, args.rounds)
            baseline = "Pinocchio C++" if pin_exe else "Pinocchio Python"
            for name in (*FUNCS, "B+C+g"):
                ours, theirs = times["gen"].get(name), times["pin"].get(name)
                ratio = f"  ratio {ours / theirs:.2f}" if ours and theirs else ""
                pin = f"{theirs:8.0f}" if theirs else "       -"
                mine = f"{ours:8.0f}" if ours else "       -"
                print(f"  {name:<6} generated {mine} ns   {baseline} {pin} ns{ratio}")
            sys.stdout.flush()


if __name__ == "__main__":
    main()
