"""Motors behind gears and a coupled wrist (issue 36, items 1-2 in part): the spec's
``transmission`` section, the model's B, rnea and friction against an independent reference
(Pinocchio's rnea and crba of the arm without it, plus ``R^T (I_m R qdd + f_m(R qd))``
written here), the regressor's motor columns and base parameters against the SVD rank of
the stacked regressor, an uncoupled transmission against the same joints' reflected
parameters, the refusals, and the runs."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pinocchio as pin
import pytest
import yaml

from forcectrl import load_model, simulate
from forcectrl.closedloop.scenario import ScenarioError, load_scenario
from modelgen.cli import main as modelgen_main
from modelgen.spec import load_spec, shipped_spec_path
from tests.pinocchio_ref import PinocchioArm

RATIOS = [-62.6, 107.8, -53.7, 76.0, 71.9, 76.7]
MOTOR = {"motor_inertia": [2e-4, 2e-4, 2e-4, 3.3e-5, 3.3e-5, 3.3e-5],
         "motor_viscous": [1.5e-3, 8e-4, 1.4e-3, 7e-5, 8e-5, 4e-5],
         "motor_coulomb": [0.04, 0.07, 0.03, 0.01, 0.01, 0.004]}
#: a coupled wrist: motor 6 turns joints 5 and 6, q_m6 = 76.7 (q5 + q6)
COUPLING = [{"motor": 6, "joint": 5, "ratio": 76.7}]


def _generate(root, name, transmission, edit=None):
    from modelgen.emit import generate
    from modelgen.robot import load_robot

    doc = yaml.safe_load(shipped_spec_path("puma560").read_text())
    doc["name"] = name
    if transmission is not None:
        doc["transmission"] = transmission
    if edit is not None:
        edit(doc)
    spec = root / f"{name}.yaml"
    spec.write_text(yaml.safe_dump(doc))
    generate(load_robot(spec), root / name)
    return root / name, spec


@pytest.fixture(scope="module")
def coupled(tmp_path_factory):
    root = tmp_path_factory.mktemp("tx")
    return _generate(root, "puma_tx", {"ratios": RATIOS, "coupling": COUPLING, **MOTOR})


def _R():
    R = np.diag(RATIOS)
    R[5, 4] += 76.7
    return R


def _states(n, count=6, seed=0):
    rng = np.random.default_rng(seed)
    return [tuple(rng.uniform(-2, 2, n) for _ in range(3)) for _ in range(count)]


def test_coupled_model_against_pinocchio_plus_the_motors(coupled):
    folder, spec_path = coupled
    m, spec = load_model(folder), load_spec(spec_path)
    arm = PinocchioArm(spec)  # the arm without its transmission
    pm, pd = arm.model, arm.data
    R = _R()
    Im, fv, fc = (np.array(MOTOR[k]) for k in ("motor_inertia", "motor_viscous",
                                                "motor_coulomb"))
    vm = np.abs(np.diag(R)) * np.array([j.coulomb_velocity for j in spec.joints])
    for q, qd, qdd in _states(m.n):
        joint = np.array([j.viscous * qd[i] + j.coulomb * np.tanh(qd[i] / j.coulomb_velocity)
                          for i, j in enumerate(spec.joints)])
        w = R @ qd
        ref = (pin.rnea(pm, pd, q, qd, qdd) + joint + R.T @ (Im * (R @ qdd))
               + R.T @ (fv * w + fc * np.tanh(w / vm)))
        got = m.rnea(q, qd, qdd) + m.friction(qd)
        scale = np.abs(ref).max()
        assert np.abs(got - ref).max() <= 1e-10 * scale
        B = pin.crba(pm, pd, q)
        B = np.triu(B) + np.triu(B, 1).T + R.T @ np.diag(Im) @ R
        assert np.abs(m.B(q) - B).max() <= 1e-10 * np.abs(B).max()
        assert B[4, 5] != pytest.approx(pin.crba(pm, pd, q)[4, 5])  # the coupling is there
        # forward dynamics inverts it
        tau = got - m.friction(qd)
        assert np.abs(m.fd(q, qd, tau) - qdd).max() <= 1e-8 * max(1.0, np.abs(qdd).max())
        # the regressor with the motors' columns
        Y = m.regressor(q, qd, qdd)
        assert Y.shape == (6, 13 * 6 + 3 * 6)
        assert np.abs(Y @ m.parameters.values - ref).max() <= 1e-10 * scale
        Ysl = m.regressor_sl(q, qd, qd, qdd)
        assert np.abs(Ysl @ m.parameters.values - ref).max() <= 1e-10 * scale
    assert m.parameters.names[-3:] == ["Im6", "fvm6", "fcm6"]


def test_base_parameters_of_a_coupled_wrist_are_the_svd_rank(coupled):
    """p_b equals the SVD rank of the stacked regressor; the Puma's 52 and the 3 columns
    of motor 6, whose inertia and friction the coupling keeps apart from the joints'."""
    m = load_model(coupled[0])
    rng = np.random.default_rng(3)
    W = np.vstack([m.regressor(rng.uniform(-np.pi, np.pi, 6), rng.normal(0, 1.5, 6),
                               rng.normal(0, 3, 6)) for _ in range(60)])
    W = W[:, np.linalg.norm(W, axis=0) > 0]
    W = W / np.linalg.norm(W, axis=0)
    sv = np.linalg.svd(W, compute_uv=False)
    rank = int(np.sum(sv > 1e-8 * sv[0]))
    assert len(m.base_parameters.names) == rank == 52 + 3
    assert {"Im6", "fvm6", "fcm6"} <= set(m.base_parameters.names) | {
        n.rstrip("R") for n in m.base_parameters.names}


