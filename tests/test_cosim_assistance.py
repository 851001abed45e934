"""Algorithm 1 as a state machine, against a fake vehicle and a fake operator (pure logic)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import pytest
from shapely.geometry import Point

from dcpp_sumo.cosim.assistance import (
    RETRY_LADDER,
    AssistanceConfig,
    AssistanceLoop,
    Drive,
    Handback,
    Mode,
    Phase,
    RetryScale,
    Situation,
)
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
    withdrawn: list = field(default_factory=list)

    def request(self, candidate_set, now):
        self.requests += 1
        return (now + self.think, self.answers.pop(0))

    def poll(self, pending, now):
        due, choice = pending
        return FakeDecision(choice) if now >= due else None

    def withdraw(self, pending, now):
        self.withdrawn.append((pending, now))

    def reset_case(self):
        self.resets += 1


RUNNING, HOLD, DONE = Drive.RUNNING, Drive.HOLD, Drive.DONE


@dataclass
class FakeVehicle:
    """A scripted vehicle: ``drive_steps`` are drive()'s answers in order (the last one
    repeats), ``plans`` whether each FindPathCandidates finds any, ``handbacks`` resume()'s
    answers. It has moved once drive() answered RUNNING; ``stuck`` makes it stand off its
    nominal lanes with ``bg1`` in its way while held."""

    blocked_until: float = 1e9
    plans: list = field(default_factory=lambda: ["ok"] * 20)  # "ok" or "none"
    valid: list = field(default_factory=lambda: [True] * 20)
    drive_steps: list = field(default_factory=lambda: [RUNNING] * 4 + [DONE])
    handbacks: list = field(default_factory=list)  # Handback answers (default: ok)
    reversible: bool = True
    oncoming_steps: int = 0  # drive() calls for which it is in an oncoming lane
    held_now: tuple = ()
    path_free_after: float = 1e9  # time from which the interrupted path is free
    on_route: bool = True
    now: float = 0.0
    moved: bool = False
    driving: bool = False
    drives: int = 0
    scales: list = field(default_factory=list)
    log: list = field(default_factory=list)

    def stopped_behind_obstacle(self):
        return self.now < self.blocked_until

    def obstacles_gone(self):
        return self.now >= self.blocked_until

    def reroute(self):
        return False

    def find_candidates(self, scale):
        self.scales.append(scale)
        if self.plans.pop(0) == "none":
            raise NoCandidates("Zero candidates found")
        return FakeSet()

    def is_valid(self, candidate):
        return self.valid.pop(0)

    def start(self, candidate):
        self.driving = True
        self.log.append(("start", candidate))

    def drive(self):
        status = self.drive_steps.pop(0) if len(self.drive_steps) > 1 else self.drive_steps[0]
        self.drives += 1
        self.moved = self.moved or status == RUNNING
        return status

    def situation(self):
        held = self.moved and self.drive_steps[0] == HOLD
        return Situation(
            moved=self.moved,
            standing=held or not self.driving,
            exposed=self.moved,
            oncoming=self.drives <= self.oncoming_steps and self.moved,
            in_the_way=("bg1",) if held else (),
            on_route=self.on_route,
            path_free=not self.driving and self.now >= self.path_free_after,
        )

    def stand(self):
        self.driving = False
        self.log.append(("stand", self.now))

    def go_on(self):
        self.driving = True
        self.drive_steps = [RUNNING, DONE]
        self.log.append(("go_on", self.now))
        return True

    def reverse_out(self):
        if not self.reversible:
            return False
        self.drive_steps = [RUNNING] * 3 + [DONE]
        self.log.append(("reverse", self.now))
        return True

    def hold_traffic(self):
        held, self.held_now = self.held_now, ()
        return held, ()

    def release_traffic(self):
        self.log.append(("release", self.now))
        return ("bg3",)

    def minimal_risk(self):
        self.driving = False
        self.log.append(("mrm", self.now))

    def resume(self):
        self.log.append(("resume", self.now))
        answer = self.handbacks.pop(0) if self.handbacks else Handback(True, "rest of the route")
        if answer.ok and not answer.pending:
            self.moved = self.driving = False
        return answer


def run(loop, vehicle, until=200.0, stop_at=Phase.RESUMED):
    t = 0.0
    while t < until:
        vehicle.now = t
        if loop.step(t) == stop_at:
            break
        t += DT
    return [e.kind for e in loop.events]


def details(loop, kind):
    return [e.details for e in loop.events if e.kind == kind]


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
    assert details(loop, "resumed") == ["rest of the route"]
    assert vehicle.scales == [RetryScale()]


def test_blockage_that_clears_needs_no_assistance():
    vehicle = FakeVehicle(blocked_until=3.0)
    loop = AssistanceLoop(vehicle, FakeOperator([]), AssistanceConfig(blocked_time=5.0))
    run(loop, vehicle, until=20.0)
    assert [e.kind for e in loop.events] == ["blocked", "cleared"]
    assert loop.phase == Phase.NOMINAL


def test_a_request_is_withdrawn_when_the_way_clears_while_it_waits():
    vehicle = FakeVehicle(blocked_until=8.0)  # asks at 5 s, the operator would answer at 25 s
    operator = FakeOperator([0], think=20.0)
    loop = AssistanceLoop(vehicle, operator, AssistanceConfig(blocked_time=5.0))
    kinds = run(loop, vehicle, until=40.0)
    assert kinds == ["blocked", "assistance_requested", "candidates_ready", "cleared"]
    assert [now for _, now in operator.withdrawn] == [8.0]
    assert loop.phase == Phase.NOMINAL and operator.resets == 1
    assert not any(entry[0] == "start" for entry in vehicle.log)  # nothing executed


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


def test_invalid_assistance_retries_with_a_changed_request():
    vehicle = FakeVehicle(valid=[False, True])
    operator = FakeOperator([1, 0])
    loop = AssistanceLoop(vehicle, operator)
    kinds = run(loop, vehicle)
    assert kinds.count("candidates_ready") == 2 and "invalid" in kinds
    assert kinds[-1] == "resumed" and operator.requests == 2
    assert vehicle.scales[0] != vehicle.scales[1]
    assert "changed: k ×1 → ×2" in details(loop, "assistance_requested")[1]


def test_rejections_past_the_limit_trigger_mrm_then_retry():
    vehicle = FakeVehicle()
    operator = FakeOperator([None, None, 0])
    loop = AssistanceLoop(vehicle, operator, AssistanceConfig(max_rejections=2, retry_after=10.0))
    kinds = run(loop, vehicle)
    assert kinds.index("mrm") < kinds.index("executing")
    mrm = next(e for e in loop.events if e.kind == "mrm")
    retry = [e for e in loop.events if e.kind == "assistance_requested"][-1]
    assert retry.time - mrm.time == pytest.approx(10.0)
    assert ("mrm", mrm.time) in vehicle.log and kinds[-1] == "resumed"


def test_zero_candidates_is_an_mrm():
    vehicle = FakeVehicle(plans=["none", "ok"])
    loop = AssistanceLoop(vehicle, FakeOperator([0]), AssistanceConfig(retry_after=4.0))
    kinds = run(loop, vehicle)
    assert kinds[:3] == ["blocked", "assistance_requested", "mrm"] and kinds[-1] == "resumed"


def test_a_retry_never_repeats_the_failing_request():
    """Zero candidates at every retry: each request differs from the one before, the events
    say what changed, and after the last rung the ladder starts again."""
    vehicle = FakeVehicle(plans=["none"] * 12 + ["ok"])
    loop = AssistanceLoop(vehicle, FakeOperator([0]), AssistanceConfig(retry_after=2.0))
    kinds = run(loop, vehicle, until=400.0)
    assert kinds[-1] == "resumed"
    sent = vehicle.scales
    assert len(sent) == 13 and all(a != b for a, b in itertools.pairwise(sent))
    assert sent[: len(RETRY_LADDER)] == list(RETRY_LADDER)
    assert sent[len(RETRY_LADDER)] == RETRY_LADDER[0]
    why = details(loop, "assistance_requested")
    assert why[0] == "" and all("changed:" in w for w in why[1:])
    assert "reverse 0 m → 3 m" in why[4] and "k ×4 → ×1" in why[5]


def test_request_changes_read_well():
    assert RetryScale(k=2).changes(RetryScale()) == "k ×1 → ×2"
    assert RetryScale().changes(RetryScale()) == "nothing"


def test_gap_check_holding_too_long_is_an_mrm():
    vehicle = FakeVehicle(drive_steps=[HOLD] * 100)
    loop = AssistanceLoop(vehicle, FakeOperator([0]), AssistanceConfig(hold_timeout=3.0))
    run(loop, vehicle, until=30.0)
    kinds = [e.kind for e in loop.events]
    assert "mrm" in kinds and kinds.index("executing") < kinds.index("mrm")
    hold_mrm = next(e for e in loop.events if e.kind == "mrm")
    executing = next(e for e in loop.events if e.kind == "executing")
    assert hold_mrm.time - executing.time == pytest.approx(3.0 + DT)
    assert "deadlock" not in kinds  # before moving it is not a deadlock


def test_deadlock_under_way_replans_from_the_pose_now():
    """Held half-way off its lanes with a road user in the way: after deadlock_after a new
    round from where it stands, a new path, done."""
    vehicle = FakeVehicle(drive_steps=[RUNNING] * 3 + [HOLD] * 200)
    operator = FakeOperator([0, 0])
    loop = AssistanceLoop(vehicle, operator, AssistanceConfig(deadlock_after=6.0))

    def start(candidate):
        vehicle.driving = True
        if any(what == "start" for what, _ in vehicle.log):  # the new path is free
            vehicle.drive_steps = [RUNNING] * 3 + [DONE]
        vehicle.log.append(("start", candidate))

    vehicle.start = start
    kinds = run(loop, vehicle)
    assert kinds == [
        "blocked", "assistance_requested", "candidates_ready", "operator_decision",
        "executing", "deadlock", "assistance_requested", "candidates_ready",
        "operator_decision", "executing", "resumed",
    ]  # fmt: skip
    deadlock = next(e for e in loop.events if e.kind == "deadlock")
    first_hold = next(e for e in loop.events if e.kind == "executing").time + 3 * DT
    assert deadlock.time - first_hold == pytest.approx(6.0)
    assert "off its nominal lanes" in deadlock.details and "bg1" in deadlock.details
    replan = details(loop, "assistance_requested")[1]
    assert "re-plan from the pose now after a deadlock" in replan and "changed: k" in replan
    assert ("stand", pytest.approx(deadlock.time + DT)) in vehicle.log  # kept where it stands
    assert len(loop.rounds) == 2 and "mrm" not in kinds


def test_deadlock_without_candidates_reverses_out_then_retries():
    vehicle = FakeVehicle(drive_steps=[RUNNING] * 3 + [HOLD] * 200, plans=["ok"] + ["none"] * 9)
    loop = AssistanceLoop(
        vehicle, FakeOperator([0]), AssistanceConfig(deadlock_after=5.0, retry_after=10.0)
    )
    kinds = run(loop, vehicle, until=60.0, stop_at=None)
    i = kinds.index("deadlock")
    assert kinds[i : i + 4] == ["deadlock", "assistance_requested", "reversing", "mrm"]
    assert details(loop, "mrm")[0] == "reversed out to where the path started"
    assert ("reverse", pytest.approx(loop.events[i + 2].time)) in vehicle.log
    assert not vehicle.moved  # handed back where it started (behind the obstacle)
    later = [e for e in loop.events if e.kind == "assistance_requested"][2]
    assert later.time - loop.events[i + 3].time == pytest.approx(10.0)


def test_deadlock_that_cannot_reverse_stands_and_goes_on_when_the_way_is_free():
    vehicle = FakeVehicle(
        drive_steps=[RUNNING] * 3 + [HOLD] * 200,
        plans=["ok", "none"],
        reversible=False,
        path_free_after=25.0,
    )
    loop = AssistanceLoop(
        vehicle, FakeOperator([0]), AssistanceConfig(deadlock_after=5.0, retry_after=100.0)
    )
    kinds = run(loop, vehicle)
    i = kinds.index("deadlock")
    assert kinds[i:] == ["deadlock", "assistance_requested", "mrm", "continuing", "resumed"]
    assert next(e.time for e in loop.events if e.kind == "continuing") == pytest.approx(25.0)


def test_deadlock_while_reversing_out_is_an_mrm():
    vehicle = FakeVehicle(drive_steps=[RUNNING] * 3 + [HOLD] * 200, plans=["ok", "none"])
    loop = AssistanceLoop(vehicle, FakeOperator([0]), AssistanceConfig(deadlock_after=4.0))

    def stuck_reverse():
        vehicle.drive_steps = [RUNNING, HOLD]
        return True

    vehicle.reverse_out = stuck_reverse
    kinds = run(loop, vehicle, until=40.0, stop_at=None)
    assert kinds.count("deadlock") == 2
    assert details(loop, "mrm")[0] == "deadlock while reversing out"


def test_oncoming_drivers_are_held_while_the_ego_is_in_their_lane():
    vehicle = FakeVehicle(drive_steps=[RUNNING] * 8 + [DONE], oncoming_steps=5)
    vehicle.held_now = ("bg3",)
    loop = AssistanceLoop(vehicle, FakeOperator([0]))
    kinds = run(loop, vehicle)
    assert kinds.index("executing") < kinds.index("priority") < kinds.index("priority_released")
    assert details(loop, "priority") == ["drivers held: bg3"]
    assert kinds[-1] == "resumed"


def test_no_priority_when_the_scenario_says_so():
    vehicle = FakeVehicle(drive_steps=[RUNNING] * 8 + [DONE], oncoming_steps=5)
    vehicle.held_now = ("bg3",)
    loop = AssistanceLoop(vehicle, FakeOperator([0]), AssistanceConfig(hold_traffic=False))
    assert "priority" not in run(loop, vehicle)


def test_a_failed_handback_is_recorded_and_the_loop_goes_on():
    failed = Handback(False, "no continuation from -E0_1: ChangeTarget failed")
    vehicle = FakeVehicle(handbacks=[failed])
    loop = AssistanceLoop(vehicle, FakeOperator([0, 0]), AssistanceConfig(retry_after=5.0))
    kinds = run(loop, vehicle, until=80.0)
    i = kinds.index("handback_failed")
    assert kinds[i + 1] == "mrm" and "resumed" in kinds[i:]
    assert "ChangeTarget failed" in details(loop, "handback_failed")[0]
    assert "retry after a failed hand-back" in details(loop, "assistance_requested")[1]


def test_a_pending_handback_finishes_in_a_later_step():
    vehicle = FakeVehicle(handbacks=[Handback(False, "mapped onto E0_1", pending=True)])
    loop = AssistanceLoop(vehicle, FakeOperator([0]))
    kinds = run(loop, vehicle, until=60.0, stop_at=Phase.NOMINAL)
    assert kinds[-1] == "resumed" and kinds.count("resumed") == 1
    resumes = [t for what, t in vehicle.log if what == "resume"]
    assert len(resumes) == 2 and resumes[1] - resumes[0] == pytest.approx(DT)


def test_obstacle_leaving_while_off_the_route_does_not_hand_back_there():
    """Standing in the oncoming lane (MRM) when the obstacle leaves: no hand-back there (SUMO
    would turn it around); it drives its path on once the way is free."""
    vehicle = FakeVehicle(
        blocked_until=40.0,
        drive_steps=[RUNNING] * 3 + [HOLD] * 200,
        plans=["ok", "none"],
        reversible=False,
        on_route=False,
        path_free_after=60.0,
    )
    loop = AssistanceLoop(
        vehicle, FakeOperator([0]), AssistanceConfig(deadlock_after=5.0, retry_after=100.0)
    )
    kinds = run(loop, vehicle, until=120.0)
    assert "cleared" not in kinds and kinds[-2:] == ["continuing", "resumed"]


class StandingSession:
    """A session with the ego standing at the origin and given persons (for gap checks)."""

    def __init__(self, persons):
        self._persons = persons

    def state(self, vid):
        from dcpp_sumo.cosim.session import VehicleState

        return VehicleState(vid, "E0_1", 10.0, 0.0, 2.3, 0.0, 90.0, 4.6, 1.9)

    def neighbours(self, around, radius, exclude=(), of=None):
        return []

    def lane_users(self, around, radius, lanes, exclude=()):
        return iter(())

    def persons(self, around, radius):
        return [p for p in self._persons if p.distance(Point(*around)) <= radius]


@pytest.mark.parametrize(("person_x", "holds"), [(6.0, True), (40.0, False)])
def test_the_ego_yields_to_a_person_on_its_path(person_x, holds):
    import numpy as np

    from dcpp_sumo.cosim.controller import PathTracker, speed_profile
    from dcpp_sumo.cosim.manoeuvre import Dynamics, Manoeuvre
    from dcpp_sumo.cosim.perception import Perception
    from dcpp_sumo.dcpp.planning import Vehicle

    poses = np.array([[x, 0.0, 0.0, 1] for x in np.arange(0.0, 30.0, 0.5)])
    person = Point(person_x, 0.5).buffer(0.25)
    seen = Perception(StandingSession([person]), None, None, "ego", [])
    tracker = PathTracker(poses, speed_profile(poses, np.full(len(poses), 5.0), 2.0, 3.0))
    stop_at, who = Manoeuvre(seen, Vehicle(), Dynamics(), tracker=tracker).conflict()
    assert (stop_at is not None) is holds and (who == ("person",)) is holds
    if holds:
        assert stop_at < person_x - 2.3 - 1.0  # the front stops short of the person's margin


def test_link_outage_stops_a_manoeuvre_and_it_goes_on_after():
    """The link to the control centre goes down while the vehicle executes: a minimal-risk
    stop ("link outage"), standing while the link is down, then it goes on along the path."""
    from dcpp_sumo.operators.control_centre import Link

    vehicle = FakeVehicle(drive_steps=[RUNNING] * 40 + [DONE], path_free_after=0.0)
    loop = AssistanceLoop(vehicle, FakeOperator([0]), AssistanceConfig(blocked_time=5.0),
                          link=Link(outages=((9.0, 20.0),)))  # fmt: skip
    kinds = run(loop, vehicle)
    at = {e.kind: e.time for e in loop.events}
    assert kinds[:6] == ["blocked", "assistance_requested", "candidates_ready",
                         "operator_decision", "executing", "mrm"]  # fmt: skip
    assert details(loop, "mrm") == ["link outage"] and at["mrm"] == pytest.approx(9.0)
    assert at["link_restored"] == pytest.approx(20.0)
    assert kinds[-2:] == ["continuing", "resumed"] and at["continuing"] >= 20.0
    stands = [t for kind, t in vehicle.log if kind == "stand"]
    assert stands and min(stands) >= 9.0 and max(stands) <= 20.0  # stood through the outage


def test_a_manoeuvre_the_way_cleared_before_is_given_up():
    """SUMO drove the vehicle on before the manoeuvre moved it (the obstacle left while a gap
    check held it): the case ends as cleared, nothing is executed further."""
    vehicle = FakeVehicle(blocked_until=9.2, drive_steps=[HOLD, HOLD, Drive.VOID])
    operator = FakeOperator([0])
    loop = AssistanceLoop(vehicle, operator, AssistanceConfig(blocked_time=5.0))
    kinds = run(loop, vehicle, until=60.0)
    assert kinds == ["blocked", "assistance_requested", "candidates_ready", "operator_decision",
                     "executing", "cleared"]  # fmt: skip
    assert details(loop, "cleared") == ["the obstacle left before the manoeuvre began"]
    assert loop.phase == Phase.NOMINAL and operator.resets == 1 and vehicle.drives == 3
    assert not any(kind == "resume" for kind, _ in vehicle.log)  # nothing to hand back


def test_drive_answers_are_the_event_words():
    """drive()'s answers are enum members equal to their words (the spans of an execution:
    tests/test_events.py)."""
    assert [str(d) for d in Drive] == ["running", "hold", "done", "void"]


def test_a_replan_asks_again_without_counting_as_a_rejection():
    """A seat's ``replan`` (a Decision with ``replan``): the vehicle plans again at once, the
    event says who asked, and no MRM follows however often (rejections would end in one)."""
    from dcpp_sumo.operators.remote_operator import Decision

    class Replanning(FakeOperator):
        def poll(self, pending, now):
            due, choice = pending
            if now < due:
                return None
            if choice == "replan":
                return Decision(None, "human:ann: asked for a re-plan", due, 2.0, True, "human:ann")
            return FakeDecision(choice)

    vehicle = FakeVehicle()
    operator = Replanning(["replan", "replan", "replan", 0])
    loop = AssistanceLoop(vehicle, operator, AssistanceConfig(max_rejections=2))
    kinds = run(loop, vehicle)
    assert "mrm" not in kinds and kinds[-1] == "resumed" and operator.requests == 4
    asked = details(loop, "assistance_requested")
    assert sum("re-plan asked by the operator" in d for d in asked) == 3
    decided = details(loop, "operator_decision")
    assert decided[:3] == ["replan: human:ann: asked for a re-plan"] * 3
