"""Derivation of the full symbolic model of a robot spec.

Examples
--------
>>> from modelgen.spec import load_spec, shipped_spec_path
>>> from modelgen.derive import derive_sympy
>>> m = derive_sympy(load_spec(shipped_spec_path("planar2r")))
>>> m.B.shape
(2, 2)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca

from forcectrl.symbolic.linalg import spd_solve
from modelgen import dynamics, kinematics, recursive, regressor, transmission
from modelgen.base import BaseParameters, base_parameters
from modelgen.chain import Chain, as_chain
from modelgen.spec import RobotSpec
from modelgen.symbolic import Backend, CasadiBackend, SympyBackend
from modelgen.trigpoly import ExpansionBudgetExceeded, PolyBackend

__all__ = [
    "EXPANSION_BUDGET",
    "METHODS",
    "PolynomialModel",
    "SymbolicModel",
    "derive",
    "derive_casadi",
    "derive_polynomial",
    "derive_sympy",
]


@dataclass(frozen=True)
class SymbolicModel:
    """The symbolic terms of eqs. (1)-(2) for one robot, in one backend."""

    chain: Chain
    """The chain the model was derived from."""
    backend: str
    """``"casadi"`` or ``"sympy"``."""
    q: Any
    """Joint positions (n x 1 symbols)."""
    qd: Any
    """Joint velocities (n x 1 symbols)."""
    p: Any
    """Tool-point position in the base frame (3 x 1)."""
    J: Any
    """Translational Jacobian of the tool point (3 x n), eq. (2)."""
    Jdot: Any
    """Time derivative of J (3 x n)."""
    B: Any
    """Inertia matrix (n x n), rotor inertia included."""
    C: Any
    """Coriolis/centrifugal matrix in Christoffel form (n x n)."""
    g: Any
    """Gravity torques (n x 1)."""
    d: Any
    """Friction torques (n x 1)."""
    nle: Any
    """Nonlinear effects C qd + g (n x 1), expanded on its own (fewer operations)."""
    qdd: Any = None
    """Joint accelerations (n x 1 symbols), the third input of ``rnea``."""
    tau: Any = None
    """Joint torques (n x 1 symbols), the third input of ``fd``."""
    rnea: Any = None
    """Inverse dynamics B qdd + C qd + g (n x 1), friction excluded."""
    fd: Any = None
    """Forward dynamics B^-1 (tau - C qd - g) (n x 1), friction excluded."""
    forms: dict | None = None
    """Which form each term was taken from: ``expanded`` (trigonometric polynomials) or
    ``recursive`` (Newton-Euler, composite rigid body, ...), by fewer operations."""
    terms: tuple | None = None
    """p, J, Jdot, B, C, g for the one-call ``terms`` function: the set (per-term choices,
    all expanded or all recursive) with fewer operations together (None: the fields)."""
    R: Any = None
    """Tool frame rotation (3 x 3, base frame), recursive kinematics."""
    Jg: Any = None
    """Geometric Jacobian of the tool frame (6 x n, base frame, linear rows on top)."""
    Jg_drift: Any = None
    """Its drift Jg_dot qd (6): the tool point's classical and the frame's angular
    acceleration at qdd = 0."""
    frames: Any = None
    """Origins of the base, of every link frame (base to tip) and the tool point, as the
    columns of a 3 x (n + 2) matrix (base frame): the arm's skeleton, for pictures."""
    Y: Any = None
    """The regressor (n x 13 n): ``Y theta = rnea + d`` (:mod:`modelgen.regressor`)."""
    base: BaseParameters | None = None
    """Its base parameters (:mod:`modelgen.base`)."""
    qd_r: Any = None
    """Reference velocities (n x 1 symbols), an input of ``regressor_sl``."""
    Y_sl: Any = None
    """Slotine and Li's regressor (n x 13 n): ``Y_sl(q, qd, qd_r, qdd_r) theta = B qdd_r +
    C(q, qd) qd_r + g + d(qd)``, C in Christoffel form (:func:`modelgen.regressor.regressor`;
    ``qdd`` stands for ``qdd_r``)."""
    slotine_li: tuple | None = None
    """``(theta, s, tau, Yt_s)``: symbols of the 13 n parameters and the sliding variable,
    ``tau = Y_sl theta`` and ``Y_sl^T s`` in the cheaper form
    (:func:`modelgen.regressor.slotine_li_terms`; ``forms["slotine_li"]`` names it)."""


