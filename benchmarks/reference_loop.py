"""The paper's closed loop written out on Pinocchio and NumPy: the baseline of
``benchmarks/closed_loop.py``.

Each sample: the contact force of eq. (7) at the tool point, the contact trigger, the
section-6 references (quintic segment, force teeth), the controller step of
``tests/closedloop/test_controller.py`` (eqs. (8), (10)-(16), (24)-(26) on Pinocchio's
terms), then the plant of eq. (1) over the sample by the scenario's RK4 substeps, with
``pin.aba`` for the forward dynamics (rotor inertia as Pinocchio's armature). Nothing here
calls a forcectrl model function; it covers scenarios without a ``plant`` section,
friction at the contact, joint stops or an orientation task (the paper's).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from forcectrl.closedloop.scenario import Scenario
from modelgen.spec import load_spec
from tests.closedloop.test_controller import reference_step
from tests.helpers import spec_path
from tests.pinocchio_ref import PinocchioArm


def _quintic(tau: float) -> tuple[float, float, float]:
    t = min(max(tau, 0.0), 1.0)
    inside = 0.0 < tau < 1.0
    return (t**3 * (10 + t * (-15 + 6 * t)), 30 * t**2 * (1 - t) ** 2 if inside else 0.0,
            60 * t * (1 - t) * (1 - 2 * t) if inside else 0.0)


def _teeth(sc: Scenario, t: float, t_c: float) -> tuple[np.ndarray, ...]:
    f = sc.force
    F = np.array(f.peak)
    tau = t - t_c
    k = np.floor(tau / f.period)
    if t_c < 0 or tau < 0 or k >= f.teeth:
        return F * 0, F * 0, F * 0
    local = tau - k * f.period
    up, dup, ddup = _quintic(local / f.rise)
    dn, ddn, dddn = _quintic((local - f.rise - f.hold) / f.fall)
    return ((up - dn) * F, (dup / f.rise - ddn / f.fall) * F,
            (ddup / f.rise**2 - dddn / f.fall**2) * F)


class ReferenceLoop:
    """The closed loop of a scenario on Pinocchio + NumPy (see the module docstring)."""

    def __init__(self, sc: Scenario) -> None:
        if (sc.plant is not None or sc.environment.friction is not None or sc.joint_stops
                or sc.orientation != "none" or sc.force_axes.mode != "all"):
            raise ValueError(f"{sc.name}: the reference loop covers the paper's setting only")
        self.sc = sc
        self.spec = load_spec(spec_path(sc.robot))
        self.arm = PinocchioArm(self.spec)
        self.data = self.arm.model.createData()
        j = self.spec.joints
        self.viscous = np.array([x.viscous for x in j])
        self.coulomb = np.array([x.coulomb for x in j])
        self.v_c = np.array([x.coulomb_velocity for x in j])

    def _friction(self, qd: np.ndarray) -> np.ndarray:
        return self.viscous * qd + self.coulomb * np.tanh(qd / self.v_c)

    def _force(self, p: np.ndarray) -> np.ndarray:
        env = self.sc.environment
        n = np.array(env.normal)
        return env.stiffness * min(n @ (p - np.array(env.rest_point)), 0.0) * n

    def _zdot(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
        m, d, fid = self.arm.model, self.data, self.arm.frame_id
        pin.framesForwardKinematics(m, d, q)
        p = d.oMf[fid].translation
        J = pin.computeFrameJacobian(m, d, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        tau = u - J.T @ self._force(p) - self._friction(qd)
        return qd, pin.aba(m, d, q, qd, tau)

    def _plant(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
        """RK4 over one sample in the scenario's substeps."""
        h = self.sc.Ts / self.sc.substeps
        for _ in range(self.sc.substeps):
            k1 = self._zdot(q, qd, u)
            k2 = self._zdot(q + h / 2 * k1[0], qd + h / 2 * k1[1], u)
            k3 = self._zdot(q + h / 2 * k2[0], qd + h / 2 * k2[1], u)
            k4 = self._zdot(q + h * k3[0], qd + h * k3[1], u)
            q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            qd = qd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        return q, qd

    def run(self) -> dict[str, np.ndarray]:
        """The whole scenario: ``t``, ``q``, ``f`` and ``u`` per sample."""
        sc = self.sc
        g = sc.gains
        prm = np.array(g.vector(sc.Ts))
        x = np.array([0.0] * 9 + [g.theta0, 0.0])
        m = sc.motion
        start, disp = np.array(m.start), np.array(m.displacement)
        q, qd = np.array(sc.q0, dtype=float), np.zeros(len(sc.q0))
        q_post, R_d, t_c = np.array(sc.q0), np.asarray(sc.R_d), -1.0
        out = {k: np.empty((sc.steps, w)) for k, w in (("q", q.size), ("f", 3), ("u", q.size))}
        m_, d_, fid = self.arm.model, self.data, self.arm.frame_id
        for k in range(sc.steps):
            t = k * sc.Ts
            pin.framesForwardKinematics(m_, d_, q)
            f = self._force(d_.oMf[fid].translation)
            if t_c < 0 and np.linalg.norm(f) >= sc.contact_threshold:
                t_c = t
            s, ds, dds = _quintic(t / m.duration)
            refs = (start + s * disp, ds / m.duration * disp, dds / m.duration**2 * disp,
                    *_teeth(sc, t, t_c))
            u, x = reference_step(self.arm, self.spec, g.law, "none", q, qd, f, *refs, R_d, x,
                                  prm, q_post)
            out["q"][k], out["f"][k], out["u"][k] = q, f, u
            q, qd = self._plant(q, qd, u)
        out["t"] = np.arange(sc.steps) * sc.Ts
        return out