def test_an_uncoupled_transmission_is_the_joints_reflected_parameters(tmp_path):
    """Without coupling a motor is its joint's: rotor inertia N^2 I_m, viscous N^2 fv_m,
    Coulomb |N| fc_m (the motor's velocity scale |N| v_c makes its tanh the joint's)."""
    geared, _ = _generate(tmp_path, "geared", {"ratios": RATIOS, **MOTOR})

    def reflect(doc):
        for i, j in enumerate(doc["joints"]):
            N = RATIOS[i]
            j["rotor_inertia"] = j.get("rotor_inertia", 0) + N * N * MOTOR["motor_inertia"][i]
            j["viscous"] = j.get("viscous", 0) + N * N * MOTOR["motor_viscous"][i]
            j["coulomb"] = j.get("coulomb", 0) + abs(N) * MOTOR["motor_coulomb"][i]

    direct, _ = _generate(tmp_path, "direct", None, reflect)
    a, b = load_model(geared), load_model(direct)
    for q, qd, qdd in _states(6):
        ta, tb = a.rnea(q, qd, qdd) + a.friction(qd), b.rnea(q, qd, qdd) + b.friction(qd)
        assert np.abs(ta - tb).max() <= 1e-11 * np.abs(tb).max()
    assert len(a.base_parameters.names) == len(b.base_parameters.names) == 52


@pytest.mark.parametrize("transmission, field, reason", [
    ({"ratios": [1, 1, 0, 1, 1, 1]}, "transmission.ratios[2]", "drives nothing"),
    ({"ratios": [1, 1, 1]}, "transmission.ratios", "list of 6 numbers"),
    ({"ratios": RATIOS, "coupling": [{"motor": 7, "joint": 5, "ratio": 2}]},
     "transmission.coupling[0].motor", "1 ... 6"),
    ({"ratios": [1, 1, 1, 1, 1, 1], "coupling": [{"motor": 1, "joint": 2, "ratio": 1},
                                                 {"motor": 2, "joint": 1, "ratio": 1}]},
     "transmission.coupling", "singular"),
    ({"ratios": RATIOS, "motor_inertia": [-1, 0, 0, 0, 0, 0]},
     "transmission.motor_inertia[0]", ">= 0"),
    ({"ratios": RATIOS, "gears": 1}, "transmission.gears", "unknown key"),
    ({"coupling": []}, "transmission.ratios", "missing required field"),
])
def test_a_bad_transmission_is_one_line_naming_the_field(transmission, field, reason,
                                                         tmp_path, capsys):
    doc = yaml.safe_load(shipped_spec_path("puma560").read_text())
    doc["transmission"] = transmission
    spec = tmp_path / "bad.yaml"
    spec.write_text(yaml.safe_dump(doc))
    assert modelgen_main(["validate", str(spec)]) == 2
    err = capsys.readouterr().err
    assert f"{field}: " in err and reason in err, err


