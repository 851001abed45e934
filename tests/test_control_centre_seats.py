"""Human seats in the control centre, answered by a scripted answerer through
``ControlCentre.answer`` (the path a person's click takes): offers, answers, refusals, the
timeout, mixed pools, the link both ways, and the rows of ``requests.csv``."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import pytest

from dcpp_sumo.errors import StaleAnswer
from dcpp_sumo.operators.control_centre import REQUEST_COLUMNS, ControlCentre, Link
from dcpp_sumo.operators.remote_operator import Fixed


@dataclass(frozen=True)
class _Mod:
    parameter: str


@dataclass(frozen=True)
class _Candidate:
    rank: int
    odd_modifications: tuple = ()


@dataclass(frozen=True)
class _Set:
    """Three candidates: rank 1 nominal, rank 2 on the sidewalk, rank 3 on the bus lane."""

    candidates: tuple = (
        _Candidate(1),
        _Candidate(2, (_Mod("sidewalk"),)),
        _Candidate(3, (_Mod("bus_lane"),)),
    )

    @property
    def recommended(self):
        return self.candidates[0]


def _centre(count=0, seats=("alice",), **kw) -> ControlCentre:
    return ControlCentre(count, "recommended", Fixed(10.0), seed=1, seats=seats, **kw)


def test_a_seat_answers_through_the_link_and_the_row_says_who_and_how_long():
    link = Link(latency=Fixed(0.5))
    centre = _centre(link=link)
    port = centre.port("ego")
    ticket = port.request(_Set(), 2.0)  # arrives 2.5: the free seat takes it then
    assert centre.offers("alice", 2.4) == []
    (offer,) = centre.offers("alice", 3.0)
    assert (offer.request, offer.vehicle, offer.recommended_rank, offer.assigned_s) == (
        1, "ego", 1, 2.5,
    )  # fmt: skip
    assert offer.candidate_set is ticket.candidate_set
    centre.answer("alice", 1, "approve", 2, 100.0, 104.25, now=9.0)
    assert port.poll(ticket, 9.4) is None  # the answer crosses the link back
    decision = port.poll(ticket, 9.5)
    assert decision.choice == 1 and not decision.replan and decision.operator == "human:alice"
    assert "rank 2" in decision.reason and decision.decided_at == 9.5
    assert centre.offers("alice", 9.5) == []
    row = centre.records(20.0)[0]
    assert list(row) == list(REQUEST_COLUMNS)
    assert row["operator"] == "human:alice" and row["outcome"] == "approved"
    assert row["action"] == "approve" and row["chosen_rank"] == 2
    assert row["recommended_rank"] == 1 and row["odd_modifications"] == "sidewalk"
    assert row["decision_sim_s"] == pytest.approx(6.5)  # assigned 2.5 → answered 9
    assert row["decision_wall_s"] == pytest.approx(4.25)
    assert row["delivered"] == 9.5


def test_refused_answers_leave_the_centre_as_it_was():
    centre = _centre(seats=("alice", "bob"))
    mine = centre.port("a").request(_Set(), 0.0)
    centre.port("b").request(_Set(), 0.0)  # goes to bob
    centre.port("c").request(_Set(), 0.0)  # waits in the queue
    centre.advance(1.0)
    assert [o.request for o in centre.offers("alice", 1.0)] == [1]
    assert [o.request for o in centre.offers("bob", 1.0)] == [2]
    before = copy.deepcopy([t.record() for t in centre.tickets])
    bad = [
        (("carol", 1, "approve", 1), "no seat 'carol'"),
        (("alice", 99, "approve", 1), "unknown request 99"),
        (("alice", "1", "approve", 1), "unknown request '1'"),
        (("alice", 2, "approve", 1), "handled by human:bob"),
        (("alice", 3, "approve", 1), "not assigned to human:alice"),
        (("alice", 1, "approve", 4), "no candidate of rank 4 (ranks 1..3)"),
        (("alice", 1, "approve", None), "no candidate of rank None"),
        (("alice", 1, "approve", True), "no candidate of rank True"),
        (("alice", 1, "drive", None), "unknown action 'drive'"),
        (("alice", 1, "reject", 2), "a rank goes with approve only"),
    ]
    for args, reason in bad:
        with pytest.raises(StaleAnswer) as info:
            centre.answer(*args, 10.0, 12.0, now=1.0)
        assert reason in info.value.reason, (args, info.value.reason)
    with pytest.raises(StaleAnswer, match="before shown"):
        centre.answer("alice", 1, "approve", 1, 12.0, 10.0, now=1.0)
    assert [t.record() for t in centre.tickets] == before
    assert [o.request for o in centre.offers("alice", 1.0)] == [1]
    centre.answer("alice", 1, "reject", None, 10.0, 12.0, now=2.0)
    with pytest.raises(StaleAnswer, match="answered already"):
        centre.answer("alice", 1, "reject", None, 10.0, 12.0, now=2.0)
    assert mine.outcome() == "rejected" and mine.decided == 2.0
    assert [o.request for o in centre.offers("alice", 2.0)] == [3]  # the next one at once


def test_a_replan_is_not_a_rejection():
    centre = _centre()
    port = centre.port("ego")
    ticket = port.request(_Set(), 0.0)
    centre.answer("alice", 1, "replan", None, 0.0, 3.0, now=3.0)
    decision = port.poll(ticket, 3.0)
    assert decision.choice is None and decision.replan
    assert centre.records(5.0)[0]["outcome"] == "replan"


def test_a_mixed_pool_gives_a_free_seat_the_request_first():
    centre = _centre(count=1)  # operator 0 simulated, alice a seat
    first = centre.port("a").request(_Set(), 0.0)
    second = centre.port("b").request(_Set(), 0.0)
    centre.advance(0.0)
    assert first.operator == "human:alice" and second.operator == 0
    assert second.decided == 10.0 and second.action == "approve"
    third = centre.port("c").request(_Set(), 1.0)  # alice is busy: the simulated one at 10
    centre.advance(11.0)
    assert third.operator == 0 and third.assigned == 10.0
    summary = centre.summary(20.0, automated=3)
    assert summary["operators"] == 2 and summary["seats"] == 1
    assert [p["operator"] for p in summary["per_operator"]] == [0, "human:alice"]


def test_a_timeout_rejects_and_the_seat_takes_the_next_request():
    centre = _centre(timeout=30.0)
    port = centre.port("ego")
    late = port.request(_Set(), 0.0)
    nxt = centre.port("b").request(_Set(), 5.0)
    assert port.poll(late, 29.9) is None
    decision = port.poll(late, 30.0)
    assert decision.choice is None and not decision.replan
    assert "did not answer in 30 s" in decision.reason
    with pytest.raises(StaleAnswer, match="timed out"):
        centre.answer("alice", 1, "approve", 1, 0.0, 31.0, now=31.0)
    assert [o.request for o in centre.offers("alice", 31.0)] == [nxt.number]
    rows = centre.records(40.0)
    assert (rows[0]["outcome"], rows[0]["action"]) == ("timeout", "timeout")
    assert rows[0]["decision_wall_s"] is None
    assert centre.summary(40.0, automated=2)["timeouts"] == 1


def test_a_timeout_hands_the_request_to_a_simulated_operator_first_in_line():
    centre = _centre(count=1, timeout=30.0, on_timeout="simulated")
    late = centre.port("a").request(_Set(), 0.0)  # alice
    busy = [centre.port(v).request(_Set(), t) for v, t in (("b", 0.0), ("c", 1.0), ("d", 15.0))]
    e = centre.port("e").request(_Set(), 25.0)  # queued: operator 0 is busy until 30
    f = centre.port("f").request(_Set(), 26.0)
    centre.advance(35.0)
    assert [(t.operator, t.assigned) for t in busy] == [(0, 0.0), (0, 10.0), (0, 20.0)]
    # at 30 alice's time is up: she takes the next of the queue (e), operator 0 the
    # hand-over before f, who waited since 26
    assert (late.operator, late.assigned, late.decided) == (0, 30.0, 40.0)
    assert late.outcome() == "approved" and "human:alice did not answer in 30 s" in late.reason
    assert (e.operator, e.assigned) == ("human:alice", 30.0)
    assert f.assigned is None
    centre.advance(100.0)  # alice does not answer e either: operator 0 has it after f
    assert (f.operator, f.assigned) == (0, 40.0)
    assert (e.operator, e.assigned, e.timed_out) == (0, 60.0, "human:alice")


def test_without_simulated_operators_the_timeout_policy_decides_at_once():
    centre = _centre(timeout=20.0, on_timeout="simulated", timeout_policy="recommended")
    port = centre.port("ego")
    ticket = port.request(_Set(), 0.0)
    decision = port.poll(ticket, 20.0)
    assert decision.choice == 0 and "human:alice did not answer in 20 s" in decision.reason
    row = centre.records(30.0)[0]
    assert (row["outcome"], row["action"], row["operator"]) == ("approved", "timeout",
                                                                "human:alice")  # fmt: skip


def test_an_answer_in_an_outage_waits_for_the_link():
    centre = _centre(link=Link(latency=Fixed(0.25), outages=((10.0, 20.0),)))
    port = centre.port("ego")
    ticket = port.request(_Set(), 0.0)
    centre.answer("alice", 1, "approve", 3, 0.0, 12.0, now=12.0)
    assert port.poll(ticket, 20.0) is None
    assert port.poll(ticket, 20.25).choice == 2


def test_the_queue_view_and_a_withdrawn_request():
    centre = _centre(link=Link(latency=Fixed(1.0)))
    a = centre.port("a").request(_Set(), 0.0)
    centre.port("b").request(_Set(), 0.5)
    centre.port("c").request(_Set(), 2.5)
    view = centre.queue_view(3.0)
    assert [(e.request, e.vehicle, e.state, e.operator) for e in view] == [
        (1, "a", "handling", "human:alice"),
        (2, "b", "queued", None),
        (3, "c", "link", None),
    ]
    assert [e.waiting_s for e in view] == [3.0, 2.5, 0.5]
    centre.withdraw(a, 4.0)
    with pytest.raises(StaleAnswer, match="withdrawn"):
        centre.answer("alice", 1, "approve", 1, 0.0, 1.0, now=4.0)
    assert [o.request for o in centre.offers("alice", 4.0)] == [2]
    assert math.isclose(centre.utilisation(8.0)[0], 7 / 8)  # 1 (arrived) to 4, then 4 on
