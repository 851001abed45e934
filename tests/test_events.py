"""Typed events: the spans of a timeline (constructed sequences, and against the phases the
loop was in), the text of ``events.csv`` and the message form read back (pure)."""

from __future__ import annotations

import json
from collections import Counter

import pytest

from dcpp_sumo.cosim.assistance import AssistanceConfig, AssistanceLoop, Drive, Handback, Phase
from dcpp_sumo.cosim.fleet import fleet_summary
from dcpp_sumo.errors import InputError
from dcpp_sumo.events import (
    EXECUTION_ENDS,
    Event,
    EventKind,
    Reason,
    Spans,
    from_message,
    parse,
    spans,
)
from dcpp_sumo.operators.control_centre import Link
from dcpp_sumo.run import folder as runs
from tests.test_cosim_assistance import DT, HOLD, RUNNING, FakeOperator, FakeVehicle

END = 1200.0
CASE = [
    (10.0, "blocked", ""), (15.0, "assistance_requested", ""),
    (15.1, "candidates_ready", "round 1: 1 candidate(s)"),
    (20.0, "operator_decision", "candidate 1: recommended"), (20.0, "executing", "candidate 1"),
]  # fmt: skip
"""A case up to ``executing`` at 20 s (planning 0.1 s, the operator 4.9 s)."""


def timeline(*rows):
    return [parse(*row) for row in (*CASE, *rows)]


# --- spans of constructed timelines -------------------------------------------------------


def test_cleared_before_the_manoeuvre_began_ends_the_execution():
    """Executing at 20 s, the way cleared at 21 s (Drive.VOID), the run ends at 1200 s."""
    got = spans(timeline((21.0, "cleared", "the obstacle left before the manoeuvre began")), END)
    assert got == Spans(blocked=11.0, planning=pytest.approx(0.1), operator=pytest.approx(4.9),
                        execution=1.0, mrm=0.0)  # fmt: skip


def test_a_failed_handback_ends_the_execution_and_the_mrm_lasts_until_the_retry():
    got = spans(timeline(
        (30.0, "handback_failed", "no continuation from -E0_1: ChangeTarget failed"),
        (30.0, "mrm", "hand-back failed: it stands where it is"),
        (30.0, "assistance_requested", "retry after a failed hand-back; changed: k ×1 → ×2"),
        (30.1, "candidates_ready", "round 2: 2 candidate(s)"),
        (33.0, "operator_decision", "candidate 2: test"), (33.0, "executing", "candidate 2"),
        (40.0, "resumed", "rest of the route from E1"),
    ), END)  # fmt: skip
    assert got.execution == pytest.approx(10.0 + 7.0) and got.mrm == 0.0
    assert got.operator == pytest.approx(4.9 + 2.9) and got.planning == pytest.approx(0.2)
    assert got.blocked == pytest.approx(30.0)


def test_a_deadlock_ends_the_execution_while_it_replans():
    got = spans(timeline(
        (26.0, "deadlock", "standing 6.0 s off its nominal lanes; in the way: bg1, bg2"),
        (26.0, "assistance_requested",
         "re-plan from the pose now after a deadlock; changed: k ×1 → ×2"),
        (26.1, "candidates_ready", "round 2: 1 candidate(s)"),
        (40.0, "operator_decision", "candidate 1: recommended"),
        (40.0, "executing", "candidate 1"), (50.0, "resumed", "rest of the route from E0"),
    ), END)  # fmt: skip
    assert got.execution == pytest.approx(6.0 + 10.0)
    assert got.operator == pytest.approx(4.9 + 13.9) and got.blocked == pytest.approx(40.0)