def _friction(bk: Backend, spec: Chain, qd: Any) -> Any:
    """The joints' friction and, behind a transmission, the motors' ``R^T f_m(R qd)``."""
    d = dynamics.friction(bk, spec, qd)
    if spec.transmission is None:
        return d
    return d + transmission.motor_friction(spec.transmission, qd)


def _rigid_body_terms(spec: Chain, bk: Backend, q: Any, qd: Any,
                      say: Callable[[str], None]) -> tuple[Any, ...]:
    """p, J, Jdot, B, C, g: every term of eqs. (1)-(2) but friction."""
    say("kinematics: tool position, J, Jdot")
    p = kinematics.tool_position(bk, spec, q)
    J = kinematics.tool_jacobian(bk, p, q)
    Jdot = kinematics.tool_jacobian_dot(bk, J, q, qd)
    say("dynamics: B (composite rigid body), C (Christoffel form), g (Newton-Euler)")
    B = dynamics.inertia_matrix(bk, spec, q)
    C = dynamics.coriolis_matrix(bk, B, q, qd)
    g = dynamics.gravity_torque(bk, spec, q)
    return p, J, Jdot, B, C, g


def derive(robot: RobotSpec | Chain, bk: Backend,
           progress: Callable[[str], None] | None = None) -> SymbolicModel:
    """Derive p, J, Jdot, B, C, g, d for ``robot`` with backend ``bk``.

    Parameters
    ----------
    robot : RobotSpec or Chain
        Validated DH spec, or the chain of any front end (:mod:`modelgen.chain`).
    bk : Backend
        :class:`~modelgen.symbolic.CasadiBackend` or :class:`~modelgen.symbolic.SympyBackend`.
    progress : callable, optional
        Called with a short message before each stage.
    """
    say = progress or (lambda _msg: None)
    spec = as_chain(robot)
    q, qd = bk.sym("q", spec.n), bk.sym("qd", spec.n)
    p, J, Jdot, B, C, g = _rigid_body_terms(spec, bk, q, qd, say)
    if spec.transmission is not None:
        if bk.name != "casadi":
            raise ValueError(f"{spec.name}: a transmission is derived in CasADi only")
        B = B + ca.DM(transmission.inertia_term(spec.transmission))
    d = _friction(bk, spec, qd)
    return SymbolicModel(spec, bk.name, q, qd, p, J, Jdot, B, C, g, d, C @ qd + g)


METHODS = ("auto", "trigpoly", "recursive", "spatial")
#: largest polynomial (terms) the expansion may build before it is abandoned for the recursive
#: forms (deterministic, so the same spec gives the same output on every machine): a dense
#: 5-joint arm peaks at 5,447; dense 6- and 7-joint arms pass it after about 10 s of CPU
EXPANSION_BUDGET = 8000
#: inputs of each term: q, qd, qdd
_TERM_INPUTS = {"p": "q", "J": "q", "Jdot": "q,qd", "B": "q", "C": "q,qd", "g": "q",
                "nle": "q,qd", "rnea": "q,qd,qdd"}


def _ops(expr: Any, inputs: list[Any]) -> int:
    f = ca.Function("f", inputs, [ca.densify(expr)], {"cse": True})
    return int(f.n_instructions() - f.nnz_in() - f.nnz_out())


