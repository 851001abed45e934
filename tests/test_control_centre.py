"""The control centre's queue: against Erlang C, by hand, and its invariants."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from dcpp_sumo.operators.control_centre import (
    ControlCentre,
    Link,
    busy_overlaps,
    erlang_c,
    mmc_mean_wait,
    outage_intervals,
)
from dcpp_sumo.operators.remote_operator import Fixed


@dataclass(frozen=True)
class _Candidate:
    rank: int = 1
    odd_modifications: tuple = ()


@dataclass(frozen=True)
class _Set:
    """A candidate set with one candidate (the policies read only ``candidates``)."""

    candidates: tuple = (_Candidate(),)

    @property
    def recommended(self):
        return self.candidates[0]


@dataclass(frozen=True)
class _Exponential:
    """Exponential handling times with mean ``mean`` [s] (the M of M/M/c)."""

    mean: float

    def sample(self, rng: np.random.Generator) -> float:
        return float(rng.exponential(self.mean))


def test_erlang_c_known_values():
    assert erlang_c(1, 0.5, 1.0) == pytest.approx(0.5)  # M/M/1: P(wait) = ρ
    assert erlang_c(2, 1.0, 1.0) == pytest.approx(1.0 / 3.0)
    # c = 3, a = 2: (8/6 · 3) / (1 + 2 + 2 + 4) = 4/9
    assert erlang_c(3, 2.0, 1.0) == pytest.approx(4.0 / 9.0)
    assert erlang_c(2, 2.0, 1.0) == 1.0
    assert mmc_mean_wait(1, 0.5, 1.0) == pytest.approx(1.0)  # ρ / (μ − λ)


@pytest.mark.parametrize("servers, load", [(1, 0.7), (3, 2.4), (4, 2.0)])
def test_mean_wait_matches_erlang_c(servers, load):
    """Poisson arrivals, exponential handling, a long horizon: the simulated mean wait is the
    M/M/c one within a few percent."""
    mean_service = 60.0
    rate = load / mean_service
    centre = ControlCentre(servers, "recommended", _Exponential(mean_service), seed=11)
    port = centre.port("av")
    rng = np.random.default_rng(5)
    t = 0.0
    for _ in range(60_000):
        t += rng.exponential(1.0 / rate)
        port.request(_Set(), t)
    centre.advance(math.inf)
    waits = np.array([k.assigned - k.requested for k in centre.tickets])
    expected = mmc_mean_wait(servers, rate, 1.0 / mean_service)
    assert waits.mean() == pytest.approx(expected, rel=0.06)
    assert (waits > 0).mean() == pytest.approx(erlang_c(servers, rate, 1 / mean_service), abs=0.02)


def test_a_deterministic_queue_by_hand():
    centre = ControlCentre(2, "recommended", Fixed(10.0), seed=1)
    ports = [centre.port(f"av{i}") for i in range(4)]
    tickets = [p.request(_Set(), float(i)) for i, p in enumerate(ports)]
    assert ports[0].poll(tickets[0], 9.9) is None
    decision = ports[0].poll(tickets[0], 10.0)
    assert decision.choice == 0 and decision.decided_at == 10.0
    centre.advance(100.0)
    assert [(k.assigned, k.operator, k.decided) for k in tickets] == [
        (0.0, 0, 10.0),
        (1.0, 1, 11.0),
        (10.0, 0, 20.0),
        (11.0, 1, 21.0),
    ]
    assert [r["wait_s"] for r in (k.record() for k in tickets)] == [0.0, 0.0, 8.0, 8.0]
    assert centre.utilisation(40.0) == [0.5, 0.5]


def test_most_blocked_first_serves_the_longest_queue_first():
    centre = ControlCentre(1, "recommended", Fixed(10.0), seed=1, discipline="most_blocked_first")
    first = centre.port("a").request(_Set(), 0.0)  # the operator is busy until 10
    few = centre.port("b", held_up=lambda: 1).request(_Set(), 1.0)
    many = centre.port("c", held_up=lambda: 7).request(_Set(), 2.0)
    centre.advance(100.0)
    assert first.assigned == 0.0 and many.assigned == 10.0 and few.assigned == 20.0
    fifo = ControlCentre(1, "recommended", Fixed(10.0), seed=1)
    a, b, c = (fifo.port(v).request(_Set(), t) for v, t in (("a", 0.0), ("b", 1.0), ("c", 2.0)))
    fifo.advance(100.0)
    assert (a.assigned, b.assigned, c.assigned) == (0.0, 10.0, 20.0)


def test_a_rejection_and_the_retry_queue_again():
    centre = ControlCentre(1, "reject_first", Fixed(5.0), seed=1)
    port = centre.port("av")
    first = port.request(_Set(), 0.0)
    other = centre.port("other").request(_Set(), 1.0)
    assert port.poll(first, 5.0).choice is None  # rejected
    retry = port.request(_Set(), 5.0)  # behind "other", who waited since 1 s
    centre.advance(50.0)
    assert other.assigned == 5.0 and retry.assigned == 10.0
    assert retry.request_number == 2 and retry.choice == 0


def test_an_outage_holds_messages_until_the_link_is_back():
    link = Link(latency=Fixed(0.5), outages=((10.0, 30.0),))
    centre = ControlCentre(1, "recommended", Fixed(4.0), seed=1, link=link)
    port = centre.port("av")
    before = port.request(_Set(), 0.0)  # arrives 0.5, decided 4.5, back at 5.0
    during = port.request(_Set(), 12.0)  # leaves at 30: arrives 30.5, decided 34.5, back 35
    centre.advance(100.0)
    assert (before.arrived, before.decided, before.due) == (0.5, 4.5, 5.0)
    assert (during.arrived, during.decided, during.due) == (30.5, 34.5, 35.0)
    assert not link.up(15.0) and link.up(30.0)
    # a decision made during an outage waits for the link, too
    late = ControlCentre(1, "recommended", Fixed(11.0), seed=1, link=link)
    ticket = late.port("av").request(_Set(), 0.0)  # decided at 11.5, inside the outage
    late.advance(100.0)
    assert ticket.decided == 11.5 and ticket.due == 30.5


def test_no_operator_serves_two_requests_at_once_and_more_operators_wait_less():
    waits = {}
    for count in (1, 4):
        centre = ControlCentre(count, "recommended", _Exponential(40.0), seed=3)
        rng = np.random.default_rng(8)
        t = 0.0
        for i in range(3000):
            t += rng.exponential(50.0)
            centre.port(f"av{i % 25}").request(_Set(), t)
        centre.advance(math.inf)
        records = [k.record() for k in centre.tickets]
        assert busy_overlaps(records) == []
        assert all(r["assigned"] >= r["arrived"] for r in records)
        waits[count] = centre.summary(t, automated=25)["mean_wait_s"]
    assert waits[1] > 5 * waits[4]
    # the check itself finds an overlap
    rows = [
        {"request": 1, "operator": 0, "assigned": 0.0, "decided": 10.0},
        {"request": 2, "operator": 0, "assigned": 5.0, "decided": 12.0},
    ]
    assert busy_overlaps(rows) == [(1, 2)]


def test_outages_are_a_seeded_poisson_process():
    a = outage_intervals(6.0, Fixed(20.0), 36_000.0, np.random.default_rng(2))
    b = outage_intervals(6.0, Fixed(20.0), 36_000.0, np.random.default_rng(2))
    assert a == b
    assert 40 <= len(a) <= 80  # 60 expected over 10 h
    assert all(e - s >= 20.0 - 1e-9 for s, e in a)
    assert all(a[i][1] < a[i + 1][0] for i in range(len(a) - 1))
    assert outage_intervals(0.0, Fixed(20.0), 1e6, np.random.default_rng(2)) == ()


def test_a_withdrawn_request_leaves_the_queue_and_frees_its_operator():
    centre = ControlCentre(1, "recommended", Fixed(10.0), seed=1)
    handled = centre.port("a").request(_Set(), 0.0)  # operator busy 0..10
    queued = centre.port("b").request(_Set(), 1.0)
    behind = centre.port("c").request(_Set(), 2.0)
    centre.port("b").withdraw(queued, 4.0)  # b's way cleared while it waited
    centre.port("a").withdraw(handled, 6.0)  # a's too, while the operator handled it
    centre.advance(100.0)
    assert queued.assigned is None and queued.outcome() == "withdrawn"
    assert (handled.decided, handled.outcome()) == (6.0, "withdrawn")
    assert (behind.assigned, behind.operator, behind.decided) == (6.0, 0, 16.0)
    assert centre.utilisation(20.0) == [0.8]  # 0..6 and 6..16
    assert busy_overlaps([k.record() for k in centre.tickets]) == []
    # a decided request stays as it was
    centre.port("c").withdraw(behind, 110.0)
    assert behind.outcome() == "approved"


def test_waits_of_requests_never_assigned_count_until_withdrawn_or_the_end():
    centre = ControlCentre(1, "recommended", Fixed(300.0), seed=1)
    centre.port("a").request(_Set(), 0.0)  # assigned at once, wait 0, decided after the end
    early = centre.port("b").request(_Set(), 1.0)
    centre.port("c").request(_Set(), 2.0)  # still queued at the end (200): 198 s at least
    centre.port("b").withdraw(early, 11.0)  # withdrawn after 10 s: below 30, outcome unknown
    summary = centre.summary(200.0, automated=3)
    assert (summary["withdrawn"], summary["pending"], summary["answered"]) == (1, 2, 0)
    assert summary["mean_wait_s"] == pytest.approx((0.0 + 10.0 + 198.0) / 3, abs=1e-3)
    assert summary["p_wait_over_30s"] == 0.5  # of a (0 s) and c (> 30 s); b is left out
