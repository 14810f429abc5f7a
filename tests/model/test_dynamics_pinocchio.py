"""Generated terms against Pinocchio (an independent implementation) at random states.

Every term in every form (expanded polynomials, recursive algorithms, the plain spatial
derivation, and the automatic per-term choice) on every shipped and test arm, at 100 random
states, to 1e-9 relative: fk, J, Jdot qd, B, C (against computeCoriolisMatrix), g, nle,
rnea (against pin.rnea), fd (against pin.aba), and the tool frame's R, geometric Jacobian
(computeFrameJacobian, LOCAL_WORLD_ALIGNED) and drift (the frame's classical acceleration).
"""

from __future__ import annotations

import zlib

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from modelgen.derive import _ops, derive_casadi
from tests.helpers import random_states
from tests.pinocchio_ref import PinocchioArm

RTOL = 1e-9
SPARSE = ["puma3", "puma560", "smart3", "planar2r", "rprr_modified", "arm7_standard"]


def _close(ours: np.ndarray, ref: np.ndarray, what: str) -> None:
    scale = max(1.0, float(np.max(np.abs(ref))))
    err = float(np.max(np.abs(ours.reshape(ref.shape) - ref))) / scale
    assert err < RTOL, f"{what}: relative error {err:.2e}"


def _check(robot: str, method: str, specs) -> None:
    spec = specs[robot]
    m = derive_casadi(spec, method=method)
    f = ca.Function("f", [m.q, m.qd], [m.p, m.J, m.Jdot @ m.qd, m.B, m.C, m.g, m.nle])
    dyn = frame = None
    if m.rnea is not None:
        dyn = ca.Function("d", [m.q, m.qd, m.qdd, m.tau], [m.rnea, m.fd])
        frame = ca.Function("fr", [m.q, m.qd], [m.R, m.Jg, m.Jg_drift])
    arm = PinocchioArm(spec)
    rng = np.random.default_rng(zlib.crc32(robot.encode()))
    for k, (q, qd) in enumerate(random_states(spec.n, 100, seed=zlib.crc32(robot.encode()))):
        if robot == "rprr_modified":
            q[1] = 0.5 * q[1] / np.pi  # prismatic travel within +-0.5 m
        ref = arm.terms(q, qd)
        ours = [np.array(x) for x in f(q, qd)]
        for name, val in zip(["fk", "J", "Jdot_qd", "B", "C", "g", "nle"], ours, strict=True):
            _close(val, ref[name], f"{robot} {method} state {k} {name}")
        if frame is not None:
            for name, val in zip(["R", "Jg", "Jg_drift"], frame(q, qd), strict=True):
                _close(np.array(val), ref[name], f"{robot} {method} state {k} {name}")
        if dyn is not None:
            qdd, tau = rng.uniform(-5, 5, spec.n), rng.uniform(-20, 20, spec.n)
            tau_ours, qdd_ours = (np.array(x).ravel() for x in dyn(q, qd, qdd, tau))
            _close(tau_ours, pin.rnea(arm.model, arm.data, q, qd, qdd), f"{robot} {k} rnea")
            _close(qdd_ours, pin.aba(arm.model, arm.data, q, qd, tau), f"{robot} {k} fd/aba")


@pytest.mark.parametrize("method", ["auto", "trigpoly", "recursive", "spatial"])
@pytest.mark.parametrize("robot", [*SPARSE, "dense3"])
def test_terms_match_pinocchio(robot, method, specs):
    _check(robot, method, specs)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["dense5", "dense6", "dense7"])
def test_dense_arms_match_pinocchio(robot, specs):
    _check(robot, "auto", specs)


@pytest.mark.parametrize("robot", ["smart3", "puma560"])
def test_auto_keeps_the_cheaper_form(robot, specs):
    """auto never costs more operations than either forced form, term by term, and the
    manifest's form names the one it kept."""
    forced = {f: derive_casadi(specs[robot], method=f) for f in ("trigpoly", "recursive")}
    auto = derive_casadi(specs[robot])
    args = {"B": "q", "C": "q,qd", "g": "q", "nle": "q,qd", "rnea": "q,qd,qdd"}
    for term, ins in args.items():
        def ops(m, term=term, ins=ins):
            return _ops(getattr(m, term), [getattr(m, a) for a in ins.split(",")])
        costs = {f: ops(m) for f, m in forced.items()}
        assert ops(auto) == min(costs.values()), term
        form = {"trigpoly": "expanded", "recursive": "recursive"}
        assert costs[next(f for f in costs if form[f] == auto.forms[term])] == ops(auto), term