def _candidates(spec: Chain, method: str, q: ca.SX, qd: ca.SX, qdd: ca.SX,
                say: Callable[[str], None], budget: int | None) -> dict[str, dict[str, Any]]:
    """Per term, its forms: ``recursive`` (:mod:`modelgen.recursive`) and ``expanded``
    (the trigonometric polynomials of :mod:`modelgen.trigpoly` in Horner form, abandoned
    past ``budget`` terms), as ``method`` asks."""
    n = spec.n
    zero = ca.SX.zeros(n)
    cands: dict[str, dict[str, Any]] = {k: {} for k in _TERM_INPUTS}
    if method in ("auto", "recursive"):
        say("recursive: Newton-Euler, composite rigid body, Christoffel C, tool kinematics")
        p, J, Jdot = recursive.tool_kinematics(spec, q, qd)
        C = recursive.coriolis(spec, q, qd)
        terms = {"p": p, "J": J, "Jdot": Jdot, "B": recursive.crba(spec, q), "C": C,
                 "g": recursive.rnea(spec, q, zero, zero), "nle": recursive.rnea(spec, q, qd, zero),
                 "rnea": recursive.rnea(spec, q, qd, qdd)}
        for k, v in terms.items():
            cands[k]["recursive"] = v
    if method in ("auto", "trigpoly"):
        say("trigonometric polynomials: canonical forms of p, J, Jdot, B, C, g")
        try:
            poly = derive_polynomial(spec, budget)
        except ExpansionBudgetExceeded as exc:
            say(f"expanded forms abandoned ({exc}): the recursive forms are used")
        else:
            say("converting to CasADi (Horner form)")
            pb = poly.backend_obj
            pb.budget = None  # the budget bounds the derivation; its results are kept
            nle = poly.C @ pb.sym("qd", n) + poly.g
            vals = pb.to_casadi([poly.p, poly.J, poly.Jdot, poly.B, poly.C, poly.g, nle], q, qd)
            for k, v in zip(("p", "J", "Jdot", "B", "C", "g", "nle"), vals, strict=True):
                cands[k]["expanded"] = v
            cands["rnea"]["expanded"] = cands["B"]["expanded"] @ qdd + cands["nle"]["expanded"]
    return cands


def _cheapest(cands: dict[str, dict[str, Any]], args: dict[str, ca.SX]
              ) -> tuple[dict[str, Any], dict[str, str]]:
    """Per term the form with fewer operations (ties: the expanded one), and its name."""
    chosen, forms = {}, {}
    for k, options in cands.items():
        ins = [args[a] for a in _TERM_INPUTS[k].split(",")]
        costs = {form: _ops(expr, ins) for form, expr in options.items()}
        best = min(costs, key=lambda f: (costs[f], f != "expanded"))  # ties: expanded
        chosen[k], forms[k] = options[best], best
    return chosen, forms


