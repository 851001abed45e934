"""Speed profile and path tracking (pure logic)."""

from __future__ import annotations

import numpy as np
import pytest

from dcpp_sumo.cosim.controller import (
    EMERGENCY_DECEL,
    REVERSE_SPEED,
    PathTracker,
    speed_profile,
)
from dcpp_sumo.network.geometry import cumulative_length as cumulative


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
    assert v[-1] == 0.0 and v[0] == 0.0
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
    tracker.advance(0.1, stop_at=0.0)
    assert tracker.pose()[0] == pytest.approx(x0) and tracker.speed == 0.0
    steps = 0
    while not tracker.done and steps < 2000:
        tracker.advance(0.1)
        steps += 1
    assert tracker.done and tracker.pose()[0] == pytest.approx(poses[-1, 0])
    assert steps * 0.1 > tracker.length / 5.0  # never faster than the cap on average


def drive(tracker, dt=0.1, stop_at=None, steps=3000):
    speeds, s = [tracker.speed], [tracker.s]
    for _ in range(steps):
        if tracker.done:
            break
        tracker.advance(dt, stop_at=stop_at)
        speeds.append(tracker.speed)
        s.append(tracker.s)
    return np.array(speeds), np.array(s)


def test_profile_ends_at_the_hand_back_speed_and_starts_from_the_speed_now():
    poses = straight()
    caps = np.full(len(poses), 8.3)
    caps[70:] = 13.9  # back on the lane: its speed
    v = speed_profile(poses, caps, accel=2.6, decel=4.5, end_speed=13.9, start_speed=1.0)
    assert v[0] == pytest.approx(1.0) and v[-1] > 8.3
    s = cumulative(poses)
    assert (np.diff(v**2) <= 2 * 2.6 * np.diff(s) + 1e-9).all()


def test_tracker_follows_the_profile_within_accel_and_decel():
    poses = straight(n=201)
    caps = np.full(len(poses), 8.0)
    caps[60:90] = 2.8
    accel, decel = 2.6, 4.5
    profile = speed_profile(poses, caps, accel, decel, end_speed=8.0)
    tracker = PathTracker(poses, profile, accel, decel)
    speeds, s = drive(tracker)
    assert tracker.done and speeds[-1] == pytest.approx(8.0, abs=0.3)  # handed back moving
    a = np.diff(speeds) / 0.1
    assert a.max() <= accel + 1e-9 and a.min() >= -decel - 1e-9
    wanted = np.interp(s, tracker.along, profile)
    assert np.abs(speeds - wanted)[5:].max() < 0.5  # follows the profile (after starting)
    assert tracker.hardest_brake <= decel + 1e-9


def test_tracker_brakes_for_a_stop_point_and_holds_there():
    poses = straight(n=201)
    profile = speed_profile(poses, np.full(len(poses), 8.0), 2.6, 4.5, end_speed=8.0)
    tracker = PathTracker(poses, profile, 2.6, 4.5)
    speeds, _ = drive(tracker, steps=80)  # up to speed
    stop = tracker.s + tracker.stopping_distance() + 3.0
    speeds, s = drive(tracker, stop_at=stop, steps=200)
    assert speeds[-1] == 0.0 and s[-1] <= stop and s[-1] >= stop - 1.0
    assert (np.diff(speeds) / 0.1).min() >= -4.5 - 1e-9  # comfortably: it had the room


def test_tracker_brakes_harder_only_when_the_conflict_is_too_close():
    poses = straight(n=201)
    profile = speed_profile(poses, np.full(len(poses), 8.0), 2.6, 4.5, end_speed=8.0)
    tracker = PathTracker(poses, profile, 2.6, 4.5)
    drive(tracker, steps=80)
    stop = tracker.s + tracker.stopping_distance() / 2.0
    speeds, s = drive(tracker, stop_at=stop, steps=100)
    assert speeds[-1] == 0.0 and s[-1] <= stop
    assert 4.5 < tracker.hardest_brake <= EMERGENCY_DECEL + 1e-9
