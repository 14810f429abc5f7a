"""Generated terms against Pinocchio (an independent implementation) at random states."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from modelgen.derive import derive_casadi
from tests.conftest import random_states
from tests.pinocchio_ref import PinocchioArm

RTOL = 1e-9


def _close(ours: np.ndarray, ref: np.ndarray, what: str) -> None:
    scale = max(1.0, float(np.max(np.abs(ref))))
    err = float(np.max(np.abs(ours.reshape(ref.shape) - ref))) / scale
    assert err < RTOL, f"{what}: relative error {err:.2e}"


@pytest.mark.parametrize("method", ["trigpoly", "spatial"])
@pytest.mark.parametrize("robot", ["puma3", "puma560", "smart3", "planar2r",
                                   "rprr_modified", "arm7_standard"])
def test_terms_match_pinocchio(robot, method, specs):
    spec = specs[robot]
    m = derive_casadi(spec, method=method)
    f = ca.Function("f", [m.q, m.qd], [m.p, m.J, m.Jdot @ m.qd, m.B, m.C, m.g, m.nle])
    arm = PinocchioArm(spec)
    for k, (q, qd) in enumerate(random_states(spec.n, 100, seed=hash(robot) % 1000)):
        if robot == "rprr_modified":
            q[1] = 0.5 * q[1] / np.pi  # prismatic travel within +-0.5 m
        ref = arm.terms(q, qd)
        ours = [np.array(x) for x in f(q, qd)]
        for name, val in zip(["fk", "J", "Jdot_qd", "B", "C", "g", "nle"], ours, strict=True):
            _close(val, ref[name], f"{robot} state {k} {name}")
