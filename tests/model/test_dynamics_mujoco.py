"""MuJoCo as a second oracle beside Pinocchio: the UR5's dynamics and kinematics from its
URDF, and the UR5 closed loop with MuJoCo as the plant and the project's controller in it.

MuJoCo's contact semantics (MuJoCo 3/4, soft constraints), which is why the closed loop
here applies the plane of eq. (7) through ``mjcb_passive`` and not through a MuJoCo
contact:

* A contact row solves ``a1 + d (b v + k r) = (1 - d) a0`` in the contact frame, a1 the
  constrained and a0 the unconstrained acceleration, r the penetration and d in (0, 1)
  the impedance of ``solimp``. The force is ``f = -(d / A) (a0 + b v + k r)`` with A the
  row's inverse mass (``diagApprox`` by default), so ``solref`` is not N/m: it sets an
  acceleration per metre, and the force it gives depends on the mass behind the contact.
  With ``solref = (-k_s, 0)`` ("direct") and a fixed d, a mass at rest sinks to
  ``r = (1 - d) g / k_s`` and the contact's stiffness is ``m k_s / (1 - d)``
  (:func:`test_solref_is_an_acceleration_per_metre_not_a_stiffness`). A plane of
  stiffness k in N/m needs ``solref = (-k (1 - d) A, 0)`` with A the tool's inverse mass
  along the normal, which changes with the configuration; with d -> 0 the a0 share of the
  force vanishes and the contact is ``k n n^T r``.
* The friction rows of a contact share the normal row's impedance and its regulariser
  ``R = (1 - d) / d A``: at the small d that makes the normal row a plain spring, friction
  is as soft (it creeps at any force). A Coulomb law with a slip velocity, as the project's
  (``environment.friction``), is therefore applied in ``mjcb_passive`` too.
"""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest

from forcectrl import load_model, load_scenario, simulate
from forcectrl.closedloop.controller import N_STATE, reference_controller_step
from forcectrl.closedloop.sample import controller_params, initial_controller_state
from forcectrl.closedloop.stiffness import RESOLVED, plant_modes, resolve_substeps
from forcectrl.simulate import Result, compute_metrics
from forcectrl.symbolic.orientation import axis_error, orientation_error
from tests.helpers import REPO

pytestmark = pytest.mark.needs_mujoco

URDF = REPO / "modelgen" / "robots" / "ur5.urdf"
TIP = "tool0"


def _mujoco_model(exact_half_pi: bool = False, timestep: float = 0.002):
    """The UR5 URDF as a MuJoCo model: meshes dropped, fixed links kept as bodies (the tool
    flange tool0 among them), RK4 at ``timestep``. ``exact_half_pi`` writes the URDF's
    1.57079632679 (4.9e-12 short of pi/2) as pi/2 to double precision."""
    text = URDF.read_text()
    if exact_half_pi:
        text = text.replace("1.57079632679", repr(math.pi / 2))
    text = re.sub(r"<(visual|collision)>.*?</\1>", "", text, flags=re.S)
    text = text.replace("</robot>", '<mujoco><compiler fusestatic="false" '
                                    'discardvisual="true"/></mujoco></robot>', 1)
    m = mujoco.MjModel.from_xml_string(text)
    m.opt.timestep = timestep
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    return m


def _terms(m, d, q, qd):
    """MuJoCo's B, nle = C qd + g, tool point, rotation and geometric Jacobian at (q, qd)."""
    d.qpos[:], d.qvel[:] = q, qd
    mujoco.mj_forward(m, d)
    tool = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, TIP)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacBody(m, d, jp, jr, tool)
    return {"B": M, "nle": d.qfrc_bias.copy(), "fk": d.xpos[tool].copy(),
            "R": d.xmat[tool].reshape(3, 3).copy(), "Jg": np.vstack([jp, jr])}