def test_the_closed_loop_runs_on_the_coupled_arm_and_the_adaptation_refuses_it(coupled):
    sc = load_scenario("puma560_adaptive", {"robot": str(coupled[0]), "duration": 4.0})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate(sc)
    assert r.metrics["contact"] and r.metrics["tangential_max_error"] < 1e-4
    with pytest.raises(ScenarioError, match="transmission"):
        sc.with_overrides(**{"controller.dynamics": {"lambda": 50, "kd": 50}})


@pytest.fixture(scope="module")
def ur5_coupled(tmp_path_factory):
    """The UR5's URDF spec with a coupled wrist, generated once for the module."""
    from modelgen.emit import generate
    from modelgen.robot import load_robot

    root = tmp_path_factory.mktemp("ur5tx")
    doc = yaml.safe_load(shipped_spec_path("ur5").read_text())
    doc["name"] = "ur5_tx"
    doc["urdf"] = str(shipped_spec_path("ur5").parent / doc["urdf"])
    doc["transmission"] = {"ratios": RATIOS, "coupling": COUPLING, **MOTOR}
    spec = root / "ur5_tx.yaml"
    spec.write_text(yaml.safe_dump(doc))
    generate(load_robot(spec), root / "ur5_tx")
    return load_model(root / "ur5_tx")


def _motor_coulomb(qd):
    """The motors' Coulomb torque at the joints, R^T fc_m tanh(R qd / v_m), v_m the URDF's
    default velocity scale (0.01 rad/s at the joint) times |N|."""
    R = _R()
    w = R @ qd
    vm = np.abs(np.diag(R)) * 0.01
    return R.T @ (np.array(MOTOR["motor_coulomb"]) * np.tanh(w / vm))


def test_a_urdf_spec_takes_the_same_section(ur5_coupled):
    """The UR5's URDF spec with a coupled wrist: its model is the plain UR5's (itself
    checked against Pinocchio's URDF parser) plus the motors' terms written here."""
    m, plain = ur5_coupled, load_model("ur5")
    R = _R()
    Im, fv = (np.array(MOTOR[k]) for k in ("motor_inertia", "motor_viscous"))
    for q, qd, qdd in _states(6):
        ref = (plain.rnea(q, qd, qdd) + plain.friction(qd) + R.T @ (Im * (R @ qdd))
               + R.T @ (fv * (R @ qd)) + _motor_coulomb(qd))
        got = m.rnea(q, qd, qdd) + m.friction(qd)
        assert np.abs(got - ref).max() <= 1e-10 * np.abs(ref).max()
    assert "transmission" in m.manifest["parameters"]["standard"]


def _mujoco_with_motor_tendons():
    """The UR5 URDF in MuJoCo with one fixed tendon per motor: tendon i's length is row i
    of R (q_m = R q), its ``armature`` the motor's inertia and its ``damping`` the motor's
    viscous coefficient. MuJoCo adds ``armature J_t^T J_t`` to its mass matrix and
    ``-damping J_t^T (J_t qd)`` to its passive force: R^T diag(I_m) R and R^T f_v R qd,
    derived by MuJoCo from the tendons alone. (A tendon's ``frictionloss`` is a
    constraint, not a smooth Coulomb law, so the motors' Coulomb term is left out.)"""
    mujoco = pytest.importorskip("mujoco")
    import re

    text = (shipped_spec_path("ur5").parent / "ur5.urdf").read_text()
    text = re.sub(r"<(visual|collision)>.*?</\1>", "", text, flags=re.S)
    text = text.replace("</robot>", '<mujoco><compiler fusestatic="false" '
                                    'discardvisual="true"/></mujoco></robot>', 1)
    spec = mujoco.MjSpec.from_string(text)
    joints = [j.name for j in spec.joints]
    R = _R()
    for i in range(6):
        tendon = spec.add_tendon()
        tendon.name = f"motor{i + 1}"
        for j in np.flatnonzero(R[i]):
            tendon.wrap_joint(joints[j], float(R[i, j]))
        tendon.armature = MOTOR["motor_inertia"][i]
        tendon.damping = [MOTOR["motor_viscous"][i], 0.0, 0.0]
    return mujoco, spec.compile()