def test_reversing_out_of_a_deadlock_is_execution_and_ends_in_an_mrm():
    got = spans(timeline(
        (26.0, "deadlock", "standing 6.0 s held by a gap check; in the way: bg1"),
        (26.0, "assistance_requested",
         "re-plan from the pose now after a deadlock; changed: k ×1 → ×2"),
        (26.1, "reversing", "back along the path to where it started (Zero candidates found)"),
        (31.1, "mrm", "reversed out to where the path started"),
    ), END)  # fmt: skip
    assert got.execution == pytest.approx(6.0 + 5.0)
    assert got.planning == pytest.approx(0.1 + 0.1) and got.mrm == pytest.approx(END - 31.1)


def test_an_mrm_that_goes_on_along_the_path():
    got = spans(timeline(
        (25.0, "mrm", "gap check failed too long"),
        (35.0, "continuing", "the way along the path is free again"),
        (45.0, "resumed", "rest of the route from E0"),
    ), END)  # fmt: skip
    assert got.execution == pytest.approx(5.0 + 10.0) and got.mrm == pytest.approx(10.0)
    assert got.blocked == pytest.approx(35.0)


def test_a_link_outage_mid_manoeuvre():
    events = timeline(
        (25.0, "mrm", "link outage"), (40.0, "link_restored", ""),
        (40.5, "continuing", "the way along the path is free again"),
        (50.0, "resumed", "rest of the route from E0"),
    )  # fmt: skip
    got = spans(events, END)
    assert got.execution == pytest.approx(5.0 + 9.5) and got.mrm == pytest.approx(15.5)
    assert [e.outage for e in events if e.kind == EventKind.MRM] == [True]
    out = fleet_summary(None, {"av": events, "bv": timeline((25.0, "mrm", "3 rejections"))},
                        END, automated=2)  # fmt: skip
    assert out["mrm"] == 2 and out["link_outages"] == 1 and out["resolved"] == 1


def test_spans_still_open_run_to_the_end_and_arrival_closes_them():
    assert spans(timeline(), END) == Spans(blocked=END - 10.0, planning=pytest.approx(0.1),
                                           operator=pytest.approx(4.9),
                                           execution=END - 20.0)  # fmt: skip
    arrived = spans([parse(10.0, "blocked"), parse(30.0, "arrived")], END)
    assert arrived.blocked == 20.0


def test_rejections_count_from_the_rank():
    events = [*timeline()[:3], parse(18.0, "operator_decision", "reject")]
    assert [e.rejected for e in events] == [False, False, False, True]
    assert events[-1].rank is None and parse(*CASE[3]).rank == 1


def test_a_persons_rejection_and_replan_name_the_person_and_read_back():
    """A seat's answers: a rejection with who said it is still a rejection; a re-plan asked for
    is not one; both round-trip through the events.csv text."""
    rejected = Event(4.0, EventKind.OPERATOR_DECISION, note="human:ann: rejected")
    replan = Event(5.0, EventKind.OPERATOR_DECISION, Reason.REPLAN, note="human:ann: asked")
    assert rejected.details == "reject: human:ann: rejected" and rejected.rejected
    assert replan.details == "replan: human:ann: asked" and not replan.rejected
    assert parse(4.0, "operator_decision", rejected.details) == rejected
    assert parse(5.0, "operator_decision", replan.details) == replan
    assert parse(6.0, "operator_decision", "replan") == Event(6.0, "operator_decision", "replan")
    again = parse(5.1, "assistance_requested", "re-plan asked by the operator; changed: none")
    assert again.reason == Reason.AFTER_REPLAN


# --- spans against the phases the loop went through ---------------------------------------


def _deadlock_then_a_free_path():
    vehicle = FakeVehicle(drive_steps=[RUNNING] * 3 + [HOLD] * 200)

    def start(candidate):  # the second path is free
        vehicle.driving = True
        if any(what == "start" for what, _ in vehicle.log):
            vehicle.drive_steps = [RUNNING] * 3 + [Drive.DONE]
        vehicle.log.append(("start", candidate))

    vehicle.start = start
    return vehicle, FakeOperator([0, 0]), AssistanceConfig(deadlock_after=6.0), None