@pytest.mark.parametrize(("exact", "tol"), [(False, 3e-11), (True, 1e-13)])
def test_ur5_dynamics_and_kinematics_match_mujoco(exact, tol):
    """B against mj_fullM, C qd + g against qfrc_bias, fk and R against the flange body's
    xpos and xmat, Jg against mj_jacBody, at 30 random states, relative to each term's
    size. The URDF's 1.57079632679 is 4.9e-12 short of pi/2 (the project's URDF front end
    reads it as pi/2): a few of them through the chain are the 1e-11 (up to 2.4e-11 in
    C qd + g, 1.3e-11 in R); with pi/2 in the file they agree to 1e-13."""
    model = load_model("ur5")
    m = _mujoco_model(exact)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(11)
    worst = dict.fromkeys(("B", "nle", "fk", "R", "Jg"), 0.0)
    for _ in range(30):
        q, qd = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-3, 3, 6)
        mj = _terms(m, d, q, qd)
        ours = {"B": model.B(q), "nle": model.C(q, qd) @ qd + model.g(q), "fk": model.fk(q),
                "R": model.R(q), "Jg": model.Jg(q)}
        for k, v in ours.items():
            worst[k] = max(worst[k], np.abs(v - mj[k]).max() / max(1.0, np.abs(mj[k]).max()))
    assert max(worst.values()) <= tol, worst


def test_solref_is_an_acceleration_per_metre_not_a_stiffness():
    """The semantics the module docstring states, measured: a 2 kg ball on a plane with
    solref = (-1000, 0) and a fixed impedance d sinks to (1 - d) g / 1000 whatever its
    mass, so the contact's stiffness is m 1000 / (1 - d) N/m, not 1000."""
    for d_imp, mass in ((0.9, 2.0), (0.5, 2.0), (1e-4, 2.0), (0.5, 7.0)):
        xml = f"""<mujoco><option timestep="0.0005" cone="elliptic"/><worldbody>
          <geom type="plane" size="1 1 0.1" solref="-1000 0" solimp="{d_imp} {d_imp} 0.001"/>
          <body pos="0 0 0.1"><freejoint/><geom type="sphere" size="0.1" mass="{mass}"
            solref="-1000 0" solimp="{d_imp} {d_imp} 0.001"/></body></worldbody></mujoco>"""
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        m.dof_damping[:] = 50.0  # to rest quickly
        for _ in range(40_000):
            mujoco.mj_step(m, d)
        sink = 0.1 - d.qpos[2]
        f = np.zeros(6)
        mujoco.mj_contactForce(m, d, 0, f)
        assert sink == pytest.approx((1 - d_imp) * 9.81 / 1000, rel=1e-6)
        assert f[0] / sink == pytest.approx(mass * 1000 / (1 - d_imp), rel=1e-6)


# --------------------------------------------------------------------------- closed loop

class _Plane:
    """The plane of eq. (7), with or without the project's regularised Coulomb friction,
    applied to a MuJoCo model through mjcb_passive at the flange: ``qfrc_passive -= J^T f``
    with f the force on the environment from MuJoCo's own kinematics."""

    def __init__(self, m, sc):
        env = sc.environment
        self.k, self.n, self.p0 = env.stiffness, np.array(env.normal), np.array(env.rest_point)
        self.fr = env.friction
        self.tool = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, TIP)
        self.jp, self.jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))

    def force(self, m, d) -> np.ndarray:
        mujoco.mj_jacBody(m, d, self.jp, self.jr, self.tool)
        p, v = d.xpos[self.tool], self.jp @ d.qvel
        f = self.k * min(float(self.n @ (p - self.p0)), 0.0) * self.n
        if self.fr is not None:
            v_t = v - self.n * (self.n @ v)
            speed = math.sqrt(v_t @ v_t + (1e-6 * self.fr.slip_velocity) ** 2)
            f = f + (self.fr.coefficient * abs(self.n @ f)
                     * math.tanh(speed / self.fr.slip_velocity) / speed) * v_t
        return f

    def __call__(self, m, d) -> None:
        f = self.force(m, d)  # (fills the Jacobian)
        d.qfrc_passive[:] -= self.jp.T @ f


def _acting_normal(sc, s_next) -> np.ndarray:
    """What the run logs as n_hat: the estimate, the scenario's normal, or NaN."""
    if sc.force_axes.mode == "estimated":
        return s_next[N_STATE + 2:N_STATE + 5]
    if sc.force_axes.mode == "normal":
        return np.array(sc.force_axes.normal0)
    return np.full(3, np.nan)


