"""The parts of a validated scenario (:class:`~forcectrl.closedloop.scenario.Scenario`) and the
limits on what one may ask for; :class:`ScenarioError`, the error of a scenario that cannot
be run."""

from __future__ import annotations

from dataclasses import dataclass

from forcectrl.io.errors import InputError

#: limits on what a scenario may ask for (a run beyond them could not finish or fit)
LIMITS = {
    "samples": 2_000_000,  # control samples, duration / Ts
    "substeps": 1000,  # integrator steps of the plant per sample
    "plant_steps": 50_000_000,  # integrator steps of a run, samples x substeps
    "log_bytes": 1 << 30,  # memory of the logged signals and the per-sample parameters
    "Ts_min": 1e-6,  # s
    "Ts_max": 1.0,  # s
}


class ScenarioError(InputError):
    """A scenario that cannot be run, with the file, field path and reason."""

    def __init__(self, source: str, field: str, reason: str) -> None:
        self.source, self.field, self.reason = source, field, reason
        super().__init__(f"{source}: {field}: {reason}" if field else f"{source}: {reason}")


#: the default bound on a run's plant integration error (``simulation.tolerance``): on q in
#: rad and qd in rad/s, relative where a value is larger than 1
DEFAULT_TOLERANCE = 1e-6
#: the tightest and loosest tolerance a scenario may ask for
MIN_TOLERANCE, MAX_TOLERANCE = 1e-12, 1e-1


@dataclass(frozen=True)
class PlantSettings:
    """How the simulated plant differs from the controller's model (robustness studies).

    The controller keeps the nominal model; every field is optional and sweepable.
    """

    robot: str | None = None
    """Another generated model for the plant (same number of joints), or None."""
    payload_mass: float = 0.0
    """A point mass at the tool (kg), unknown to the controller."""
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Where it sits, in the tool frame (m)."""
    inertia_scale: float = 1.0
    """Factor on the plant's B, C qd and g (all masses and inertias scaled)."""
    friction_scale: float = 1.0
    """Factor on the plant's friction torques."""
    force_noise_std: float = 0.0
    """Standard deviation of white noise on each force-sensor axis (N)."""
    seed: int = 0
    """Seed of the noise (reproducible bit for bit)."""
    force_delay: int = 0
    """Samples by which the controller's force reading lags."""
    position_delay: int = 0
    """Samples by which the controller's q, qd readings lag."""
    torque_limit: tuple[float, ...] | None = None
    """Saturation of each joint torque (N m, > 0), or None."""

    def vector(self, n: int) -> list[float]:
        """Run-time values: inertia and friction scales, payload mass and com, limits."""
        limits = self.torque_limit or (1e300,) * n
        return [self.inertia_scale, self.friction_scale, self.payload_mass,
                *self.payload_com, *limits]


@dataclass(frozen=True)
class ForceAxes:
    """Where the force loop of eqs. (13)-(16), (24)-(26) acts
    (:func:`forcectrl.closedloop.controller.reference_controller_step`) and, for ``estimated``, the
    plane fit's settings (:mod:`forcectrl.closedloop.surface`)."""

    mode: str = "all"
    """``all``: on the three axes (the paper); ``normal``: the force error projected on the
    plane's normal; ``estimated``: on a normal the controller estimates online."""
    normal0: tuple[float, float, float] | None = None
    """``normal``: the plane's normal (the scenario's); ``estimated``: the prior normal n0,
    the estimate before the contact (unit); None for ``all``."""
    memory: float = 2.0
    """``estimated``: the time (s) over which old readings fade, lambda = exp(-Ts / memory)."""
    tilt: float = 0.35
    """``estimated``: how far (rad, one standard deviation of the prior, < pi/2) the plane
    may be tilted from n0."""
    velocity: float = 1e-3
    """``estimated``: the speed (m/s) below which the sliding direction is trusted less
    (v0 of the friction's relation)."""
    position_noise: float = 1e-5
    """``estimated``: the tool point's uncertainty (m), the weight of the plane relation."""
    direction_noise: float = 1e-2
    """``estimated``: the uncertainty of the force and velocity directions (rad), the
    weight of the friction's relation."""
    compliance: float = 1e-4
    """``estimated``: the prior contact compliance theta0 (m/N); by default the law's own
    (theta0, 1 / k_hat), its standard deviation three times it."""
    normal0_source: str = "environment"
    """Where ``normal0`` came from: ``given`` (``controller.normal0``), ``desired force``
    (``estimated`` without it: the direction opposite ``force.peak``, what the controller
    knows; never the plane's true normal) or ``environment`` (``normal``: the scenario's
    plane)."""

    def vector(self) -> list[float]:
        """Run-time parameters after the posture
        (:data:`forcectrl.closedloop.surface.ESTIMATOR_PARAMS`):
        none for ``all``."""
        if self.mode == "all":
            return []
        return [*self.normal0, self.memory, self.tilt, self.velocity, self.position_noise,
                self.direction_noise, self.compliance]


@dataclass(frozen=True)
class Posture:
    """The null-space posture of a redundant arm: ``z = -kN qd + k (q - q)`` pulls the
    joints, in the null space of the task, towards ``q``."""

    q: tuple[float, ...]
    """The posture (rad, m), one value per joint."""
    k: float
    """Its stiffness (1/s^2); 0 leaves the null-space damping kN alone."""


@dataclass(frozen=True)
class JointStop:
    """A stop at a joint's position limits: a stiff one-sided spring-damper in the plant
    (:func:`forcectrl.closedloop.plant.plant_dynamics`)."""

    joint: int
    """The joint's index (from 0)."""
    lower: float
    """Its lower limit (rad, m; -1e300 where it has none)."""
    upper: float
    """Its upper limit."""
    stiffness: float
    """N m/rad (N/m): holds the joint's effort (or, without one, ten times its gravity
    torque at the start, at least 10 N m) within :data:`STOP_DEPTH`, or as stiff as the
    plant's step resolves, ``B_ii (0.9 / h)^2``, where that is softer."""
    damping: float
    """N m s/rad: critical, ``2 sqrt(stiffness B_ii(q0))``."""


#: the default slip velocity of the contact's friction law (m/s)
SLIP_VELOCITY = 1e-3


#: how far the effort limit presses a joint into its stop (rad or m)
STOP_DEPTH = 5e-4


#: largest delay, samples (the buffers are part of the compiled run's state)
MAX_DELAY = 1000


#: most values the two delay buffers may hold together (3 per force sample, 2 n per joint
#: sample): the buffers are state of the compiled run, whose build grows with them
#: (measured on smart3: 900 values, 16 s and 0.5 GB; 2700, 38 s and 1.3 GB; 9000, 63 s and
#: 3.6 GB)
MAX_DELAY_VALUES = 1500


#: largest plant.payload.mass, kg (the bound of a link's mass in a robot spec)
MAX_PAYLOAD = 1e7


#: largest controller.max_condition: past it J is numerically singular
MAX_CONDITION = 1e12