CASES = {
    "resolved": lambda: (FakeVehicle(), FakeOperator([0]), AssistanceConfig(), None),
    "void": lambda: (FakeVehicle(blocked_until=9.2, drive_steps=[HOLD, HOLD, Drive.VOID]),
                     FakeOperator([0]), AssistanceConfig(blocked_time=5.0), None),
    "withdrawn": lambda: (FakeVehicle(blocked_until=8.0), FakeOperator([0], think=20.0),
                          AssistanceConfig(blocked_time=5.0), None),
    "handback_failed": lambda: (
        FakeVehicle(handbacks=[Handback(False, "no continuation from -E0_1")]),
        FakeOperator([0, 0]), AssistanceConfig(retry_after=5.0), None),
    "deadlock": _deadlock_then_a_free_path,
    "reversing": lambda: (
        FakeVehicle(drive_steps=[RUNNING] * 3 + [HOLD] * 200, plans=["ok"] + ["none"] * 9),
        FakeOperator([0]), AssistanceConfig(deadlock_after=5.0, retry_after=10.0), None),
    "gap_timeout_then_on": lambda: (
        FakeVehicle(drive_steps=[RUNNING] * 2 + [HOLD] * 30, path_free_after=30.0),
        FakeOperator([0]), AssistanceConfig(hold_timeout=3.0, deadlock_after=100.0), None),
    "rejections": lambda: (FakeVehicle(), FakeOperator([None, None, 0]),
                           AssistanceConfig(max_rejections=2, retry_after=10.0), None),
    "cleared_during_mrm": lambda: (FakeVehicle(blocked_until=30.0, plans=["none"] * 10),
                                   FakeOperator([]), AssistanceConfig(retry_after=100.0), None),
    "link_outage": lambda: (
        FakeVehicle(drive_steps=[RUNNING] * 40 + [Drive.DONE], path_free_after=0.0),
        FakeOperator([0]), AssistanceConfig(blocked_time=5.0), Link(outages=((9.0, 20.0),))),
}  # fmt: skip
ORACLE = {
    "planning": {Phase.REQUESTED},
    "operator": {Phase.WAITING},
    "execution": {Phase.EXECUTING},
    "mrm": {Phase.MRM},
    "blocked": set(Phase) - {Phase.NOMINAL, Phase.RESUMED},
}
"""Each span is the time the loop spent in these phases (its hand-backs here never pend)."""


@pytest.mark.parametrize("case", CASES)
def test_spans_are_the_time_spent_in_each_phase(case):
    """Step the loop with scripted fakes, count the time after each step in each phase; the
    spans of its events agree (so EXECUTION_ENDS, and every other end, are the real ways out
    of the phase)."""
    vehicle, operator, config, link = CASES[case]()
    loop = AssistanceLoop(vehicle, operator, config, link=link)
    in_phase: Counter = Counter()
    t = 0.0
    while t < 90.0:
        vehicle.now = t
        phase = loop.step(t)
        in_phase[phase] += DT
        t += DT
        if phase == Phase.RESUMED:
            break
    got = spans(loop.events, t)
    for name, phases in ORACLE.items():
        assert getattr(got, name) == pytest.approx(sum(in_phase[p] for p in phases)), name
    assert (got.execution > 0.0) == (case not in ("withdrawn", "cleared_during_mrm"))
    for e in loop.events:  # what the loop writes reads back the same
        assert parse(e.time, e.kind, e.details) == e
        assert from_message(json.loads(json.dumps(e.to_message()))) == e


def test_execution_ends_are_the_kinds_that_leave_executing():
    """Every kind the loop logs at the step it leaves ``executing`` is an end of execution."""
    leaving = set()
    for build in CASES.values():
        vehicle, operator, config, link = build()
        loop = AssistanceLoop(vehicle, operator, config, link=link)
        t, before = 0.0, Phase.NOMINAL
        while t < 90.0:
            vehicle.now = t
            n = len(loop.events)
            phase = loop.step(t)
            if before == Phase.EXECUTING and phase != Phase.EXECUTING:
                leaving.add(loop.events[n].kind)  # the first event of that step
            before, t = phase, t + DT
            if phase == Phase.RESUMED:
                break
    assert leaving <= EXECUTION_ENDS
    assert {EventKind.CLEARED, EventKind.DEADLOCK, EventKind.MRM, EventKind.RESUMED,
            EventKind.HANDBACK_FAILED} <= leaving  # fmt: skip


