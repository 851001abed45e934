"""Speed profile and path tracking (pure logic)."""

from __future__ import annotations

import numpy as np
import pytest

from dcpp_sumo.cosim.controller import REVERSE_SPEED, PathTracker, cumulative, speed_profile


def straight(n=101, step=0.4, reverse_from=None):
    x = np.arange(n) * step
    d = np.ones(n)
    if reverse_from is not None:
        x[reverse_from:] = x[reverse_from] - (np.arange(n - reverse_from)) * step
        d[reverse_from:] = -1.0
    return np.column_stack([x, np.zeros(n), np.zeros(n), d])


def test_profile_respects_caps_and_limits():
    poses = straight()
    caps = np.full(len(poses), 5.0)
    caps[40:60] = 2.8  # a sidewalk stretch
    v = speed_profile(poses, caps, accel=2.0, decel=3.0)
    assert (v <= caps + 1e-9).all()
    assert v[-1] == 0.0 and v[0] <= 0.5
    s = cumulative(poses)
    assert (np.diff(v**2) <= 2 * 2.0 * np.diff(s) + 1e-9).all()  # acceleration
    assert (-np.diff(v**2) <= 2 * 3.0 * np.diff(s) + 1e-9).all()  # deceleration
    assert v[30] > 2.8  # not slower than needed before the cap


def test_profile_stops_at_a_change_of_direction_and_caps_reverse():
    poses = straight(reverse_from=20)
    v = speed_profile(poses, np.full(len(poses), 5.0), accel=2.0, decel=3.0)
    assert v[20] == 0.0
    assert (v[21:] <= REVERSE_SPEED + 1e-9).all()


def test_tracker_reaches_the_end_and_holds():
    poses = straight()
    tracker = PathTracker(poses, speed_profile(poses, np.full(len(poses), 5.0), 2.0, 3.0))
    x0 = tracker.pose()[0]
    tracker.advance(0.1, hold=True)
    assert tracker.pose()[0] == pytest.approx(x0) and tracker.speed == 0.0
    steps = 0
    while not tracker.done and steps < 2000:
        tracker.advance(0.1)
        steps += 1
    assert tracker.done and tracker.pose()[0] == pytest.approx(poses[-1, 0])
    assert steps * 0.1 > tracker.length / 5.0  # never faster than the cap on average