def derive_casadi(robot: RobotSpec | Chain, progress: Callable[[str], None] | None = None,
                  method: str = "auto",
                  expansion_budget: int | None = EXPANSION_BUDGET) -> SymbolicModel:
    """CasADi SX model: the form that is emitted as functions and C code.

    Parameters
    ----------
    robot : RobotSpec or Chain
        Validated DH spec, or the chain of any front end (:mod:`modelgen.chain`).
    progress : callable, optional
        Called with a short message before each stage.
    method : {"auto", "trigpoly", "recursive", "spatial"}
        ``auto`` (default) derives every term both ways and keeps, per term, the form with
        fewer operations: ``trigpoly``, the derivation over exact polynomials in the sines
        and cosines of the joint angles (:mod:`modelgen.trigpoly`) in Horner form, or
        ``recursive``, the O(n)-O(n^2) recursions of :mod:`modelgen.recursive`. Either
        can be forced; ``spatial`` keeps the expression trees of the plain spatial
        derivation (a reference).
    expansion_budget : int or None
        With ``auto``, the expansion is abandoned for the recursive forms as soon as one of
        its polynomials passes this many terms (:data:`EXPANSION_BUDGET`); None: no limit.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    spec = as_chain(robot)
    if method == "spatial":
        return derive(spec, CasadiBackend(), progress)
    say = progress or (lambda _msg: None)
    bk, n = CasadiBackend(), spec.n
    q, qd, qdd, tau = (bk.sym(name, n) for name in ("q", "qd", "qdd", "tau"))
    args = {"q": q, "qd": qd, "qdd": qdd}
    cands = _candidates(spec, method, q, qd, qdd, say,
                        expansion_budget if method == "auto" else None)
    if spec.transmission is not None:  # the motors behind the gears: R^T diag(I_m) R
        M = ca.DM(transmission.inertia_term(spec.transmission))
        for form in cands["B"]:
            cands["B"][form] = cands["B"][form] + M
        for form in cands["rnea"]:
            cands["rnea"][form] = cands["rnea"][form] + M @ qdd
    say("choosing, per term, the form with fewer operations")
    chosen, forms = _cheapest(cands, args)
    fd = spd_solve(chosen["B"], tau - chosen["nle"])
    forms["fd"] = f"B ({forms['B']}) + LDL^T"
    parts = ("p", "J", "Jdot", "B", "C", "g")
    sets = {"per term": tuple(chosen[k] for k in parts)}
    for form in ("expanded", "recursive"):
        if all(form in cands[k] for k in parts):
            sets[form] = tuple(cands[k][form] for k in parts)
    cost = {name: int(ca.Function("t", [q, qd], [ca.densify(e) for e in exprs], {"cse": True})
                      .n_instructions()) for name, exprs in sets.items()}
    best = min(cost, key=lambda name: (cost[name], name != "expanded"))
    forms["terms"] = best
    R, Jg, drift = recursive.tool_frame(spec, q, qd)
    forms.update(R="recursive", Jg="recursive", Jg_drift="recursive", frames="recursive")
    origins = [p for _, p in kinematics.forward_kinematics(bk, spec, q)]
    frames = ca.horzcat(ca.SX.zeros(3), *origins, chosen["p"])
    Y, base = _identification(spec, q, qd, qdd, say)
    say("Slotine-Li regressor: Newton-Euler with the velocity products symmetrised")
    qd_r = bk.sym("qd_r", n)
    Y_sl = regressor.regressor(spec, q, qd, qdd, qd_r)
    theta, s = bk.sym("theta", Y_sl.shape[1]), bk.sym("s", n)
    tau_sl, grad, form = regressor.slotine_li_terms(spec, q, qd, qd_r, qdd, theta, s, Y_sl)
    forms.update(regressor="recursive", base_regressor="recursive", regressor_sl="recursive",
                 slotine_li=form)
    return SymbolicModel(spec, "casadi", q, qd, chosen["p"], chosen["J"], chosen["Jdot"],
                         chosen["B"], chosen["C"], chosen["g"], _friction(bk, spec, qd),
                         chosen["nle"], qdd, tau, chosen["rnea"], fd, forms, sets[best],
                         R, Jg, drift, frames, Y, base, qd_r, Y_sl, (theta, s, tau_sl, grad))


def _identification(spec: Chain, q: ca.SX, qd: ca.SX, qdd: ca.SX,
                    say: Callable[[str], None]) -> tuple[ca.SX, BaseParameters]:
    """The regressor and its base parameters (raises BaseParameterError without a clear
    rank)."""
    say("regressor: Newton-Euler over symbolic parameters; base parameters by QR")
    Y = regressor.regressor(spec, q, qd, qdd)
    motors = regressor.motor_count(spec)
    base = base_parameters(ca.Function("Y", [q, qd, qdd], [Y]),
                           regressor.parameter_names(spec.n, motors),
                           regressor.parameter_values(spec),
                           priority=regressor.priority(spec.n, motors))
    return Y, base


@dataclass(frozen=True)
class PolynomialModel:
    """p, J, Jdot, B, C, g as exact polynomials (see :mod:`modelgen.trigpoly`)."""

    backend_obj: PolyBackend
    """The backend, whose ring and generators the polynomials live in."""
    p: Any
    """Tool-point position."""
    J: Any
    """Translational Jacobian."""
    Jdot: Any
    """Its time derivative."""
    B: Any
    """Inertia matrix."""
    C: Any
    """Coriolis matrix (Christoffel form)."""
    g: Any
    """Gravity torques."""


def derive_polynomial(robot: RobotSpec | Chain, budget: int | None = None) -> PolynomialModel:
    """Run the derivation (friction excepted) over exact trigonometric polynomials.

    Raises
    ------
    ExpansionBudgetExceeded
        When a polynomial passes ``budget`` terms.
    """
    spec = as_chain(robot)
    bk = PolyBackend(spec, budget)
    q, qd = bk.sym("q", spec.n), bk.sym("qd", spec.n)
    return PolynomialModel(bk, *_rigid_body_terms(spec, bk, q, qd, lambda _msg: None))


def derive_sympy(robot: RobotSpec | Chain) -> SymbolicModel:
    """SymPy model for display and LaTeX (unsimplified; apply ``sympy.trigsimp`` per entry).

    Examples
    --------
    >>> import sympy as sp
    >>> from modelgen.spec import load_spec, shipped_spec_path
    >>> m = derive_sympy(load_spec(shipped_spec_path("planar2r")))
    >>> sp.trigsimp(m.g[1]).has(m.q[0])
    True
    """
    return derive(robot, SympyBackend())
