"""A scenario's stability report (:func:`analyze`, ``forcectrl analyze``): the theorems'
conditions at its gains, every sampled loop it closes at its Ts, the plant's modes against
the integrator, the force axes' and the adapted dynamics' statements, and the gain warnings
a run carries (:func:`gain_warnings`).

Examples
--------
>>> from forcectrl import load_scenario
>>> from forcectrl.analysis.report import analyze
>>> rep = analyze(load_scenario("paper_adaptive"))
>>> rep.theorem, rep.spr.spr
('Theorem 2', False)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from forcectrl.analysis.loops import (
    LoopPoles,
    _slotine_li_rates,
    contact_loop,
    filter_loop,
    force_loop_known_stiffness,
    null_space_loop,
    orientation_loop,
    position_loop,
    slotine_li_loop,
)
from forcectrl.analysis.passivity import (
    Condition,
    KYPResult,
    SPRResult,
    kyp_pair,
    spr_check,
    theorem1_conditions,
    theorem2_conditions,
)
from forcectrl.closedloop.scenario import Scenario
from forcectrl.closedloop.stiffness import (
    RK4_IMAGINARY,
    RK4_REAL,
    PlantModes,
    plant_modes,
    plant_warnings,
)
from forcectrl.model.loader import RobotModel

__all__ = [
    "AnalysisReport",
    "analyze",
    "axes_statement",
    "dynamics_statement",
    "gain_warnings",
    "payload_offset",
]


# --------------------------------------------------------------------------- SPR and KYP















# --------------------------------------------------------------------------- theorems, poles































# --------------------------------------------------------------------------- report

@dataclass
class AnalysisReport:
    """Everything :func:`analyze` finds for one scenario."""

    scenario: str
    """Scenario name."""
    law: str
    """Force law."""
    theorem: str
    """``Theorem 1``, ``Theorem 2`` or ``none`` (regulation has no theorem in the paper)."""
    conditions: list[Condition]
    """The theorem's hypotheses."""
    spr: SPRResult | None
    """SPR of eq. (37) (adaptive law)."""
    kyp: KYPResult | None
    """KYP pair (adaptive law)."""
    loops: list[LoopPoles]
    """Position loop and contact loop poles (continuous and sampled)."""

    @property
    def Ts_max(self) -> float:
        """Largest stable sample time over all loops (s)."""
        return min(lp.Ts_max for lp in self.loops)
    warnings: list[str] = field(default_factory=list)
    """Gains outside the proven region, an unstable discretization, or plant modes the RK4
    step cannot resolve, in words."""
    plant: PlantModes | None = None
    """The plant's fastest friction and contact modes and the integrator's step
    (:mod:`forcectrl.closedloop.stiffness`)."""
    force_axes: str = "all"
    """Where the force loop acts (``controller.force_axes``)."""
    force_axes_statement: str = ""
    """What the analysis proves, and does not, about the force axes (:func:`axes_statement`)."""
    dynamics_statement: str = ""
    """With ``controller.dynamics``: what the analysis proves, and does not, about the
    adaptive position loop (:func:`dynamics_statement`)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready report."""
        return {"scenario": self.scenario, "law": self.law, "theorem": self.theorem,
                "conditions": [asdict(c) for c in self.conditions],
                "spr": self.spr.to_dict() if self.spr else None,
                "kyp": self.kyp.to_dict() if self.kyp else None,
                "loops": [lp.to_dict() for lp in self.loops],
                "plant": self.plant.to_dict() if self.plant else None,
                "force_axes": {"mode": self.force_axes,
                               "statement": self.force_axes_statement},
                "dynamics": self.dynamics_statement or None,
                "warnings": list(self.warnings)}

    def to_markdown(self) -> str:
        """A readable report."""
        out = [f"# Stability analysis: {self.scenario} ({self.law} law)", ""]
        if self.conditions:
            out += [f"## Hypotheses of {self.theorem}", "", "| condition | holds | values |",
                    "|---|---|---|"]
            out += [f"| {c.name} | {'yes' if c.holds else '**no**'} | {c.detail} |"
                    for c in self.conditions]
            out.append("")
        if self.spr is not None:
            s = self.spr
            a, b = s.numerator
            out += ["## Strict positive realness of G(s), eq. (37)", "",
                    f"G(s) = {s.k:g} * {s.lambda1:g} (s + {s.lambda3:g}) / "
                    f"(s^2 + {s.lambda2:g} s + {s.lambda1:g})", "",
                    f"- denominator Hurwitz: {'yes' if s.hurwitz else 'no'}",
                    f"- Re G(jw) |D(jw)|^2 = {a:.6g} {'-' if b < 0 else '+'} {abs(b):.6g} w^2: "
                    f"{'> 0 for all w' if s.positive_on_axis else 'not > 0 everywhere'}",
                    f"- lim w^2 Re G(jw) = {b:.6g}: {'> 0' if s.high_frequency else 'not > 0'}",
                    f"- sweep (1e-3 ... 1e5 rad/s): min Re G(jw) = {s.sweep_min:.4g}",
                    f"- **SPR: {'yes' if s.spr else 'no'}**"]
            if s.band is not None:
                lo, hi = s.band
                out.append(f"- violating band: {lo:.4g} <= w <= "
                           f"{'inf' if math.isinf(hi) else f'{hi:.4g}'} rad/s")
            out.append("")
        if self.kyp is not None:
            out += ["## KYP pair, eqs. (41)-(42)", "", self.kyp.statement]
            if self.kyp.exists:
                out += ["", f"P = {np.array2string(self.kyp.P, precision=6)}",
                        f"Q = {np.array2string(self.kyp.Q, precision=6)}",
                        f"p = {self.kyp.p:.6g}, q = {self.kyp.q:.6g}, "
                        f"mu > {self.kyp.mu_min:.6g}"]
            out.append("")
        limit = min(lp.Ts_max for lp in self.loops)
        out += ["## Loop poles", "", "Sampled loop: the plant under a zero-order hold, the "
                "controller states by forward Euler, the force read at the samples. Largest "
                f"stable Ts over all loops: {'inf' if math.isinf(limit) else f'{limit:.4g} s'}.",
                "", f"| loop | poles (s) | stable | z-poles (Ts = {self.loops[0].Ts:g} s) | "
                "max abs z | Ts limit |", "|---|---|---|---|---|---|"]
        for lp in self.loops:
            ps = ", ".join(_complex_text(p, 4) for p in lp.poles)
            zs = ", ".join(_complex_text(z, 6) for z in lp.z_poles)
            lim = "inf" if math.isinf(lp.Ts_max) else f"{lp.Ts_max:.4g} s"
            out.append(f"| {lp.name} | {ps} | {'yes' if lp.stable else '**no**'} | {zs} | "
                       f"{lp.z_radius:.6f}{'' if lp.z_stable else ' (**unstable**)'} | {lim} |")
        out.append("")
        if self.plant is not None:
            pm = self.plant
            how = (f"RK4 (stable for h x rate < {RK4_REAL:g} on the real axis, "
                   f"{RK4_IMAGINARY:.4g} on the imaginary one)" if pm.integrator == "rk4" else
                   "the linearly implicit ROS2 (stable at any step)")
            out += ["## Plant", "", f"Integrator: {how}, step Ts / substeps = {pm.step:.4g} s; "
                    "a mode is resolved for h x rate below 1.", "",
                    "| mode | rate | time constant | h x rate |", "|---|---|---|---|"]
            rows = [(f"friction, joint {pm.friction_joint}", pm.friction_rate),
                    ("contact along the normal", pm.contact_omega)]
            if pm.contact_friction_rate:
                rows.append(("friction at the contact (at rest, peak force)",
                             pm.contact_friction_rate))
            if pm.stop_omega:
                rows.append((f"joint stop, joint {pm.stop_joint} (the stiffest)", pm.stop_omega))
            for name, rate in rows:
                tc = "-" if rate == 0 else f"{1 / rate:.4g} s"
                out.append(f"| {name} | {rate:.4g} | {tc} | {pm.step * rate:.4g} |")
            out.append("")
        if self.force_axes_statement:
            out += ["## Force axes", "", f"`{self.force_axes}`: {self.force_axes_statement}", ""]
        if self.dynamics_statement:
            out += ["## Adapted dynamics", "", self.dynamics_statement, ""]
        out += ["## Warnings", ""] + ([f"- {w}" for w in self.warnings] or ["none"])
        return "\n".join(out) + "\n"