@pytest.mark.needs_mujoco
def test_the_coupled_model_against_mujoco_fixed_tendons(ur5_coupled):
    """The second reference: MuJoCo's inverse dynamics and mass matrix of the UR5 with the
    motors as fixed tendons, against the generated model of the same URDF with the same
    transmission, to 1e-10."""
    mujoco, mm = _mujoco_with_motor_tendons()
    d = mujoco.MjData(mm)
    m = ur5_coupled
    M = np.zeros((6, 6))
    for q, qd, qdd in _states(6, seed=5):
        d.qpos[:], d.qvel[:], d.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(mm, d)
        ref = d.qfrc_inverse + _motor_coulomb(qd)
        got = m.rnea(q, qd, qdd) + m.friction(qd)
        assert np.abs(got - ref).max() <= 1e-10 * np.abs(ref).max()
        mujoco.mj_fullM(mm, d, M)
        assert np.abs(m.B(q) - M).max() <= 1e-10 * np.abs(M).max()
        assert M[4, 5] != 0.0 and abs(M[4, 5] - load_model("ur5").B(q)[4, 5]) > 1e-3


@pytest.mark.slow
def test_a_coupled_wrist_is_identified_and_its_spec_regenerates(coupled, tmp_path, capsys):
    """A plant whose motors are 1.5 x the model's: identify (LMI) from its simulated log
    finds motor 6's parameters, which the coupling keeps apart, predicts another log better
    than the nominal model, and writes a spec whose transmission regenerates."""
    from forcectrl.cli.commands import main

    scaled = {k: [1.5 * x for x in v] for k, v in MOTOR.items()}
    plant, _ = _generate(tmp_path, "puma_tx_true", {"ratios": RATIOS, "coupling": COUPLING,
                                                    **scaled})
    model = str(coupled[0])
    for out, seed, iters in (("exc", 0, 5), ("val", 7, 0)):
        assert main(["excite", model, "--iterations", str(iters), "--seed", str(seed),
                     "--simulate", str(plant), "--noise", "0.002", "--out",
                     str(tmp_path / out), "--quiet"]) == 0
    assert main(["identify", model, str(tmp_path / "exc" / "log.csv"), "--validate",
                 str(tmp_path / "val" / "log.csv"), "--out", str(tmp_path / "idf"),
                 "--quiet"]) == 0
    capsys.readouterr()
    rep = json.loads((tmp_path / "idf" / "report.json").read_text())
    v = rep["validation"]
    assert v["relative_error"] < 0.5 * v["nominal_relative_error"]
    got = {p["name"]: (p["estimate"], p["prior"]) for p in rep["base_parameters"]}
    for k, kind in (("Im6", "motor_inertia"), ("fvm6", "motor_viscous"),
                    ("fcm6", "motor_coulomb")):
        est, prior = got[k]
        true = scaled[kind][5]  # from the prior (the model's) most of the way to the plant's
        assert abs(est - true) < 0.3 * abs(prior - true), (k, est, prior, true)
    doc = yaml.safe_load((tmp_path / "idf" / "identified.yaml").read_text())
    assert doc["transmission"]["coupling"] == COUPLING
    assert all(x >= 0 for k in MOTOR for x in doc["transmission"][k])
    assert modelgen_main(["generate", str(tmp_path / "idf" / "identified.yaml"), "--out",
                          str(tmp_path / "regen")]) == 0


