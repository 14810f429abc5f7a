"""A torque sensor's calibration found by identification: a constant offset per joint and
the delay between the torques and the states (``sensor.yaml``).

The calibration belongs to the sensor, not to the robot: it is never folded into the
identified spec. ``forcectrl identify`` writes it beside the spec, and ``identify --sensor
sensor.yaml`` (a second log of the same sensor) and the validation subtract it:
``tau_true(t) = tau_logged(t) - offset``, paired with the state logged at ``t + delay``.

``sensor.yaml``::

    robot: smart3              # the model it was identified with (informative)
    offsets:                   # N m (N for a prismatic joint), one per joint, by name
      j1: 0.12
      j2: -0.4
      j3: 0.0
    delay: 0.007               # s: the states lag the torques by this much (< 0: the
                               # torques lag the states), |delay| <= 1 s

Examples
--------
>>> s = Sensor(("a", "b"), (0.5, -0.25), 0.004)
>>> read_sensor_text(sensor_yaml(s, "arm"), ["a", "b"], "sensor.yaml") == s
True
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

from forcectrl.identification.logfile import LogError
from forcectrl.io.safeyaml import YamlError, load_yaml, read_limited

__all__ = ["MAX_DELAY", "Sensor", "read_sensor", "read_sensor_text", "sensor_yaml"]

#: the largest delay a sensor.yaml may give (s)
MAX_DELAY = 1.0
#: the largest offset (N m): a larger one is a unit mistake
_MAX_OFFSET = 1e7


@dataclass(frozen=True)
class Sensor:
    """A torque sensor's calibration."""

    joints: tuple[str, ...]
    """The joints' names, in the model's order."""
    offsets: tuple[float, ...]
    """The constant torque each joint's sensor adds (N m, N), in the log's unit."""
    delay: float = 0.0
    """How far the states lag the torques (s)."""


def sensor_yaml(sensor: Sensor, robot: str) -> str:
    """The text of ``sensor.yaml``."""
    lines = ["# the torque sensor's calibration identified by forcectrl identify: subtract",
             "# the offsets, pair each torque with the state `delay` seconds later",
             f"robot: {robot}", "offsets:"]
    lines += [f"  {j}: {o!r}" for j, o in zip(sensor.joints, sensor.offsets, strict=True)]
    lines.append(f"delay: {sensor.delay!r}")
    return "\n".join(lines) + "\n"


def read_sensor_text(text: str | bytes, joints: Sequence[str], source: str,
                     robot: str | None = None) -> Sensor:
    """Parse ``sensor.yaml`` for the joints ``joints`` (of the model named ``robot``).

    Raises
    ------
    LogError
        Not a mapping, unknown keys, a ``robot:`` that is not ``robot``, a joint missing or
        unknown, a value not a finite number or out of range.
    """
    try:
        doc = load_yaml(text)
    except YamlError as exc:
        raise LogError(f"{source}: not YAML ({exc})") from None
    if not isinstance(doc, dict) or set(doc) - {"robot", "offsets", "delay"}:
        extra = sorted(set(doc) - {"robot", "offsets", "delay"}) if isinstance(doc, dict) else []
        raise LogError(f"{source}: expected a mapping of robot, offsets and delay"
                       + (f", got {', '.join(map(str, extra))}" if extra else ""))
    if robot is not None and "robot" in doc and str(doc["robot"]) != robot:
        raise LogError(f"{source}: robot: the calibration of {str(doc['robot'])[:80]!r}, "
                       f"not of {robot!r}: another arm's sensor")
    offs = doc.get("offsets", {})
    if not isinstance(offs, dict):
        raise LogError(f"{source}: offsets must map joint names to numbers")
    unknown = sorted(set(map(str, offs)) - set(joints))
    if unknown:
        raise LogError(f"{source}: offsets: unknown joint {unknown[0]!r} (the model's: "
                       f"{', '.join(joints)})")
    values = []
    for j in joints:
        v = offs.get(j, 0.0)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                or abs(v) > _MAX_OFFSET:
            raise LogError(f"{source}: offsets.{j} must be a finite number of at most "
                           f"{_MAX_OFFSET:g}, got {v!r}")
        values.append(float(v))
    missing = [j for j in joints if j not in offs]
    if "offsets" in doc and missing:
        raise LogError(f"{source}: offsets: joint {missing[0]!r} is missing (a calibration "
                       f"lists every joint, 0 where the sensor has none)")
    d = doc.get("delay", 0.0)
    if isinstance(d, bool) or not isinstance(d, int | float) or not math.isfinite(d) \
            or abs(d) > MAX_DELAY:
        raise LogError(f"{source}: delay must be a number of seconds, |delay| <= "
                       f"{MAX_DELAY:g}, got {d!r}")
    return Sensor(tuple(joints), tuple(values), float(d))


def read_sensor(path: str | os.PathLike, joints: Sequence[str],
                robot: str | None = None) -> Sensor:
    """Read ``sensor.yaml`` (:func:`read_sensor_text`)."""
    try:
        data = read_limited(path)
    except YamlError as exc:
        raise LogError(f"{path}: {exc}") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    return read_sensor_text(data, joints, str(path), robot)