def axes_statement(mode: str, friction: float | None) -> str:
    """What the loop analysis proves about the force axes ``mode`` (``all``, ``normal``,
    ``estimated``) on a plane with friction coefficient ``friction`` (None: frictionless),
    and what it does not."""
    if mode == "all":
        text = ("the force loop acts on all three axes, as in the paper: the theorems and "
                "loop poles above hold as stated on a frictionless plane.")
        if friction:
            text += (f" With friction at the contact (mu = {friction:g}) the friction's "
                     f"tangential force enters the force error, and the force filter's "
                     f"integral action xi pushes against the position loop along the motion "
                     f"(the motion stalls); the theorems do not cover it. force_axes: normal "
                     f"(or estimated) removes it.")
        return text
    text = ("the force error is projected on one direction nu: along nu the loop is the "
            "paper's, with the plane's stiffness along its normal (the theorems and the loop "
            "poles above hold along nu); across nu the tool is position-controlled by eq. "
            "(11) alone (the position loop's poles). Friction at the contact acts across the "
            "normal and is cancelled by the J^T f feed-forward of eq. (8).")
    if mode == "normal":
        return "nu is the scenario's normal n; " + text
    return ("nu is the controller's own estimate n_hat, a recursive least-squares fit of the "
            "plane and its compliance to p, J qd and f (forcectrl.closedloop.surface); with "
            "n_hat at the true normal, " + text + " Not proven here: that n_hat converges (it "
            "does under the fit's assumptions, a compliant plane and friction along the sliding "
            "velocity, when the task separates the tilt from the compliance: a motion along "
            "each tangent at constant force, or a force change at rest), nor the loop's "
            "stability while n_hat moves. An estimate off by an angle e leaves about e times "
            "the position error along the normal as an error in the plane.")