def test_a_motor_side_log_identifies_as_its_joint_side_one(coupled, tmp_path, capsys):
    """--side motor: motor angles q_m = R q and torques tau_m = R^-T tau (as a drive logs
    them) come back to the joint side within a few ulps (R^-1 R q is not q bit for bit in
    floating point) and identify to the same parameters; an arm without a transmission
    refuses it."""
    from forcectrl.cli.commands import main
    from forcectrl.identification.excitation import write_csv
    from forcectrl.identification.logfile import Log, joint_side, read_log

    model = str(coupled[0])
    assert main(["excite", model, "--iterations", "0", "--simulate", model, "--noise",
                 "0.002", "--out", str(tmp_path / "exc"), "--quiet"]) == 0
    joint = read_log(tmp_path / "exc" / "log.csv", 6)
    R = _R()
    motor = Log(joint.t, joint.q @ R.T, np.linalg.solve(R.T, joint.tau.T).T)
    back = joint_side(motor, R)
    assert np.abs(back.q - joint.q).max() <= 4e-16 * np.abs(joint.q).max()
    assert np.abs(back.tau - joint.tau).max() <= 1e-14 * np.abs(joint.tau).max()
    cols = [f"q{i + 1}" for i in range(6)] + [f"tau{i + 1}" for i in range(6)]
    write_csv(tmp_path / "motor.csv", ["t", *cols], [motor.t, motor.q, motor.tau])
    for name, extra in (("j", []), ("m", ["--side", "motor"])):
        log = tmp_path / ("exc/log.csv" if name == "j" else "motor.csv")
        assert main(["identify", model, str(log), "--out", str(tmp_path / name), "--quiet",
                     *extra]) == 0
    a, b = (json.loads((tmp_path / k / "report.json").read_text()) for k in ("j", "m"))
    for pa, pb in zip(a["base_parameters"], b["base_parameters"], strict=True):
        assert pb["estimate"] == pytest.approx(pa["estimate"], rel=1e-6, abs=1e-12)
    capsys.readouterr()
    assert main(["identify", "puma560", str(tmp_path / "motor.csv"), "--side", "motor",
                 "--out", str(tmp_path / "x")]) == 2
    assert "needs a model with a transmission" in capsys.readouterr().err