# --- the text of events.csv and the message form --------------------------------------------


def test_structured_fields_render_the_csv_text():
    e = Event(3.0, EventKind.DEADLOCK, Reason.OFF_LANES, vehicles=("bg1", "bg2"), duration=6.0)
    assert e.details == "standing 6.0 s off its nominal lanes; in the way: bg1, bg2"
    assert parse(3.0, "mrm", "3 rejections") == Event(3.0, "mrm", Reason.REJECTIONS, count=3)
    placed = parse(0.1, "obstacle_placed", "parked_car on E0_1 at 210 m")
    assert placed.vehicles == ("parked_car",) and placed.note == "on E0_1 at 210 m"
    assert str(EventKind.MRM) == "mrm" and EventKind("cleared") == "cleared"


@pytest.mark.parametrize(
    ("kind", "details"),
    [("teleported", ""), ("blocked", "why"), ("executing", ""), ("executing", "candidate x"),
     ("executing", "candidate 01"), ("mrm", "because"), ("cleared", "the obstacle left"),
     ("obstacle_removed", ""),
     ("candidates_ready", "round 1: two candidate(s)")],
)  # fmt: skip
def test_unknown_kinds_and_details_are_errors(kind, details):
    with pytest.raises(InputError, match=kind if kind == "teleported" else "unexpected details"):
        parse(1.0, kind, details)


def test_messages_read_back_and_bad_ones_are_errors():
    e = parse(5.0, "operator_decision", "candidate 2: cheapest")
    message = e.to_message()
    assert message == {"time": 5.0, "kind": "operator_decision", "rank": 2, "note": "cheapest",
                       "details": "candidate 2: cheapest"}  # fmt: skip
    assert from_message(message) == e
    assert from_message({"time": 1, "kind": "mrm", "reason": "link_outage"}).outage
    wrong_reason = {"time": 1, "kind": "cleared", "reason": "link_outage"}
    for bad, why in [({**message, "rank": 3}, "do not match"), ({**message, "who": 1}, "who"),
                     ({"kind": "blocked"}, "time"), ({"time": 1, "kind": "x"}, "x"),
                     (wrong_reason, "reason")]:  # fmt: skip
        with pytest.raises(InputError, match=why):
            from_message(bad)


def test_run_folder_events_read_back_typed(tmp_path):
    events = [*timeline(), parse(21.0, "cleared", "the obstacle left before the manoeuvre began")]
    runs.write_events(tmp_path / runs.EVENTS, events)
    assert runs.read_event_timeline(tmp_path) == events
    frame = runs.read_events(tmp_path)
    assert list(frame["details"]) == [e.details for e in events]
    (tmp_path / runs.EVENTS).write_text("time,kind,details\n1.0,blocked,\n2.0,mrm,because\n")
    with pytest.raises(InputError, match=r"events.csv: row 2: mrm: unexpected details"):
        runs.read_event_timeline(tmp_path)


def test_fleet_events_read_back_typed_by_vehicle(tmp_path):
    from dcpp_sumo.cosim.fleet import fleet_event_rows

    events = {"ego": timeline(), "bg7": [parse(3.0, "blocked"), parse(9.5, "contact", "bg2")]}
    runs.write_rows(tmp_path / runs.FLEET_EVENTS, runs.FLEET_EVENT_COLUMNS,
                    fleet_event_rows(events))  # fmt: skip
    assert runs.read_fleet_event_timeline(tmp_path) == events
    assert runs.read_fleet_event_timeline(tmp_path)["bg7"][1].vehicles == ("bg2",)