def analyze(sc: Scenario, with_kyp: bool = True) -> AnalysisReport:
    """Check a scenario's gains against Theorems 1 and 2 and the discrete implementation.

    Parameters
    ----------
    sc : Scenario
        A loaded scenario (its gains, law, true stiffness and Ts are used).
    with_kyp : bool
        Search for the KYP pair (adaptive law). The warnings do not depend on it, so
        :func:`gain_warnings` skips the search (it is most of the cost).
    """
    g, k = sc.gains, sc.environment.stiffness
    loops, dyn_text = [position_loop(g.kP, g.kD, sc.Ts)], ""
    if sc.dynamics is not None:  # the force loop sees Slotine-Li's loop as this PD
        kds = _slotine_li_rates(sc)
        loops = [slotine_li_loop(sc.dynamics.lam, kd, sc.Ts) for kd in kds]
        g = dataclasses.replace(g, kP=sc.dynamics.lam * kds[0], kD=sc.dynamics.lam + kds[0])
        dyn_text = dynamics_statement(sc, kds)
    spr = kyp = None
    warn: list[str] = []
    if g.law == "known_stiffness":
        theorem, conds = "Theorem 1", theorem1_conditions(g.kP, g.kD, g.lambda1, g.lambda2)
        ratio = k / g.k_hat
        loops.append(force_loop_known_stiffness(g.kP, g.kD, g.lambda1, g.lambda2, ratio,
                                                sc.Ts))
        if not math.isclose(ratio, 1.0, rel_tol=1e-9):
            warn.append(f"k_hat = {g.k_hat:g} N/m differs from the true stiffness {k:g} N/m "
                        f"(k/k_hat = {ratio:.4g}): Theorem 1 assumes k known; the force loop "
                        f"s^2 + {g.lambda2:g} s + {ratio * g.lambda1:.4g} is stable but the "
                        f"force error is driven by (1 - k/k_hat)(fdd_d + lambda2 fd_d)")
    elif g.law == "adaptive":
        theorem = "Theorem 2"
        conds = theorem2_conditions(g.kP, g.kD, g.gamma, g.lambda1, g.lambda2, g.lambda3)
        spr = spr_check(g.lambda1, g.lambda2, g.lambda3, k)
        kyp = kyp_pair(g.lambda1, g.lambda2, g.lambda3, k) if with_kyp else None
        loops.append(contact_loop(g.kP, g.kD, g.lambda1, g.lambda2, k * g.theta0, sc.Ts,
                                  f"contact, adaptive at theta_hat(0): k theta0 = "
                                  f"{k * g.theta0:.4g}"))
        loops.append(contact_loop(g.kP, g.kD, g.lambda1, g.lambda2, 1.0, sc.Ts,
                                  "contact, adaptive at theta_hat = 1/k, eq. (23)"))
        loops.append(filter_loop(g.lambda3, sc.Ts))
        if not spr.spr:
            warn.append("gains outside the proven region of Theorem 2: G(s) of eq. (37) is "
                        "not strictly positive real (" + "; ".join(spr.reasons) + "); the "
                        "corrected condition (40) is 0 < lambda3 < lambda2 (lambda3 = "
                        f"{g.lambda3:g}, lambda2 = {g.lambda2:g}). The run is an experiment "
                        "the theorem does not cover.")
    else:
        theorem, conds = "none", []
        loops.append(contact_loop(g.kP, g.kD, g.lambda1, g.lambda2, k, sc.Ts,
                                  "contact, regulation (13), k lambda1"))
    if sc.dynamics is not None:
        loops += _slotine_li_pose_loops(sc)
    elif sc.orientation == "full":
        loops.append(orientation_loop(g.kP_o, g.kD_o, sc.Ts))
    if sc.dynamics is None and len(sc.q0) > sc.m:
        loops.append(null_space_loop(g.kN, sc.Ts, g.kq))
    for c in conds:
        if not c.holds and "lambda3" not in c.name:
            warn.append(f"{theorem} needs {c.name} ({c.detail})")
    for lp in loops:
        if not lp.z_stable:
            warn.append(f"{lp.name}: the loop as sampled at Ts = {sc.Ts:g} s (zero-order hold, "
                        f"controller by forward Euler) is unstable (max |z| = "
                        f"{lp.z_radius:.4g}); Ts must be below {lp.Ts_max:.4g} s")
    modes = plant_modes(sc)
    warn += plant_warnings(sc, modes)
    fr = sc.environment.friction
    if fr is not None and fr.coefficient > 0 and sc.force_axes.mode == "all":
        warn.append(f"friction at the contact (mu = {fr.coefficient:g}) with the force loop on "
                    f"all axes: the tangential friction force is a force error the integral "
                    f"action xi turns against the motion; set controller.force_axes to normal "
                    f"(or estimated)")
    statement = axes_statement(sc.force_axes.mode, fr.coefficient if fr is not None else None)
    return AnalysisReport(sc.name, g.law, theorem, conds, spr, kyp, loops, warn, modes,
                          sc.force_axes.mode, statement, dyn_text)


