"""The one rule for command stamps, on every command topic (StiffnessSetpoint, ActuatorCommand,
LoadCommand): ROS-free, so the driver, the controller and their tests share it.

A command carries the time it was issued in header.stamp (the sender's ROS clock). It is refused
when the stamp is
  * zero (not set): nothing can be said about its age. From the CLI, `ros2 topic pub` fills it
    with `"{header: auto, ...}"`;
  * older than `max_age` on arrival: a late command is not acted on;
  * more than `max_age` in the future: the sender's clock is off by more than the tolerance.
"""
from __future__ import annotations

NS_PER_S = 1_000_000_000


class StampRejected(ValueError):
    """The command's stamp breaks the rule above; the message is the reason."""


def stamp_age(sec: int, nanosec: int, now_ns: int, max_age: float) -> float:
    """Age [s] (>= 0) of a stamp (sec, nanosec) at `now_ns` [ns], or StampRejected."""
    if sec == 0 and nanosec == 0:
        raise StampRejected("header.stamp not set (zero): stamp it with the sender's clock "
                            "(from the CLI: \"{header: auto, ...}\")")
    age = (now_ns - (int(sec) * NS_PER_S + int(nanosec))) / NS_PER_S
    if age > max_age:
        raise StampRejected(f"stale: stamped {age:.3f} s ago (max {max_age:g} s)")
    if age < -max_age:
        raise StampRejected(f"stamped {-age:.3f} s in the future (clock skew tolerance {max_age:g} s)")
    return max(age, 0.0)
