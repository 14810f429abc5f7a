"""Tool orientation: roll-pitch-yaw angles and the quaternion orientation error.

Conventions (shared by the robot spec's ``tool_rpy``, the scenario's ``start.rpy`` and the
controller): ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (URDF's), and the orientation error of the
full-pose task is ``e_O``, the vector part of the unit quaternion of ``R_d R_e^T`` taken
with ``eta >= 0`` (Siciliano et al., *Robotics: Modelling, Planning and Control*, eqs.
(2.34) and (3.91)). For a small error it is half the rotation vector that takes R_e to R_d.

The functions work on numbers (numpy) and on CasADi symbols alike.

Examples
--------
>>> import numpy as np
>>> from forcectrl.symbolic.orientation import orientation_error, rpy_matrix
>>> R = rpy_matrix([np.pi, 0, 0])
>>> (np.round(R @ [0, 0, 1], 12) + 0.0).tolist()
[0.0, 0.0, -1.0]
>>> e = orientation_error(rpy_matrix([0, 0, 0.2]), np.eye(3))
>>> np.round(e, 6).tolist()  # sin(0.1) about z
[0.0, 0.0, 0.099833]
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["axis_error", "matrix_rpy", "orientation_error", "rpy_matrix"]


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` for ``rpy = [roll, pitch, yaw]`` (rad), 3x3."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def matrix_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """``[roll, pitch, yaw]`` of a rotation matrix, the inverse of
    :func:`rpy_matrix` (``Rz(yaw) Ry(pitch) Rx(roll)``;
    pitch in ``[-pi/2, pi/2]``, yaw 0 at the poles). Zeros of round-off size are 0."""
    R = np.asarray(R, dtype=float)
    pitch = float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))
    if np.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: roll takes the whole turn
        roll, yaw = float(np.arctan2(-R[1, 2], R[1, 1])), 0.0
    else:
        roll = float(np.arctan2(R[2, 1], R[2, 2]))
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    return tuple(0.0 if abs(a) < 1e-12 else a for a in (roll, pitch, yaw))


def _sign(x: Any) -> Any:
    """+1 for x >= 0, -1 otherwise (``sign(0) = 1`` so a half turn has a definite axis)."""
    return ca.if_else(x >= 0, 1, -1)


def orientation_error(R_d: Any, R_e: Any) -> Any:
    """e_O: the vector part of the unit quaternion of ``R_d R_e^T`` with ``eta >= 0``.

    Parameters
    ----------
    R_d, R_e : (3, 3) array or casadi.SX/MX
        Desired and actual tool rotation (base frame).

    Returns
    -------
    (3,) ndarray for numeric input, a 3x1 CasADi expression otherwise
        ``eps = 1/2 [sgn(r32 - r23) sqrt(r11 - r22 - r33 + 1), sgn(r13 - r31)
        sqrt(r22 - r33 - r11 + 1), sgn(r21 - r12) sqrt(r33 - r11 - r22 + 1)]`` of
        ``R = R_d R_e^T`` beyond 120 degrees (no division by a small eta), and the
        equal, smooth ``(r32 - r23, r13 - r31, r21 - r12) / (4 eta)`` up to it.
    """
    numeric = isinstance(R_d, np.ndarray | list) and isinstance(R_e, np.ndarray | list)
    Rd = ca.DM(np.asarray(R_d, dtype=float)) if numeric else R_d
    Re = ca.DM(np.asarray(R_e, dtype=float)) if numeric else R_e
    R = Rd @ Re.T

    def half_root(x: Any) -> Any:
        return 0.5 * ca.sqrt(ca.fmax(x, 0))  # rounding may take 1 + ... below 0

    skew = ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
    eta = half_root(R[0, 0] + R[1, 1] + R[2, 2] + 1)
    near_half_turn = ca.vertcat(
        _sign(skew[0]) * half_root(R[0, 0] - R[1, 1] - R[2, 2] + 1),
        _sign(skew[1]) * half_root(R[1, 1] - R[2, 2] - R[0, 0] + 1),
        _sign(skew[2]) * half_root(R[2, 2] - R[0, 0] - R[1, 1] + 1))
    # up to 120 degrees (eta >= 1/2), the smooth form skew / (4 eta); beyond, the roots
    eps = ca.if_else(eta >= 0.5, skew / (4 * ca.fmax(eta, 0.5)), near_half_turn)
    return np.asarray(ca.DM(eps)).ravel() if numeric else eps


def axis_error(R_d: Any, R_e: Any) -> Any:
    """The approach-axis error of the ``axis`` task: ``z_e x z_d``, the turn (axis times
    the sine of the angle) that takes the tool's z axis z_e onto the desired z_d, the third
    columns of R_e and R_d; the tool's roll about z_e is free (numbers or symbols)."""
    numeric = isinstance(R_d, np.ndarray | list) and isinstance(R_e, np.ndarray | list)
    if numeric:
        return np.cross(np.asarray(R_e, dtype=float)[:, 2], np.asarray(R_d, dtype=float)[:, 2])
    return ca.cross(R_e[:, 2], R_d[:, 2])
