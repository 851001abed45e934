"""Tracking a candidate path: speed profile, progress per step, gap checks (pure numpy).

The path is a pose array of the vehicle's centre (x, y, yaw, dir) every ≤ 0.5 m. The speed
profile respects each pose's cap (the O+ parameter's ``max_speed``), the lateral acceleration in
curves, a slow reverse speed, a stop at every change of direction and at the end, and the
vehicle's acceleration and deceleration (a forward and a backward pass).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

REVERSE_SPEED = 1.5
"""Speed cap while reversing [m/s]."""
LATERAL_ACCEL = 1.5
"""Comfortable lateral acceleration in curves [m/s²]."""


def cumulative(poses: np.ndarray) -> np.ndarray:
    """Distance along the path at each pose [m]."""
    steps = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def curvature(poses: np.ndarray) -> np.ndarray:
    """Absolute curvature at each pose [1/m] from the heading change per metre."""
    s = cumulative(poses)
    dyaw = np.abs(np.angle(np.exp(1j * np.diff(poses[:, 2]))))
    ds = np.maximum(np.diff(s), 1e-6)
    k = dyaw / ds
    return np.concatenate([k, k[-1:]]) if len(k) else np.zeros(len(poses))


def speed_profile(poses: np.ndarray, caps: np.ndarray, accel: float, decel: float,
                  end_speed: float = 0.0) -> np.ndarray:  # fmt: skip
    """Target speed [m/s] at each pose (forward/backward passes over the caps)."""
    s = cumulative(poses)
    v = np.minimum(caps, np.sqrt(LATERAL_ACCEL / np.maximum(curvature(poses), 1e-6)))
    v = np.where(poses[:, 3] < 0, np.minimum(v, REVERSE_SPEED), v)
    cusp = np.flatnonzero(poses[1:, 3] != poses[:-1, 3]) + 1
    v[cusp] = 0.0
    v[0] = min(v[0], 0.5)
    v[-1] = min(v[-1], end_speed)
    ds = np.diff(s)
    for i in range(len(v) - 2, -1, -1):  # can stop in time
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * decel * ds[i]))
    for i in range(1, len(v)):  # can get there from rest
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * accel * ds[i - 1]))
    return v


@dataclass
class PathTracker:
    """Progress along a path: ``advance`` moves the pose by one step of ``dt`` [s]."""

    poses: np.ndarray
    speeds: np.ndarray
    s: float = 0.0
    speed: float = 0.0

    def __post_init__(self) -> None:
        self.along = cumulative(self.poses)

    @property
    def length(self) -> float:
        return float(self.along[-1])

    @property
    def done(self) -> bool:
        return self.s >= self.length - 1e-6

    def pose(self) -> tuple[float, float, float, float]:
        """(x, y, yaw, dir) at the current progress, interpolated."""
        i = int(np.clip(np.searchsorted(self.along, self.s, side="right"), 1, len(self.poses) - 1))
        span = max(self.along[i] - self.along[i - 1], 1e-9)
        f = min(max((self.s - self.along[i - 1]) / span, 0.0), 1.0)
        a, b = self.poses[i - 1], self.poses[i]
        yaw = a[2] + f * math.remainder(b[2] - a[2], 2 * math.pi)
        return a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), yaw, a[3]

    def target_speed(self) -> float:
        return float(np.interp(self.s, self.along, self.speeds))

    def time_to(self, s_target: float) -> float:
        """Time [s] to get from here to ``s_target`` [m along] on the speed profile."""
        grid = np.linspace(self.s, max(s_target, self.s), 50)
        v = np.maximum(np.interp(grid, self.along, self.speeds), 0.5)
        return float(np.sum(np.diff(grid) / ((v[1:] + v[:-1]) / 2.0)))

    def advance(self, dt: float, hold: bool = False) -> tuple[float, float, float, float]:
        """One step: follow the profile, or brake to a stop when ``hold`` (a gap check failed)."""
        want = 0.0 if hold else max(self.target_speed(), 0.3)
        self.speed = want if want < self.speed else min(want, self.speed + 2.6 * dt)
        if hold:
            self.speed = 0.0
        self.s = min(self.s + self.speed * dt, self.length)
        return self.pose()