def _slotine_li_pose_loops(sc: Scenario) -> list[LoopPoles]:
    """Slotine and Li's orientation loop, ``(s + lambda/2)(s + kd)`` (the quaternion's 1/2:
    ``s^2 + kD_o s + kP_o / 2`` with ``kP_o = lambda kd``, ``kD_o = kd + lambda / 2``), and
    for a redundant arm its null-space loop ``(s + kd)(s + k / kN)``."""
    g, lam, kd = sc.gains, sc.dynamics.lam, _slotine_li_rates(sc)[0]
    loops = []
    if sc.orientation == "full":
        loops.append(orientation_loop(lam * kd, kd + lam / 2, sc.Ts))
    if len(sc.q0) > sc.m:
        k_post = g.kq / g.kN if g.kN > 0 else 0.0
        lp = position_loop(kd * k_post, kd + k_post, sc.Ts)
        loops.append(dataclasses.replace(lp, name=f"null space, (s + kd)(s + k / kN) = "
                                                  f"(s + {kd:.4g})(s + {k_post:.4g})"))
    return loops






def dynamics_statement(sc: Scenario, kds: list[float]) -> str:
    """What the analysis proves about the adaptive position loop (``controller.dynamics``)
    and what it does not."""
    d = sc.dynamics
    rates = " to ".join(f"{x:.4g}" for x in kds)
    return (
        f"the position loop is Slotine and Li's with the {d.law} law (lambda = {d.lam:g} 1/s, "
        f"damping rates {rates} 1/s). Proven, in continuous time, with the plant's parameters "
        f"inside the adapted set (rigid links, a payload on the last link) and the contact "
        f"force fed forward exactly: V = s^T B s / 2 + V_theta has V' = -s^T K_D s <= 0, so s "
        f"-> 0, the tracking error e (e' + lambda e = J s) -> 0 and theta_hat stays bounded "
        f"(Slotine and Li 1987); the log-det law keeps every pseudo-inertia positive definite "
        f"(Lee, Wensing and Park 2019). With the exact model the loop is the PD of eqs. "
        f"(17)-(18) with kP = lambda kd, kD = lambda + kd, and the force loop's theorems and "
        f"poles above are evaluated at those gains. Not proven: the loop as sampled (zero-order "
        f"hold, one step of the law per sample; the run's dynamics.lyapunov.balance_error "
        f"measures what the sampling adds to V, and it halves with Ts); that theta_hat "
        f"converges to the true parameters (that needs persistent excitation, and parameters "
        f"without effect never move); the force loop while theta_hat moves (Theorems 1-2 "
        f"assume an exact inverse dynamics; the residual s acts on them as a disturbance); and "
        f"anything the parameters cannot represent (friction not adapted, joint flexibility, "
        f"noise and delays of a plant section).")