def _mujoco_run(sc) -> Result:
    """``sc`` with MuJoCo's UR5 as the plant (RK4, at the scenario's substep, or finer where
    the contact's friction is too steep for it), the plane in mjcb_passive, and the
    project's controller step (the one the simulation runs) reading q, qd and the force at
    each sample and holding its torque over the sample."""
    sc = resolve_substeps(sc)
    modes = plant_modes(sc)
    sub = max(sc.substeps, math.ceil(sc.Ts * modes.contact_friction_rate / RESOLVED))
    model = load_model(sc.robot)
    m = _mujoco_model(exact_half_pi=True, timestep=sc.Ts / sub)
    d = mujoco.MjData(m)
    plane = _Plane(m, sc)
    step = reference_controller_step(model, sc.gains.law, sc.force,
                                     orientation=sc.orientation, axes=sc.force_axes.mode)
    prm, s = np.array(controller_params(sc)), np.array(initial_controller_state(sc))
    d.qpos[:] = sc.q0
    logs = {k: [] for k in ("t", "q", "qd", "p", "p_d", "f", "f_d", "u", "theta_hat", "xi",
                            "e_o", "n_hat")}
    mujoco.set_mjcb_passive(plane)
    try:
        for k in range(sc.steps):
            mujoco.mj_forward(m, d)
            q, qd = d.qpos.copy(), d.qvel.copy()
            f = plane.force(m, d)
            u, s_next, p_d, f_d = (np.asarray(v).ravel() for v in step(q, qd, f, s, prm))
            R = d.xmat[plane.tool].reshape(3, 3)
            e_o = (axis_error(sc.R_d, R) if sc.orientation == "axis"
                   else orientation_error(sc.R_d, R))
            for key, val in (("t", k * sc.Ts), ("q", q), ("qd", qd),
                             ("p", d.xpos[plane.tool].copy()), ("p_d", p_d), ("f", f),
                             ("f_d", f_d), ("u", u), ("theta_hat", s[9]), ("xi", s[0:3]),
                             ("e_o", e_o), ("n_hat", _acting_normal(sc, s_next))):
                logs[key].append(val)
            s = s_next
            d.qfrc_applied[:] = u
            for _ in range(sub):
                mujoco.mj_step(m, d)
    finally:
        mujoco.set_mjcb_passive(None)
    res = Result(sc, **{k: np.array(v) for k, v in logs.items()})
    res.metrics = compute_metrics(res)
    return res


def _compare(ours: Result, theirs: Result, rel: float) -> None:
    for key in ("t_contact", "force_rms_error", "force_max_error", "second_tooth_rms_error",
                "force_min", "theta_final", "tangential_max_error", "orientation_max_error",
                "normal_final_error"):
        a, b = ours.metrics[key], theirs.metrics[key]
        if a is None:
            assert b is None, key
            continue
        # errors of micrometres (microradians) agree to a tenth of a micrometre
        small = (1e-7 if key in ("tangential_max_error", "orientation_max_error",
                                 "normal_final_error") else 1e-12)
        assert b == pytest.approx(a, rel=rel, abs=small), (key, a, b)


@pytest.mark.slow
def test_ur5_closed_loop_over_a_mujoco_plant_reproduces_the_metrics():
    """The shipped UR5 run (full pose, adaptive law) with MuJoCo as the plant: the metrics
    agree to 1e-6, the force trace to 1e-5 N."""
    sc = load_scenario("ur5_adaptive")
    ours = simulate(sc)
    theirs = _mujoco_run(sc)
    assert np.abs(theirs.f - ours.f).max() <= 1e-5
    _compare(ours, theirs, 1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("axes", ["all", "normal", "estimated"])
def test_ur5_closed_loop_with_contact_friction_agrees_with_mujoco(axes):
    """Coulomb friction at the plane (mu = 0.5 over 1 mm/s), applied by MuJoCo's passive
    callback and by the project's plant: the metrics agree to 1 %, the stall of the
    paper's loop (all axes) included."""
    sc = load_scenario("ur5_adaptive").with_overrides(**{
        "environment.friction": {"coefficient": 0.5, "slip_velocity": 0.001},
        "controller.force_axes": axes})
    ours = simulate(sc)
    theirs = _mujoco_run(sc)
    _compare(ours, theirs, 0.01)
    if axes == "all":  # the stall is the controller's, in both plants
        assert ours.metrics["tangential_max_error"] > 0.01
