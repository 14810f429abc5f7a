"""Start poses: joint solutions of a tool pose, found from several seeded initial guesses.

A scenario's ``start.seed`` is optional: without it, :func:`find_poses` runs the inverse
kinematics of :func:`inverse_kinematics` from the zero configuration and
from :data:`N_SEEDS` initial guesses drawn (seeded, so the same every time) inside the joint
position limits (``[-pi, pi]`` for a revolute joint without limits, ``[-1, 1]`` m for a
prismatic one). Each solution's revolute angles are moved by whole turns into their limits
(:func:`wrap_angles`; the turn that leaves the joint farthest from them), then judged.
:func:`best_pose` returns the first of the ranking: the solutions inside the limits first,
then (n = m) the largest margin to a limit, cond(J) breaking ties, or (n > m, where the
solutions form a family whose smallest margin says little about its posture) the one nearest
the middle of the limits, cond(J) breaking ties. A full pose with no solution inside the
limits may have one with the tool turned about its own z axis, the approach axis that a
plane's normal fixes (:func:`turned_poses`). ``forcectrl pose`` prints them.

Examples
--------
>>> from forcectrl import load_model
>>> m = load_model("smart3", backend="serialized")
>>> best = best_pose(m, [0.80, -0.125, 0.80])
>>> bool(abs(m.fk(best.q) - [0.80, -0.125, 0.80]).max() < 1e-9), best.within_limits
(True, True)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from forcectrl.model.loader import RobotModel
from forcectrl.symbolic.layout import task_dimension
from forcectrl.symbolic.orientation import matrix_rpy, orientation_error, rpy_matrix

__all__ = ["ENOUGH_MARGIN", "N_SEEDS", "TURNS", "Motion", "PoseSolution", "best_pose",
           "find_poses", "inverse_kinematics", "position_limits",
           "seeds_for", "task_error", "task_jacobian", "turned_poses",
           "wrap_angles"]

#: seeded initial guesses tried besides the zero configuration (and any given seed)
N_SEEDS = 24


@dataclass(frozen=True)
class PoseSolution:
    """One joint solution of a tool pose."""

    q: tuple[float, ...]
    """The joint values (rad, m)."""
    seed: tuple[float, ...]
    """The initial guess the inverse kinematics started from."""
    cond: float
    """cond(J) of the task Jacobian (3 x n for the position, 6 x n for the pose)."""
    within_limits: bool
    """Whether every joint lies inside its position limits (True where there are none)."""
    margin: float
    """The smallest distance of a joint to one of its position limits (rad or m; inf
    without limits; negative outside)."""
    middle: float
    """RMS distance to the middle of the limits, each joint scaled by half its range (0 at
    the middle, 1 at a limit; 0 for joints without limits)."""
    R: tuple[tuple[float, ...], ...]
    """The tool frame's rotation: its x, y, z axes are the columns, in the base frame."""
    path_margin: float = np.inf
    """The smallest joint margin to a limit along the task's motion from this solution
    (the inverse kinematics followed along it; -inf where it loses the path), the start's
    own margin without a motion."""
    blocked: str = ""
    """Why the arm's links are in the way at the start or along the motion (a link below
    the base plane of a URDF arm, or inside the plane the tool presses on); empty when
    clear."""

    @property
    def clear(self) -> bool:
        """No link in the way (:attr:`blocked` empty)."""
        return not self.blocked


def _axis_basis(R: np.ndarray) -> np.ndarray:
    """The rows x_e^T, y_e^T of the tool frame: the plane a rotation of the approach axis
    z_e moves in (a turn about z_e leaves it alone)."""
    return R[:, :2].T


def task_jacobian(model: RobotModel, q: np.ndarray, orientation: str) -> np.ndarray:
    """The m x n task Jacobian: J (``none``), the geometric Jacobian Jg (``full``), or
    ``[J; S J_o]`` for the approach axis (``axis``, m = 5: S the tool frame's x and y
    rows, J_o Jg's angular rows)."""
    if orientation == "none":
        return model.J(q)
    Jg = model.Jg(q)
    if orientation == "full":
        return Jg
    return np.vstack([Jg[:3], _axis_basis(model.R(q)) @ Jg[3:]])


