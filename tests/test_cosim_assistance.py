"""Algorithm 1 as a state machine, against a fake vehicle and a fake operator (pure logic)."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest
from shapely.geometry import Point

from dcpp_sumo.cosim.assistance import AssistanceConfig, AssistanceLoop, Mode, Phase
from dcpp_sumo.errors import NoCandidates

DT = 0.5


@dataclass
class FakeSet:
    candidates: tuple = ("a", "b")


@dataclass
class FakeDecision:
    choice: int | None
    reason: str = "test"


@dataclass
class FakeOperator:
    answers: list  # choices in order (None = reject)
    think: float = 2.0
    requests: int = 0
    resets: int = 0

    def request(self, candidate_set, now):
        self.requests += 1
        return (now + self.think, self.answers.pop(0))

    def poll(self, pending, now):
        due, choice = pending
        return FakeDecision(choice) if now >= due else None

    def reset_case(self):
        self.resets += 1


@dataclass
class FakeVehicle:
    blocked_until: float = 1e9
    plans: list = field(default_factory=lambda: ["ok"] * 10)  # "ok" or "none"
    valid: list = field(default_factory=lambda: [True] * 10)
    drive_steps: list = field(default_factory=lambda: ["running"] * 4 + ["done"])
    now: float = 0.0
    log: list = field(default_factory=list)

    def stopped_behind_obstacle(self):
        return self.now < self.blocked_until

    def obstacles_gone(self):
        return self.now >= self.blocked_until

    def reroute(self):
        return False

    def find_candidates(self):
        if self.plans.pop(0) == "none":
            raise NoCandidates("Zero candidates found")
        return FakeSet()

    def is_valid(self, candidate):
        return self.valid.pop(0)

    def start(self, candidate):
        self.log.append(("start", candidate))

    def drive(self):
        return self.drive_steps.pop(0) if len(self.drive_steps) > 1 else self.drive_steps[0]

    def minimal_risk(self):
        self.log.append(("mrm", self.now))

    def resume(self):
        self.log.append(("resume", self.now))


def run(loop, vehicle, until=200.0):
    t = 0.0
    while t < until:
        vehicle.now = t
        if loop.step(t) == Phase.RESUMED:
            break
        t += DT
    return [e.kind for e in loop.events]


def test_resolved_case():
    vehicle, operator = FakeVehicle(), FakeOperator([0])
    loop = AssistanceLoop(vehicle, operator, AssistanceConfig(blocked_time=5.0))
    kinds = run(loop, vehicle)
    assert kinds == [
        "blocked",
        "assistance_requested",
        "candidates_ready",
        "operator_decision",
        "executing",
        "resumed",
    ]
    times = {e.kind: e.time for e in loop.events}
    assert times["assistance_requested"] - times["blocked"] == pytest.approx(5.0)
    assert times["operator_decision"] - times["candidates_ready"] == pytest.approx(2.0)
    assert vehicle.log[0] == ("start", "a") and vehicle.log[-1][0] == "resume"
    assert operator.resets == 1 and len(loop.rounds) == 1


def test_blockage_that_clears_needs_no_assistance():
    vehicle = FakeVehicle(blocked_until=3.0)
    loop = AssistanceLoop(vehicle, FakeOperator([]), AssistanceConfig(blocked_time=5.0))
    run(loop, vehicle, until=20.0)
    assert [e.kind for e in loop.events] == ["blocked", "cleared"]
    assert loop.phase == Phase.NOMINAL


def test_observe_mode_never_asks_and_logs_when_the_way_clears():
    vehicle, operator = FakeVehicle(blocked_until=60.0), FakeOperator([0])
    loop = AssistanceLoop(vehicle, operator, AssistanceConfig(blocked_time=5.0), Mode.OBSERVE)
    kinds = run(loop, vehicle, until=100.0)
    assert kinds == ["blocked", "cleared"] and operator.requests == 0
    times = {e.kind: e.time for e in loop.events}
    assert times["cleared"] == pytest.approx(60.0)


def test_reroute_mode_tries_once_then_waits():
    vehicle = FakeVehicle(blocked_until=50.0)
    loop = AssistanceLoop(
        vehicle, FakeOperator([]), AssistanceConfig(blocked_time=5.0), Mode.REROUTE
    )
    kinds = run(loop, vehicle, until=100.0)
    assert kinds == ["blocked", "reroute_failed", "cleared"]


def test_obstacle_leaving_during_mrm_hands_the_ego_back():
    vehicle = FakeVehicle(blocked_until=30.0, plans=["none"] * 10)
    loop = AssistanceLoop(vehicle, FakeOperator([]), AssistanceConfig(retry_after=100.0))
    kinds = run(loop, vehicle, until=60.0)
    assert kinds == ["blocked", "assistance_requested", "mrm", "cleared"]
    assert vehicle.log[-1] == ("resume", pytest.approx(30.0, abs=DT))


def test_invalid_assistance_retries_with_fresh_candidates():
    vehicle = FakeVehicle(valid=[False, True])
    operator = FakeOperator([1, 0])
    loop = AssistanceLoop(vehicle, operator)
    kinds = run(loop, vehicle)
    assert kinds.count("candidates_ready") == 2 and "invalid" in kinds
    assert kinds[-1] == "resumed" and operator.requests == 2


def test_rejections_past_the_limit_trigger_mrm_then_retry():
    vehicle = FakeVehicle()
    operator = FakeOperator([None, None, 0])
    loop = AssistanceLoop(vehicle, operator, AssistanceConfig(max_rejections=2, retry_after=10.0))
    kinds = run(loop, vehicle)
    assert kinds.index("mrm") < kinds.index("executing")
    mrm = next(e for e in loop.events if e.kind == "mrm")
    retry = [e for e in loop.events if e.kind == "assistance_requested"][1]
    assert retry.time - mrm.time == pytest.approx(10.0)
    assert ("mrm", mrm.time) in vehicle.log and kinds[-1] == "resumed"


def test_zero_candidates_is_an_mrm():
    vehicle = FakeVehicle(plans=["none", "ok"])
    loop = AssistanceLoop(vehicle, FakeOperator([0]), AssistanceConfig(retry_after=4.0))
    kinds = run(loop, vehicle)
    assert kinds[:3] == ["blocked", "assistance_requested", "mrm"] and kinds[-1] == "resumed"


def test_gap_check_holding_too_long_is_an_mrm():
    vehicle = FakeVehicle(drive_steps=["hold"] * 100)
    loop = AssistanceLoop(vehicle, FakeOperator([0]), AssistanceConfig(hold_timeout=3.0))
    run(loop, vehicle, until=30.0)
    kinds = [e.kind for e in loop.events]
    assert "mrm" in kinds and kinds.index("executing") < kinds.index("mrm")
    hold_mrm = next(e for e in loop.events if e.kind == "mrm")
    executing = next(e for e in loop.events if e.kind == "executing")
    assert hold_mrm.time - executing.time == pytest.approx(3.0 + DT)


class StandingSession:
    """A session with the ego standing at the origin and given persons (for gap checks)."""

    def __init__(self, persons):
        self._persons = persons

    def state(self, vid):
        from dcpp_sumo.cosim.session import VehicleState

        return VehicleState(vid, "E0_1", 10.0, 0.0, 2.3, 0.0, 90.0, 4.6, 1.9)

    def neighbours(self, around, radius, exclude=()):
        return []

    def persons(self, around, radius):
        return [p for p in self._persons if p.distance(Point(*around)) <= radius]


@pytest.mark.parametrize(("person_x", "holds"), [(6.0, True), (40.0, False)])
def test_the_ego_yields_to_a_person_on_its_path(person_x, holds):
    import numpy as np

    from dcpp_sumo.cosim.controller import PathTracker, speed_profile
    from dcpp_sumo.cosim.ego import AutomatedEgo
    from dcpp_sumo.planning import Vehicle

    poses = np.array([[x, 0.0, 0.0, 1] for x in np.arange(0.0, 30.0, 0.5)])
    person = Point(person_x, 0.5).buffer(0.25)
    ego = AutomatedEgo(StandingSession([person]), None, None, Vehicle(), [])
    ego.tracker = PathTracker(poses, speed_profile(poses, np.full(len(poses), 5.0), 2.0, 3.0))
    assert ego._gap_blocked() is holds
