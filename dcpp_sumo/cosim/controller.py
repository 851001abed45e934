"""Tracking a candidate path: speed profile, progress per step, braking for conflicts (pure numpy).

The path is a pose array of the vehicle's centre (x, y, yaw, dir) every ≤ 0.5 m. The speed
profile respects each pose's cap (the O+ parameter's ``max_speed``, the lane's speed where the
path is back on it), the lateral acceleration in curves, a slow reverse speed, a stop at every
change of direction, the speed the path starts and ends with (the ego's speed now, and the
speed it is handed back to SUMO with), and the vehicle's acceleration and deceleration (a
forward and a backward pass).

The :class:`PathTracker` follows the profile within the same limits: it accelerates by at most
``accel``, brakes by at most ``decel`` to follow the profile, and only for a conflict that
appears closer than the comfortable stopping distance by up to ``emergency_decel``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dcpp_sumo.dcpp import vehicle_defaults as vd
from dcpp_sumo.network.geometry import cumulative_length

REVERSE_SPEED = 1.5
"""Speed cap while reversing [m/s]."""
LATERAL_ACCEL = 1.5
"""Comfortable lateral acceleration in curves [m/s²]."""
EMERGENCY_DECEL = 9.0
"""Hardest braking [m/s²] the tracker uses when a conflict appears too close (SUMO's default
``emergencyDecel`` of a passenger car)."""
CREEP = 0.2
"""The tracker reads the profile this far [m] ahead at least, so that a profile that starts
(or passes a change of direction) at rest gets going."""
STOP_MARGIN = 0.3
"""The tracker stops this far [m] before a stop point."""
CREEP_SPEED = 0.3
"""Slowest speed [m/s] the tracker drives while nothing holds it, so that it passes the points
where the profile is at rest (a change of direction, an end at a stop)."""


def curvature(poses: np.ndarray) -> np.ndarray:
    """Absolute curvature at each pose [1/m] from the heading change per metre."""
    s = cumulative_length(poses)
    dyaw = np.abs(np.angle(np.exp(1j * np.diff(poses[:, 2]))))
    ds = np.maximum(np.diff(s), 1e-6)
    k = dyaw / ds
    return np.concatenate([k, k[-1:]]) if len(k) else np.zeros(len(poses))


def speed_profile(poses: np.ndarray, caps: np.ndarray, accel: float, decel: float,
                  end_speed: float = 0.0, start_speed: float = 0.0) -> np.ndarray:  # fmt: skip
    """Target speed [m/s] at each pose (forward/backward passes over the caps).

    ``start_speed`` is the vehicle's speed at the first pose, ``end_speed`` the speed it should
    have at the last one (0: stop there); both are capped like every other pose.
    """
    s = cumulative_length(poses)
    v = np.minimum(caps, np.sqrt(LATERAL_ACCEL / np.maximum(curvature(poses), 1e-6)))
    v = np.where(poses[:, 3] < 0, np.minimum(v, REVERSE_SPEED), v)
    cusp = np.flatnonzero(poses[1:, 3] != poses[:-1, 3]) + 1
    v[cusp] = 0.0
    v[0] = min(v[0], max(start_speed, 0.0))
    v[-1] = min(v[-1], max(end_speed, 0.0))
    ds = np.diff(s)
    for i in range(len(v) - 2, -1, -1):  # can slow down in time
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * decel * ds[i]))
    for i in range(1, len(v)):  # can get there from the speed before
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * accel * ds[i - 1]))
    return v


@dataclass
class PathTracker:
    """Progress along a path: ``advance`` moves the pose by one step of ``dt`` [s].

    ``accel`` and ``decel`` [m/s²] are the vehicle's (the profile's); ``speed`` is the speed
    [m/s] driven in the last step, the one to report to SUMO.
    """

    poses: np.ndarray
    speeds: np.ndarray
    accel: float = vd.ACCEL
    decel: float = vd.DECEL
    emergency_decel: float = EMERGENCY_DECEL
    s: float = 0.0
    speed: float = 0.0
    hardest_brake: float = field(default=0.0)  # the strongest deceleration used [m/s²]

    def __post_init__(self) -> None:
        self.along = cumulative_length(self.poses)
        self.speed = float(self.speeds[0]) if self.speed == 0.0 else self.speed

    @property
    def length(self) -> float:
        return float(self.along[-1])

    @property
    def remaining(self) -> float:
        """Path length [m] still ahead."""
        return max(self.length - self.s, 0.0)

    @property
    def done(self) -> bool:
        return self.s >= self.length - 1e-6

    @property
    def end_speed(self) -> float:
        """The profile's speed at the end of the path [m/s]."""
        return float(self.speeds[-1])

    def pose(self) -> tuple[float, float, float, float]:
        """(x, y, yaw, dir) at the current progress, interpolated."""
        i = int(np.clip(np.searchsorted(self.along, self.s, side="right"), 1, len(self.poses) - 1))
        span = max(self.along[i] - self.along[i - 1], 1e-9)
        f = min(max((self.s - self.along[i - 1]) / span, 0.0), 1.0)
        a, b = self.poses[i - 1], self.poses[i]
        yaw = a[2] + f * math.remainder(b[2] - a[2], 2 * math.pi)
        return a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), yaw, a[3]

    def target_speed(self, at: float | None = None) -> float:
        """The profile's speed [m/s] at ``at`` [m along] (default: here)."""
        return float(np.interp(self.s if at is None else at, self.along, self.speeds))

    def time_to(self, s_target: float) -> float:
        """Time [s] to get from here to ``s_target`` [m along] on the speed profile."""
        grid = np.linspace(self.s, max(s_target, self.s), 50)
        v = np.maximum(np.interp(grid, self.along, self.speeds), 0.5)
        return float(np.sum(np.diff(grid) / ((v[1:] + v[:-1]) / 2.0)))

    def stopping_distance(self, decel: float | None = None) -> float:
        """Distance [m] to stand still from the current speed at ``decel`` (default: the
        vehicle's comfortable deceleration)."""
        return self.speed**2 / (2.0 * (decel or self.decel))

    def advance(self, dt: float, stop_at: float | None = None) -> tuple[float, float, float, float]:
        """One step of ``dt`` [s]: follow the profile, or brake to stand ``STOP_MARGIN`` before
        ``stop_at`` [m along the path] (a gap check found somebody there).

        The speed changes by at most ``accel`` up and ``decel`` down per second, and by up to
        ``emergency_decel`` only when the stop point is closer than that allows.
        """
        want = max(self.target_speed(self.s + max(self.speed * dt, CREEP)), CREEP_SPEED)
        limit, brake = self.length, self.decel
        if stop_at is not None:
            room = max(stop_at - STOP_MARGIN - self.s, 0.0)
            b = self.decel * dt  # the speed that still stops within the room after this step
            want = min(want, -b + math.sqrt(b * b + 2.0 * self.decel * room))
            limit = self.s + room if room < self.length - self.s else limit
            if room > 1e-6:
                brake = max(brake, min(self.speed**2 / (2.0 * room), self.emergency_decel))
            else:
                brake = self.emergency_decel
        if want >= self.speed:
            new = min(want, self.speed + self.accel * dt)
        else:
            new = max(want, self.speed - brake * dt, 0.0)
        s = min(self.s + new * dt, limit)
        if s - self.s < new * dt - 1e-9:  # stopped short of the stop point or the end
            new = (s - self.s) / dt if stop_at is not None else new
        self.hardest_brake = max(self.hardest_brake, (self.speed - new) / dt)
        self.s, self.speed = s, new
        return self.pose()