def task_error(model: RobotModel, q: np.ndarray, target: np.ndarray,
               R_d: np.ndarray | None, orientation: str) -> np.ndarray:
    """The task's error at q: ``target - p`` and, for ``full``, ``2 e_O(R_d, R)`` (twice the
    quaternion error is the rotation vector to first order), for ``axis`` ``S (z_e x z_d)``
    (the turn that brings the tool's approach axis z_e onto z_d, in the tool's x-y plane)."""
    err = target - model.fk(q)
    if orientation == "none":
        return err
    R = model.R(q)
    if orientation == "full":
        return np.concatenate([err, 2 * orientation_error(R_d, R)])
    return np.concatenate([err, _axis_basis(R) @ np.cross(R[:, 2], R_d[:, 2])])


def inverse_kinematics(model: RobotModel, target: np.ndarray, seed: np.ndarray,
                       R_d: np.ndarray | None = None, tol: float = 1e-12,
                       max_iter: int = 100, orientation: str | None = None) -> np.ndarray:
    """Newton iterations from ``seed`` on the tool position (and orientation, with R_d).

    The residual is :func:`task_error`: ``target - p(q)`` (m = 3), with ``R_d`` the full
    pose (m = 6) or, with ``orientation="axis"``, the approach axis (m = 5); the step the
    minimum-norm least-squares solution with :func:`task_jacobian`, so that for n > m the
    solution stays near the seed.

    Raises
    ------
    ValueError
        If the iteration does not reach ``target`` (an unreachable pose or a singular
        Jacobian on the way).
    """
    task = orientation or ("full" if R_d is not None else "none")
    q = np.array(seed, dtype=float)
    for _ in range(max_iter):
        err = task_error(model, q, target, R_d, task)
        if np.linalg.norm(err) < tol:
            return q
        J = task_jacobian(model, q, task)
        if np.linalg.cond(J) > 1e10:
            raise ValueError(f"singular Jacobian at q = {np.round(q, 6).tolist()}")
        step = np.linalg.lstsq(J, err, rcond=None)[0]
        q = q + step * min(1.0, 0.5 / max(np.linalg.norm(step), 1e-300))
    raise ValueError(f"Newton did not converge (residual {np.linalg.norm(err):.3g} "
                     f"after {max_iter} iterations)")


