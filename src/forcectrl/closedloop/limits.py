"""Joint limits in a run: where a joint leaves its position, velocity or effort limit.

The limits are the model's (:attr:`forcectrl.model.loader.RobotModel.joint_limits`: a URDF's
``<limit>``, or ``limits`` in a DH spec). A run records the first sample at which each joint
leaves each of its limits, and the largest excursion, in ``metrics.json`` (``limits``) and
warns, naming the joint, the time and the value.

Examples
--------
>>> import numpy as np
>>> t = np.array([0.0, 0.1, 0.2])
>>> q = np.array([[0.0], [0.5], [1.2]])
>>> ev = limit_events({"j1": {"lower": -1.0, "upper": 1.0}}, ["j1"], t, q, 0 * q, 0 * q)
>>> ev[0]["kind"], ev[0]["t"], ev[0]["worst"]
('position', 0.2, 1.2)
>>> limit_warning(ev[0])
'joint j1 left its position limit at t = 0.2 s: 1.2 > upper 1 (worst 1.2)'
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["limit_events", "limit_warning", "stop_events", "stop_warning"]


def limit_events(limits: Mapping[str, Mapping[str, float]], names: Sequence[str],
                 t: np.ndarray, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> list[dict]:
    """The first exceedance of every joint's position, velocity and effort limit.

    Parameters
    ----------
    limits : mapping
        ``lower``, ``upper``, ``velocity``, ``effort`` by joint name (any may be missing).
    names : sequence of str
        The joints, base to tip (the columns of q, qd, u).
    t, q, qd, u : arrays
        Times (N,), positions, velocities and the torques the plant received (N, n).

    Returns
    -------
    list of dict
        ``{joint, kind, t, value, bound, limit, worst}`` per joint and kind that left its
        limit: the first time and value, which bound (``lower``, ``upper``, ``velocity``,
        ``effort``) and its limit, and the worst value over the run.
    """
    out = []
    for i, name in enumerate(names):
        lim = limits.get(name) or {}
        checks = []
        if "lower" in lim:
            checks.append(("position", "lower", q[:, i] < lim["lower"], q[:, i], np.argmin))
        if "upper" in lim:
            checks.append(("position", "upper", q[:, i] > lim["upper"], q[:, i], np.argmax))
        if "velocity" in lim:
            checks.append(("velocity", "velocity", np.abs(qd[:, i]) > lim["velocity"],
                           qd[:, i], lambda v: np.argmax(np.abs(v))))
        if "effort" in lim:
            checks.append(("effort", "effort", np.abs(u[:, i]) > lim["effort"] * (1 + 1e-12),
                           u[:, i], lambda v: np.argmax(np.abs(v))))
        for kind, bound, over, values, worst in checks:
            if not over.any():
                continue
            k = int(np.argmax(over))
            out.append({"joint": name, "kind": kind, "bound": bound, "t": float(t[k]),
                        "value": float(values[k]), "limit": float(lim[bound]),
                        "worst": float(values[worst(values)])})
    return out


def limit_warning(event: Mapping) -> str:
    """One line for a :func:`limit_events` entry."""
    sign = {"lower": "<", "upper": ">"}.get(event["bound"], "beyond")
    bound = (f"{event['bound']} {event['limit']:g}" if event["bound"] in ("lower", "upper")
             else f"+-{event['limit']:g}")
    return (f"joint {event['joint']} left its {event['kind']} limit at t = {event['t']:g} s: "
            f"{event['value']:.4g} {sign} {bound} (worst {event['worst']:.4g})")


def stop_events(stops: Sequence, names: Sequence[str], t: np.ndarray,
                q: np.ndarray) -> list[dict]:
    """Where the plant's joint stops (:class:`forcectrl.closedloop.scenario.JointStop`) held a
    joint.

    Returns
    -------
    list of dict
        ``{joint, bound, limit, t, samples, time, depth}`` per stop a joint pressed into:
        the bound (``lower``, ``upper``) and its value, the first time, the samples and the
        time (s) spent in it, and the deepest excursion past the limit (rad or m).
    """
    out = []
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    for st in stops:
        x = q[:, st.joint]
        for bound, limit, depth in (("lower", st.lower, st.lower - x),
                                    ("upper", st.upper, x - st.upper)):
            inside = depth > 0
            if not inside.any():
                continue
            k = int(np.argmax(inside))
            out.append({"joint": names[st.joint], "bound": bound, "limit": float(limit),
                        "t": float(t[k]), "samples": int(inside.sum()),
                        "time": float(inside.sum() * dt), "depth": float(depth.max())})
    return out


def stop_warning(event: Mapping) -> str:
    """One line for a :func:`stop_events` entry."""
    return (f"joint {event['joint']} reached its {event['bound']} stop ({event['limit']:g}) at "
            f"t = {event['t']:g} s and was held there for {event['time']:.3g} s, at most "
            f"{event['depth']:.3g} past the limit")