def test_excite_writes_the_motor_side(coupled, tmp_path):
    """excite --side motor writes q_m = R q and tau_m = R^-T tau: identified with --side
    motor it gives the estimate of the joint-side files."""
    from forcectrl.cli.commands import main
    from forcectrl.identification.logfile import read_log

    model = str(coupled[0])
    for side in ("joint", "motor"):
        assert main(["excite", model, "--iterations", "0", "--simulate", model, "--noise",
                     "0", "--side", side, "--out", str(tmp_path / side), "--quiet"]) == 0
    j = read_log(tmp_path / "joint" / "log.csv", 6)
    mo = read_log(tmp_path / "motor" / "log.csv", 6)
    R = _R()
    np.testing.assert_allclose(mo.q, j.q @ R.T, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(mo.tau @ R, j.tau, rtol=1e-12, atol=1e-12 * np.abs(j.tau).max())
    assert json.loads((tmp_path / "motor" / "report.json").read_text())["side"] == "motor"
    for side in ("joint", "motor"):
        assert main(["identify", model, str(tmp_path / side / "log.csv"), "--side", side,
                     "--out", str(tmp_path / f"id-{side}"), "--quiet"]) == 0
    a, b = (json.loads((tmp_path / f"id-{k}" / "report.json").read_text())
            for k in ("joint", "motor"))
    for pa, pb in zip(a["base_parameters"], b["base_parameters"], strict=True):
        assert pb["estimate"] == pytest.approx(pa["estimate"], rel=1e-6, abs=1e-12)


def _replay_torques(folder):
    """The torques of an export's fc_replay_data.h, as the board's replay reads them."""
    text = (folder / "fc_replay_data.h").read_text()
    body = text.split("fc_replay_u[")[1].split("= {", 1)[1].split("};", 1)[0]
    return np.array([[float(x) for x in row.split(",")]
                     for row in body.replace("\n", "").strip("{}").split("},{")])


def test_export_c_on_the_motor_side(coupled, tmp_path, capsys):
    """export-c --torque-side motor: fc_step returns tau_m = R^-T tau, the same power as the
    joint torques (R^T tau_m = tau, sample by sample against the joint-side export), and the
    board's replay of it passes; an arm without a transmission is refused, naming why."""
    from forcectrl.cli.commands import main

    base = ["export-c", "puma560_adaptive", "--set", f"robot={coupled[0]}",
            "--set", "duration=0.5", "--board", "none"]
    assert main([*base, "--out", str(tmp_path / "joint")]) == 0
    assert main([*base, "--out", str(tmp_path / "motor"), "--torque-side", "motor", "--check"]) == 0
    out = capsys.readouterr().out
    worst = float(out.split(" of the largest torque")[0].rsplit(", ", 1)[1])
    assert worst <= 1e-9, out
    tau, tau_m = _replay_torques(tmp_path / "joint"), _replay_torques(tmp_path / "motor")
    R = _R()
    assert np.abs(tau_m @ R - tau).max() <= 1e-12 * np.abs(tau).max()
    assert np.abs(tau_m[:, 5]).max() > 0 and not np.allclose(tau_m, tau / np.diag(R))
    cfg = (tmp_path / "motor" / "fc_config.h").read_text()
    assert '#define FC_TORQUE_SIDE "motor"' in cfg
    manifest = json.loads((tmp_path / "motor" / "manifest.json").read_text())
    assert manifest["torque_side"] == "motor"
    assert main(["export-c", "puma560_adaptive", "--out", str(tmp_path / "plain"),
                 "--torque-side", "motor", "--board", "none"]) == 2
    err = capsys.readouterr().err
    assert "--torque-side motor needs a model with a transmission" in err
    assert not (tmp_path / "plain").exists()


EXAMPLES = shipped_spec_path("ur5").parents[2] / "examples" / "tx40"


@pytest.fixture(scope="module")
def tx40(tmp_path_factory):
    """The worked example's TX40-like arm (modified DH, published gear ratios, motor 6
    turning joints 5 and 6) and its "real" arm, generated once."""
    from modelgen.emit import generate
    from modelgen.robot import load_robot

    root = tmp_path_factory.mktemp("tx40")
    for name in ("tx40", "tx40_arm"):
        generate(load_robot(EXAMPLES / f"{name}.yaml"), root / name)
    return root


def test_the_tx40_example_is_its_published_geometry(tx40):
    """The modified-DH table: the flange 0.515 m above the base and 0.035 m aside at q = 0
    (0.225 + 0.225 + 0.065), R with motor 6 on joints 5 and 6 (q_m6 = 32 (q5 + q6))."""
    m = load_model(tx40 / "tx40")
    np.testing.assert_allclose(m.fk(np.zeros(6)), [0.0, 0.035, 0.515], atol=1e-12)
    R = np.asarray(m.manifest["parameters"]["standard"]["transmission"])
    assert R[5].tolist() == [0, 0, 0, 0, 32, 32]
    assert np.diag(R).tolist() == [32, 32, 45, 48, 45, 32]


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_a_geared_arms_lmi_reaches_the_least_squares_floor(tx40, tmp_path, noise):
    """The LMI on a physically consistent arm's log fits as least squares does (within
    1.02 times its residual, the issue's bar; noise-free, to 1e-4). The pull towards the
    prior was scaled by the mean column of the regressor, which a motor's N^2 columns made
    1e6 times a link's: the LMI stayed at a relative residual of 0.0102 where least squares
    reached 1e-5."""
    from forcectrl.cli.commands import main
    from forcectrl.identification.identify import IdentifyOptions, identify
    from forcectrl.identification.logfile import read_log

    assert main(["excite", str(tx40 / "tx40"), "--iterations", "0", "--simulate",
                 str(tx40 / "tx40_arm"), "--noise", str(noise), "--out",
                 str(tmp_path / "e"), "--quiet"]) == 0
    m = load_model(tx40 / "tx40")
    log = read_log(tmp_path / "e" / "log.csv", 6)
    opts = IdentifyOptions(offsets=False)
    lmi, ols = identify(m, log, "lmi", opts), identify(m, log, "ols", opts)
    assert lmi.relative_error <= 1.02 * ols.relative_error + (1e-4 if noise == 0 else 0), (
        lmi.relative_error, ols.relative_error)


def test_excite_keeps_the_motors_within_their_speed_limits(tx40, tmp_path):
    """transmission.motor_speed_limit: excite keeps |R qd| within it on the motor side
    (motor 6 shares its limit between joints 5 and 6), and reports the motor speeds it
    reached."""
    from forcectrl.cli.commands import main
    from modelgen.emit import generate
    from modelgen.robot import load_robot

    doc = yaml.safe_load((EXAMPLES / "tx40.yaml").read_text())
    doc["transmission"]["motor_speed_limit"] = [20, 200, 200, 200, 200, 40]
    spec = tmp_path / "slow.yaml"
    spec.write_text(yaml.safe_dump(doc))
    generate(load_robot(spec), tmp_path / "slow")
    assert main(["excite", str(tmp_path / "slow"), "--iterations", "3", "--out",
                 str(tmp_path / "e"), "--quiet"]) == 0
    rep = json.loads((tmp_path / "e" / "report.json").read_text())
    speeds = rep["reached"]["motor_speed_max"]
    assert speeds[0] <= 20 and speeds[5] <= 40 and max(speeds) > 0
    assert rep["limits"][0]["velocity"] == pytest.approx(20 / 32)
    assert rep["limits"][0]["velocity_from"] == "motor_speed_limit"
    assert rep["limits"][4]["velocity"] == pytest.approx(40 / 64)  # motor 6: 32 + 32
    doc["transmission"]["motor_speed_limit"] = [20, 0, 1, 1, 1, 1]
    spec.write_text(yaml.safe_dump(doc))
    with pytest.raises(Exception, match=r"transmission\.motor_speed_limit\[1\]"):
        load_robot(spec)


def test_method_all_without_offsets_writes_its_report(tx40, tmp_path, capsys):
    """identify --method all --no-offsets wrote nothing and ended in "zip() argument 2 is
    shorter than argument 1": no method had offsets to list."""
    from forcectrl.cli.commands import main

    assert main(["excite", str(tx40 / "tx40"), "--iterations", "0", "--simulate",
                 str(tx40 / "tx40_arm"), "--out", str(tmp_path / "e"), "--quiet"]) == 0
    assert main(["identify", str(tx40 / "tx40"), str(tmp_path / "e" / "log.csv"),
                 "--method", "all", "--no-offsets", "--out", str(tmp_path / "i"),
                 "--quiet"]) == 0
    rep = json.loads((tmp_path / "i" / "report.json").read_text())
    assert set(rep["methods"]) == {"lmi", "ols", "wls"}
    assert all(v["offsets"] is None for v in rep["methods"].values())


@pytest.mark.slow
def test_the_readmes_worked_example_runs_as_written(tmp_path, capsys, monkeypatch):
    """The README's worked example, line by line as a user types it from a clone: the
    identified model predicts the validation log far better than the nominal one, and its
    spec regenerates."""
    import shlex

    from forcectrl.cli.commands import main as forcectrl_main

    readme = (EXAMPLES.parents[1] / "README.md").read_text()
    block = readme.split("<!-- worked-example: tx40")[1].split("```bash\n")[1].split("```")[0]
    (tmp_path / "examples").symlink_to(EXAMPLES.parent)
    monkeypatch.chdir(tmp_path)
    tools = {"modelgen": modelgen_main, "forcectrl": forcectrl_main}
    lines = [ln.split("#")[0].strip() for ln in block.splitlines() if ln.strip()]
    assert len(lines) == 6
    for line in lines:
        argv = shlex.split(line)
        assert tools[argv[0]](argv[1:]) == 0, line
    capsys.readouterr()
    v = json.loads((tmp_path / "work" / "idf" / "report.json").read_text())["validation"]
    assert v["relative_error"] < 0.01 * v["nominal_relative_error"]
    assert v["per_joint"]["j5"]["relative"] < 0.01
    assert (tmp_path / "work" / "tx40_identified" / "manifest.json").is_file()
