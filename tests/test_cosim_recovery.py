"""Algorithm 1 in real SUMO when oncoming traffic meets the ego mid-bypass.

On networks/two_way_single a 12 m truck stands in the ego's only lane; the bypass uses the
oncoming lane. Once the ego is in it, a car appears on the oncoming lane (as if it had turned
in from a side street): upstream, where it can still stop (the ego holds it: ``priority``),
or right in front of the ego, facing it (a deadlock: the ego re-plans from where it stands,
reverses out, or waits, and the run goes on). Every run must end with the ego autonomous again
past the truck, no real contact (footprints, with SUMO's lane-aligned boxes reported apart),
no long stand in the oncoming lane, and a speed that follows the profile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
import shapely

from dcpp_sumo.cosim.assistance import AssistanceConfig, AssistanceLoop
from dcpp_sumo.cosim.ego import AutomatedEgo
from dcpp_sumo.cosim.session import SumoSession, sumo_command
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.planning import Vehicle
from dcpp_sumo.ids import DEFAULT_EGO_ID
from dcpp_sumo.network.segments import load_segment_map
from dcpp_sumo.operators.remote_operator import operator_from_config
from tests.conftest import NETWORKS, ROOT

NET = NETWORKS / "two_way_single" / "net.net.xml"
ROUTE = ["Wstub", "E0", "Estub"]
ONCOMING = ["-E0", "-Wstub"]
ACCEL, DECEL, MAX_SPEED = 2.6, 4.5, 13.9
STEP = 0.1


@dataclass
class Outcome:
    events: list
    loop: AssistanceLoop
    trajectory: list = field(default_factory=list)  # (t, x, y, yaw, speed, lane, phase)
    others: dict = field(default_factory=dict)  # id → [(t, lane, pos, speed)]
    min_clearance: float = math.inf
    sumo_collisions: list = field(default_factory=list)
    arrived: bool = False
    brakes: set = field(default_factory=set)
    entered: float | None = None  # when the ego's front first was on the oncoming lane

    def kinds(self) -> list[str]:
        return [e.kind for e in self.events]

    def longest_stand(self, lane_prefix: str) -> float:
        """Longest time [s] the ego stood (its centre moving < 0.2 m/s) with its front on a
        lane so named."""
        longest, since, last = 0.0, None, None
        for t, x, y, _, _, lane, _ in self.trajectory:
            speed = math.inf if last is None else math.hypot(x - last[0], y - last[1]) / STEP
            last = (x, y)
            if speed < 0.2 and lane.startswith(lane_prefix):
                since = t if since is None else since
                longest = max(longest, t - since)
            else:
                since = None
        return longest


def simulate(tmp_path, intruder: str, gap: float, end: float = 240.0, **config) -> Outcome:
    """The truck scene; when the ego first has its front on the oncoming lane, a car is added
    ``gap`` m ahead of it there (``intruder`` "moving": at 13 m/s; "standing": from rest)."""
    m = load_segment_map(NET)
    profile = odd.load_profile(ROOT / "odd_profiles" / "urban.toml")
    command = sumo_command(NET, [], [], seed=1, step_length=STEP, end=end, outputs=tmp_path)
    with SumoSession(command) as s:
        s.add_type("car", length=4.6, width=1.9, max_speed=MAX_SPEED)
        s.add_type("truck", length=12.0, width=2.4, max_speed=MAX_SPEED)
        s.add_type("av", length=4.6, width=1.9, max_speed=MAX_SPEED, accel=ACCEL, decel=DECEL,
                   min_gap=12.0)  # fmt: skip
        s.add_vehicle("truck", ["E0", "Estub"], depart=0.0, vtype="truck", depart_pos="140",
                      depart_lane="1")  # fmt: skip
        s.park("truck", "E0_1", 150.0, 10_000.0)
        s.add_vehicle(DEFAULT_EGO_ID, ROUTE, depart=5.0, vtype="av")
        s.add_vehicle("follower", ROUTE, depart=12.0, vtype="car")
        ego = AutomatedEgo(s, m, profile, Vehicle(), ["truck"], route=ROUTE[1:], seed=1,
                           accel=ACCEL, decel=DECEL, max_speed=MAX_SPEED)  # fmt: skip
        operator = operator_from_config(
            {"policy": "recommended", "response_time": {"dist": "fixed", "value": 3.0}},
            1,
            tmp_path,
        )
        cfg = AssistanceConfig(blocked_time=3.0, retry_after=10.0, **config)
        loop = AssistanceLoop(ego, operator, cfg)
        out = Outcome(loop.events, loop)
        added = False
        while s.time < end - 1e-9 and not out.arrived:
            s.step()
            now = s.time
            out.arrived = DEFAULT_EGO_ID in s.arrived()
            out.brakes |= set(s.emergency_brakes()) - {DEFAULT_EGO_ID, "truck"}
            if s.collisions():
                out.sumo_collisions.append(now)
            if DEFAULT_EGO_ID in s.departed():
                ego.restrict_to_nominal()
            if not s.present(DEFAULT_EGO_ID):
                continue
            phase = loop.step(now)
            st = s.state(DEFAULT_EGO_ID)
            out.trajectory.append((now, *st.centre, st.yaw, st.speed, st.lane, phase))
            if not added and st.lane == "-E0_1":
                added, out.entered = True, now
                speed = 13.0 if intruder == "moving" else 0.0
                s.add_moving("intruder", ONCOMING, now + STEP, "car", 1, max(st.pos - gap, 1.0),
                             speed)  # fmt: skip
            _watch(s, st, out)
    return out


def _watch(s: SumoSession, ego, out: Outcome) -> None:
    body = ego.footprint()
    for v in s.neighbours((ego.x, ego.y), 30.0, {DEFAULT_EGO_ID}):
        out.min_clearance = min(out.min_clearance, body.distance(v.footprint()))
    for vid in ("intruder", "follower"):
        if s.present(vid):
            v = s.state(vid)
            out.others.setdefault(vid, []).append((s.time, v.lane, v.pos, v.speed))


def assert_resolved(out: Outcome) -> None:
    kinds = out.kinds()
    appeared = out.others["intruder"][0][0]
    assert appeared - out.entered < 0.5, "SUMO put the car in later (not the scene meant)"
    assert "resumed" in kinds and out.arrived, kinds
    assert out.min_clearance > 0.05, f"real contact: clearance {out.min_clearance:.2f} m"
    assert out.longest_stand("-E0") < 30.0, "stood too long in the oncoming lane"
    assert not out.brakes, f"road users braked hard: {out.brakes}"


def executed_speed(out: Outcome) -> dict:
    """The last path's execution from the trajectory (not from the profile): the speed
    between consecutive centres, the profile's speed at the arc length reached, SUMO's
    reported speed off the oncoming lane, and the speed around the hand-back."""
    last = max(i for i, e in enumerate(out.events) if e.kind in ("executing", "continuing"))
    t0 = out.events[last].time
    t1 = next(e.time for e in out.events if e.kind == "resumed" and e.time >= t0)
    rows = [r for r in out.trajectory if t0 <= r[0] <= t1 + 3.0]
    t = np.array([r[0] for r in rows])
    xy = np.array([(r[1], r[2]) for r in rows])
    moved = np.concatenate([[np.nan], np.hypot(*np.diff(xy, axis=0).T) / STEP])
    poses, profile = out.loop.vehicle.profiles[-1]
    line = shapely.LineString(poses[:, :2])
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])
    reached = line.project(shapely.points(xy)) * along[-1] / line.length
    during = (t > t0 + STEP) & (t <= t1)
    lanes = [r[5] for r in rows]  # off the oncoming lane, and not in the step it leaves it
    own = np.array([not a.startswith("-") and not b.startswith("-")
                    for a, b in zip(lanes, [lanes[0], *lanes[:-1]], strict=True)])  # fmt: skip
    return {
        "error": np.abs(moved - np.interp(reached, along, profile))[during],
        "accel": np.diff(moved[1:]) / STEP,
        "reported_error": np.abs(moved - np.array([r[4] for r in rows]))[during & own],
        "handback": float(moved[t <= t1][-1]),
        "after": moved[t > t1],
        "end_speed": float(profile[-1]),
    }


@pytest.mark.slow
def test_oncoming_driver_is_held_upstream_until_the_ego_has_left(tmp_path):
    out = simulate(tmp_path, "moving", gap=75.0)
    kinds = out.kinds()
    assert_resolved(out)
    held = next(e.time for e in out.events if e.kind == "priority" and "intruder" in e.details)
    released = next(
        e.time for e in out.events if e.kind == "priority_released" and "intruder" in e.details
    )
    resumed = next(e.time for e in out.events if e.kind == "resumed")
    assert held < released <= resumed
    trace = out.others["intruder"]
    assert min(r[3] for r in trace) < 0.5, "the held driver never stopped"
    assert max(r[3] for r in trace if r[0] > released + 5.0) > 5.0  # it drives on after
    assert any(e.kind == "priority" and "follower" in e.details for e in out.events)
    assert "deadlock" not in kinds
    speed = executed_speed(out)
    assert speed["error"].max() < 0.5, "the executed speed does not follow the profile"
    assert speed["accel"].max() <= ACCEL + 0.5 and speed["accel"].min() >= -DECEL - 0.5
    assert speed["reported_error"].max() < 0.35  # SUMO reports what it drives (own lane)
    assert speed["handback"] > 5.0 and speed["handback"] >= 0.8 * speed["end_speed"]
    assert speed["after"].min() >= speed["handback"] - 0.5  # no dip after the hand-back


@pytest.mark.slow
def test_car_in_front_of_the_ego_in_the_oncoming_lane_ends_resolved(tmp_path):
    out = simulate(tmp_path, "standing", gap=14.0, deadlock_after=5.0)
    kinds = out.kinds()
    assert_resolved(out)
    assert "deadlock" in kinds
    i = kinds.index("deadlock")
    assert kinds[i + 1] == "assistance_requested"
    assert "re-plan from the pose now" in out.events[i + 1].details
