"""Independent reference: the same DH chain built in Pinocchio.

Each joint of the spec becomes a Pinocchio revolute (RZ) or prismatic (PZ) joint; the
constant parts of the DH transform become joint placements and body placements, the
rotor inertia becomes ``model.armature``. Nothing here uses modelgen's kinematics.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from modelgen.spec import RobotSpec


def _rx(a: float) -> pin.SE3:
    return pin.SE3(pin.utils.rotate("x", a), np.zeros(3))


def _rz(a: float) -> pin.SE3:
    return pin.SE3(pin.utils.rotate("z", a), np.zeros(3))


def _t(x: float, y: float, z: float) -> pin.SE3:
    return pin.SE3(np.eye(3), np.array([x, y, z]))


class PinocchioArm:
    """Pinocchio model and data of a spec, with helpers returning eq. (1)-(2) terms."""

    def __init__(self, spec: RobotSpec) -> None:
        model = pin.Model()
        model.gravity.linear = np.array(spec.gravity, dtype=float)
        parent, placement = 0, pin.SE3.Identity()
        armature = []
        for i, j in enumerate(spec.joints):
            if spec.convention == "standard":
                joint_placement = placement
                # after the joint motion about/along z_{i-1}: fixed Rz(theta) Tz(d) Tx(a) Rx(alpha)
                fixed = (_t(0, 0, j.d) if j.type == "revolute" else _rz(j.theta)) * \
                        (_rz(j.theta) if j.type == "revolute" else _t(0, 0, j.d)) * \
                        _t(j.a, 0, 0) * _rx(j.alpha)
            else:
                joint_placement = placement * _rx(j.alpha) * _t(j.a, 0, 0)
                fixed = _rz(j.theta) * _t(0, 0, j.d)
            jmodel = pin.JointModelRZ() if j.type == "revolute" else pin.JointModelPZ()
            jid = model.addJoint(parent, jmodel, joint_placement, f"j{i + 1}")
            inertia = pin.Inertia(j.mass, np.array(j.com), j.inertia_matrix)
            model.appendBodyToJoint(jid, fixed.act(inertia), pin.SE3.Identity())
            armature.append(j.rotor_inertia)
            parent, placement = jid, fixed
        tool = placement * pin.SE3(pin.rpy.rpyToMatrix(*spec.tool_rpy), np.array(spec.tool))
        self.frame_id = model.addFrame(
            pin.Frame("tool", parent, 0, tool, pin.FrameType.OP_FRAME))
        model.armature = np.array(armature)
        self.model, self.data = model, model.createData()

    def terms(self, q: np.ndarray, qd: np.ndarray) -> dict[str, np.ndarray]:
        """The eq. (1)-(2) terms of this arm at (q, qd), see :func:`pinocchio_terms`."""
        return pinocchio_terms(self.model, self.data, self.frame_id, q, qd)


def pinocchio_terms(m: pin.Model, d: pin.Data, f: int, q: np.ndarray, qd: np.ndarray
                    ) -> dict[str, np.ndarray]:
    """fk, J, Jdot*qd, B, C, g, nle (C qd + g by Newton-Euler), the tool frame's R, its
    geometric Jacobian (LOCAL_WORLD_ALIGNED, linear rows on top) and drift at (q, qd), for
    frame f of any Pinocchio model (q in Pinocchio's own coordinates)."""
    B = pin.crba(m, d, q)
    B = np.triu(B) + np.triu(B, 1).T
    C = pin.computeCoriolisMatrix(m, d, q, qd).copy()
    g = pin.computeGeneralizedGravity(m, d, q).copy()
    nle = pin.nonLinearEffects(m, d, q, qd).copy()
    pin.forwardKinematics(m, d, q, qd, np.zeros(m.nv))
    pin.updateFramePlacements(m, d)
    p = d.oMf[f].translation.copy()
    R = d.oMf[f].rotation.copy()
    Jg = pin.computeFrameJacobian(m, d, q, f, pin.LOCAL_WORLD_ALIGNED).copy()
    pin.forwardKinematics(m, d, q, qd, np.zeros(m.nv))
    acc = pin.getFrameClassicalAcceleration(m, d, f, pin.LOCAL_WORLD_ALIGNED)
    return {"fk": p, "J": Jg[:3], "Jdot_qd": acc.linear.copy(), "B": B, "C": C, "g": g,
            "nle": nle, "R": R, "Jg": Jg,
            "Jg_drift": np.concatenate([acc.linear, acc.angular])}


def urdf_model(chain) -> pin.Model:
    """Pinocchio's own URDF parser on the file a URDF chain was read from, reduced to the
    chain's joints (the others locked at their neutral position), with the chain's
    gravity."""
    model = pin.buildModelFromUrdf(chain.inputs[-1].path)
    keep = {j.name for j in chain.joints}
    lock = [i for i in range(1, model.njoints) if model.names[i] not in keep]
    if lock:
        model = pin.buildReducedModel(model, lock, pin.neutral(model))
    model.gravity.linear = np.array(chain.gravity, dtype=float)
    return model