def position_limits(model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's lower and upper position limit (-inf, inf where none)."""
    lim = model.joint_limits
    lo = np.array([lim.get(j, {}).get("lower", -np.inf) for j in model.joint_names], float)
    hi = np.array([lim.get(j, {}).get("upper", np.inf) for j in model.joint_names], float)
    return lo, hi


def _margin(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The smallest distance of a joint to one of its limits (negative outside)."""
    return float(np.min(np.minimum(q - lo, hi - q)))


def _ranges(model: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower and upper position limits per joint (+-inf where none) and the sampling box."""
    lo, hi = position_limits(model)
    prismatic = [j.get("type") == "prismatic" for j in model.manifest["chain"]["joints"]]
    default = np.where(prismatic, 1.0, np.pi)
    box_lo = np.where(np.isfinite(lo), lo, -default)
    box_hi = np.where(np.isfinite(hi), hi, default)
    return lo, hi, np.stack([box_lo, box_hi])


def seeds_for(model: RobotModel, count: int = N_SEEDS, seed: int = 0) -> list[np.ndarray]:
    """The zero configuration (clipped into the limits) and ``count`` seeded random guesses
    inside the position limits."""
    _, _, box = _ranges(model)
    rng = np.random.default_rng(seed)
    zero = np.clip(np.zeros(model.n), box[0], box[1])
    return [zero] + [rng.uniform(box[0], box[1]) for _ in range(count)]


def wrap_angles(model: RobotModel, q: Sequence[float]) -> np.ndarray:
    """``q`` with every revolute joint's angle moved by whole turns: into its position limits
    where a turn brings it there (of the turns that do, the one farthest from both limits),
    else the turn nearest them; into ``[-pi, pi)`` for a joint without limits. Prismatic
    joints are left alone. The tool's pose is the same (to round-off)."""
    lo, hi = position_limits(model)
    revolute = [j.get("type") != "prismatic" for j in model.manifest["chain"]["joints"]]
    out = np.array(q, dtype=float)
    turn = 2 * np.pi
    for i in np.flatnonzero(revolute):
        x = out[i]
        if np.isfinite(lo[i]) and np.isfinite(hi[i]):
            k0 = np.round(((lo[i] + hi[i]) / 2 - x) / turn)
            out[i] = max((x + k * turn for k in (k0 - 1, k0, k0 + 1)),
                         key=lambda y, i=i: min(y - lo[i], hi[i] - y))
        else:
            y = (x + np.pi) % turn - np.pi
            y = y + turn if np.isfinite(lo[i]) and y < lo[i] else y
            out[i] = y - turn if np.isfinite(hi[i]) and y > hi[i] else y
    return out


def _on_the_circle(model: RobotModel) -> np.ndarray:
    """The joints whose angle is compared on the circle: revolute without limits (its -pi
    and pi are one angle; one with limits keeps its turns apart, since they are different
    places within its stops)."""
    lo, hi = position_limits(model)
    revolute = np.array([j.get("type") != "prismatic" for j in model.manifest["chain"]["joints"]])
    return revolute & ~(np.isfinite(lo) & np.isfinite(hi))


def _same_configuration(a: Sequence[float], b: Sequence[float], circle: np.ndarray,
                        atol: float = 1e-6) -> bool:
    """Whether two joint vectors are one configuration: within ``atol``, the ``circle``
    joints (:func:`_on_the_circle`) compared on the circle."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d[circle] = (d[circle] + np.pi) % (2 * np.pi) - np.pi
    return bool(np.all(np.abs(d) <= atol))


#: margins to a limit beyond this (rad, m) along the motion are all enough: past it the
#: ranking's other criteria decide
ENOUGH_MARGIN = 0.2
#: how far (m) a link's origin may sit past the base plane or the pressed plane
_CLEARANCE = 1e-3


@dataclass(frozen=True)
class Motion:
    """What the start is for: the tool's later points (the task's straight stroke) at the
    same orientation, and the plane it presses on, which the arm's links must stay out of.
    """

    points: tuple[tuple[float, float, float], ...] = ()
    """Tool points after the start, in order (m)."""
    plane: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    """(unit normal pointing to free space, a point of the plane), or None."""

    @classmethod
    def along(cls, start: Sequence[float], displacement: Sequence[float],
              plane: tuple | None = None) -> Motion:
        """Ten points along the straight stroke from ``start`` by ``displacement`` (the
        start itself excluded), and the pressed ``plane``."""
        p0, dp = np.asarray(start, dtype=float), np.asarray(displacement, dtype=float)
        return cls(tuple(tuple(float(x) for x in p0 + s * dp)
                         for s in np.linspace(0.1, 1.0, 10)), plane)


def _blocked(model: RobotModel, q: np.ndarray, plane: tuple | None) -> str:
    """Why the links are in the way at q: a link frame's origin below the base plane (for a
    URDF arm, whose base link is its mount, REP 103; a DH base frame need not be), or (but
    the last link's and the tool's, which press) past the plane the tool presses on, where
    the arm's base is on the plane's free side."""
    P = np.asarray(model.frames(q), dtype=float).reshape(-1, 3)
    links = P[2:-1]  # the link frames past the first joint's, without the tool point
    g = np.asarray(model.gravity, dtype=float)
    if model.manifest["chain"].get("front_end") == "urdf" and np.linalg.norm(g) > 0:
        up = -g / np.linalg.norm(g)
        height = links @ up
        k = int(np.argmin(height))
        if height[k] < -_CLEARANCE:
            return (f"link {k + 2}'s frame {height[k]:+.3g} m below the base plane (the "
                    f"arm's mount)")
    if plane is not None:
        # only where the base itself is on the free side: a base behind the infinite plane
        # (an arm beside a table it presses on) says the surface is a patch, not a wall
        n, p0 = np.asarray(plane[0], dtype=float), np.asarray(plane[1], dtype=float)
        depth = (links[:-1] - p0) @ n
        if (P[1] - p0) @ n > 0 and depth.size and depth.min() < -_CLEARANCE:
            k = int(np.argmin(depth))
            return f"link {k + 2}'s frame {-depth[k]:.3g} m inside the plane the tool presses on"
    return ""


def _along(model: RobotModel, q: np.ndarray, motion: Motion, R_d: np.ndarray | None,
           task: str, lo: np.ndarray, hi: np.ndarray) -> tuple[float, str]:
    """The smallest margin to the limits ``lo``, ``hi``, and the first obstruction, along
    the motion from q (the inverse kinematics followed point by point)."""
    worst, blocked = _margin(q, lo, hi), _blocked(model, q, motion.plane)
    for p in motion.points:
        try:
            q = inverse_kinematics(model, np.asarray(p, dtype=float), q, R_d, orientation=task)
        except ValueError:
            return -np.inf, blocked or "the inverse kinematics loses the motion's path"
        worst = min(worst, _margin(q, lo, hi))
        blocked = blocked or _blocked(model, q, motion.plane)
    return worst, blocked


def _solution(model: RobotModel, q: np.ndarray, seed: np.ndarray, task: str,
              motion: Motion | None = None, R_d: np.ndarray | None = None) -> PoseSolution:
    lo, hi = position_limits(model)
    J = task_jacobian(model, q, task)
    margin = _margin(q, lo, hi)
    limited = np.isfinite(lo) & np.isfinite(hi)
    half = np.where(limited, (hi - lo) / 2, 1.0)
    mid = np.where(limited, lo, 0.0) / 2 + np.where(limited, hi, 0.0) / 2
    scaled = np.where(limited, (q - mid) / half, 0.0)
    path_margin, blocked = _along(model, q, motion or Motion(), R_d, task, lo, hi)
    return PoseSolution(tuple(float(x) for x in q), tuple(float(x) for x in seed),
                        float(np.linalg.cond(J)), bool(margin >= 0), margin,
                        float(np.sqrt(np.mean(scaled ** 2))),
                        tuple(tuple(float(x) for x in row) for row in model.R(q)),
                        path_margin, blocked)


def find_poses(model: RobotModel, point: Sequence[float], rpy: Sequence[float] | None = None,
               seeds: Sequence[Sequence[float]] | None = None, count: int = N_SEEDS,
               rng_seed: int = 0, orientation: str | None = None,
               motion: Motion | None = None) -> list[PoseSolution]:
    """Every distinct joint solution of the tool at ``point`` (and ``rpy``, the tool frame
    ``Rz(yaw) Ry(pitch) Rx(roll)``), best first (see the module docstring).

    Parameters
    ----------
    model : RobotModel
        The arm.
    point : 3 floats
        The tool point in the base frame, m.
    rpy : 3 floats, optional
        The tool frame's orientation; None: the position only.
    seeds : list of n-vectors, optional
        Initial guesses tried first (a scenario's ``start.seed``).
    count, rng_seed : int
        Number of seeded random guesses, and the seed of their generator.
    orientation : {"none", "full", "axis"}, optional
        The task; default ``full`` with ``rpy``, else ``none``; ``axis`` reaches the tool's
        approach axis (rpy's z) and leaves its roll free.
    motion : Motion, optional
        What the start is for: each solution is followed along its points, and ranked by the
        margin it keeps to the limits there; a solution whose links are in the way (below
        a URDF arm's base plane, inside the pressed plane) comes after the clear ones.

    Returns
    -------
    list of PoseSolution
        Empty when no guess reaches the pose; best first: inside the limits, clear, the
        margin along the motion (up to :data:`ENOUGH_MARGIN`), then the criteria of the
        module docstring.
    """
    target = np.asarray(point, dtype=float)
    R_d = rpy_matrix(tuple(rpy)) if rpy is not None else None
    task = orientation or ("full" if R_d is not None else "none")
    tries = [np.asarray(s, dtype=float) for s in (seeds or ())] + seeds_for(model, count,
                                                                             rng_seed)
    circle = _on_the_circle(model)
    found: list[PoseSolution] = []
    for s in tries:
        try:
            q = wrap_angles(model, inverse_kinematics(model, target, s, R_d, orientation=task))
        except ValueError:
            continue
        if any(_same_configuration(q, f.q, circle) for f in found):
            continue
        found.append(_solution(model, q, s, task, motion, R_d))
    redundant = model.n > task_dimension(task)

    def first(f: PoseSolution) -> tuple:
        return (not f.within_limits, not f.clear, -round(min(f.path_margin, ENOUGH_MARGIN), 6))

    if redundant:
        return sorted(found, key=lambda f: (*first(f), round(f.middle, 9), f.cond))
    return sorted(found, key=lambda f: (*first(f), -round(f.margin, 9), f.cond))


#: the turns of the tool about its own z axis that :func:`turned_poses` tries, in order (rad)
TURNS = (np.pi, np.pi / 2, -np.pi / 2)


def turned_poses(model: RobotModel, point: Sequence[float], rpy: Sequence[float],
                 seeds: Sequence[Sequence[float]] | None = None
                 ) -> tuple[float, tuple[float, float, float], list[PoseSolution]] | None:
    """For a full pose without a solution inside the limits: the tool frame turned about
    its own z axis by each of :data:`TURNS` (the approach axis stays, so the tool still
    points along a plane's normal; a gripper pointing down is ``[pi, 0, 0]`` and, turned by
    pi, ``[0, pi, 0]``), the first turn whose best solution is inside the limits, as
    ``(angle, rpy of the turned frame, its solutions)``; None when no turn has one."""
    R_d = rpy_matrix(tuple(rpy))
    for angle in TURNS:
        turned = matrix_rpy(R_d @ rpy_matrix((0.0, 0.0, angle)))  # R_d Rz(angle)
        found = find_poses(model, point, turned, seeds, orientation="full")
        if found and found[0].within_limits:
            return float(angle), turned, found
    return None


def best_pose(model: RobotModel, point: Sequence[float], rpy: Sequence[float] | None = None,
              seeds: Sequence[Sequence[float]] | None = None,
              orientation: str | None = None, motion: Motion | None = None) -> PoseSolution:
    """The first of :func:`find_poses`.

    Raises
    ------
    ValueError
        If no initial guess reaches the pose.
    """
    found = find_poses(model, point, rpy, seeds, orientation=orientation, motion=motion)
    if not found:
        what = "pose" if rpy is not None else "point"
        task = orientation or ("full" if rpy is not None else "none")
        raise ValueError(f"no joint solution reaches the {what} from {N_SEEDS + 1} seeded "
                         f"initial guesses" + _structural_rank(model, task))
    return found[0]


def _structural_rank(model: RobotModel, task: str) -> str:
    """Why no guess can succeed, when the task's Jacobian is singular at every seeded
    configuration (a task the arm's joints cannot span); else the empty string."""
    m = task_dimension(task)
    ranks = [int(np.linalg.matrix_rank(task_jacobian(model, q, task), tol=1e-9))
             for q in seeds_for(model, 8, 1)]
    if max(ranks) >= m:
        return ""
    why = {"axis": "the joints turn the tool's approach axis z in fewer than the two "
                   "directions the task needs (a last joint that turns the tool about z, such "
                   "as a wrist roll with the tool along it, does not move it)",
           "full": "the joints cannot move the tool frame in all six directions",
           "none": "the joints cannot move the tool point in all three directions"}[task]
    return (f": the {task} task's Jacobian ({m} x {model.n}) has rank {max(ranks)} < {m} at "
            f"every configuration tried: {why}")