def payload_offset(model: RobotModel, q: Sequence[float], mass: float, kP: float,
                   com: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Static tool-position error p_d - p that an unmodeled point payload causes in free
    space, for the position task on a square J.

    The controller cancels the model's gravity only; at rest the plant needs
    ``B qdd_c = -m J_c^T g`` more, which the position action can only supply as
    ``kP (p_d - p) = J qdd_c``: ``p_d - p = -(m / kP) J B^-1 J_c^T g``, with J_c the
    Jacobian of the payload point (``com`` in the tool frame) and g the gravity vector. The
    tool sags along g.
    """
    q = np.asarray(q, dtype=float)
    J, B, R, Jg = model.J(q), model.B(q), model.R(q), model.Jg(q)
    r = R @ np.asarray(com, dtype=float)
    rx = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    Jc = J - rx @ Jg[3:]
    return -(mass / kP) * J @ np.linalg.solve(B, Jc.T @ model.gravity)


def gain_warnings(sc: Scenario) -> list[str]:
    """The warnings of :func:`analyze` alone (used by ``forcectrl simulate``; remembered
    for the values they depend on, so repeated runs and sweeps pay once)."""
    key = (sc.name, sc.gains, sc.environment, sc.Ts, sc.substeps, sc.integrator,
           sc.orientation, sc.m, sc.robot, sc.plant, sc.q0, sc.force_axes, sc.joint_stops,
           sc.force)
    found = _WARNINGS.get(key)
    if found is None:
        found = analyze(sc, with_kyp=False).warnings
        if len(_WARNINGS) > 4096:
            _WARNINGS.clear()
        _WARNINGS[key] = found
    return list(found)


_WARNINGS: dict[tuple, list[str]] = {}


def _complex_text(x: complex, digits: int) -> str:
    """A pole for a report: real where its imaginary part is rounding (a double pole at -45
    comes out of the eigenvalue solver as -45 +- 6e-7j), else ``a+bj``."""
    x = complex(x)
    if abs(x.imag) <= 1e-6 * max(1.0, abs(x)):
        return f"{x.real:.{digits}g}"
    return f"{x:.{digits}g}"
