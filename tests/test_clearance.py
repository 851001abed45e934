"""The geometric safety check: footprints, clearances and contact episodes (known answers), and
how its contacts and SUMO's collision records are combined."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from dcpp_sumo.cosim.clearance import (
    NEAR,
    ClearanceLog,
    Contact,
    distances,
    footprints,
    lower_bounds,
    merge_contacts,
)
from dcpp_sumo.cosim.session import VehicleState

EAST, NORTH = 90.0, 0.0  # SUMO angles
EGO = (0.0, 0.0, EAST, 4.0, 2.0)  # front bumper at the origin: x in [-4, 0], y in [-1, 1]


def test_footprint_from_the_front_bumper_and_sumo_angle():
    east, north = footprints([(10.0, 0.0, EAST, 4.0, 2.0), (0.0, 10.0, NORTH, 4.0, 2.0)])
    assert east.bounds == pytest.approx((6.0, -1.0, 10.0, 1.0))
    assert north.bounds == pytest.approx((-1.0, 6.0, 1.0, 10.0))
    assert east.area == pytest.approx(8.0)


def test_footprints_agree_with_the_session_footprint():
    rng = np.random.default_rng(3)
    for x, y, angle, length, width in rng.uniform([-50, -50, 0, 0.2, 0.2], [50, 50, 360, 18, 2.6],
                                                  size=(50, 5)):  # fmt: skip
        state = VehicleState("v", "", 0.0, 0.0, x, y, angle, length, width)
        mine = footprints([(x, y, angle, length, width)])[0]
        assert mine.symmetric_difference(state.footprint()).area < 1e-9


def test_distances_known_answers():
    rows = [
        (5.0, 0.0, EAST, 4.0, 2.0),  # 1 m ahead, same heading
        (3.0, 3.0, NORTH, 2.0, 1.0),  # x in [2.5, 3.5], y in [1, 3]: 2.5 m from the ego's corner
        (-2.0, 2.0, EAST, 1.0, 2.0),  # y in [1, 3]: touching the ego's left side
        (-1.0, 0.5, 45.0, 1.0, 1.0),  # overlapping
        (-10.0, 4.0, EAST, 4.0, 2.0),  # x in [-14, -10], y in [3, 5]: corner to corner
    ]
    expected = [1.0, 2.5, 0.0, 0.0, float(np.hypot(6.0, 2.0))]
    assert distances(EGO, rows) == pytest.approx(expected, abs=1e-9)
    assert len(distances(EGO, np.zeros((0, 5)))) == 0
    assert (lower_bounds(EGO, rows) <= np.array(expected) + 1e-9).all()


def test_distances_match_pairwise_shapely():
    rng = np.random.default_rng(7)
    for _ in range(50):
        rows = rng.uniform([-12, -4, 0, 0.2, 0.2], [12, 4, 360, 12, 2.6], size=(20, 5))
        ego_poly = VehicleState("ego", "", 0, 0, *EGO).footprint()
        others = [VehicleState("v", "", 0, 0, *r).footprint() for r in rows]
        assert distances(EGO, rows) == pytest.approx(shapely.distance(ego_poly, others), abs=1e-9)


def test_clearance_log_keeps_the_minimum_and_contact_episodes():
    log = ClearanceLog()
    ahead = lambda gap: (gap + 4.0, 0.0, EAST, 4.0, 2.0)  # noqa: E731 (gap [m] ahead)
    for t, gap in [(1.0, 2.0), (1.1, 0.0), (1.2, -1.0), (1.3, 0.5), (1.4, -0.2), (1.5, 3.0)]:
        log.update(t, EGO, ["car"], np.array([ahead(gap)]))
    log.update(1.6, EGO, [], np.zeros((0, 5)))
    assert log.min_clearance == 0.0 and log.min_clearance_to == "car"
    assert log.min_clearance_at == 1.1 and log.steps == 7
    assert [(c.other, c.begin, c.end) for c in log.contacts] == [("car", 1.1, 1.2),
                                                                 ("car", 1.4, 1.4)]  # fmt: skip
    log.update(2.0, EGO, ["car"], np.array([ahead(-1.0)]))
    log.pause()  # the check ends: the open contact ends with it
    assert log.contacts[-1] == Contact("car", 2.0, 2.0, frozenset({"geometric"}), 0.0)
    assert log.coverage == [[1.0, 2.0]] and log.checked(1.55) and not log.checked(2.1)


def test_the_log_measures_exactly_only_whom_it_needs_and_misses_nothing():
    """Against measuring everybody exactly every step (random road users near the ego)."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        log, brute, brute_contacts = ClearanceLog(), np.inf, set()
        for step in range(30):
            rows = rng.uniform([-15, -6, 0, 0.3, 0.3], [15, 6, 360, 12, 2.6], size=(8, 5))
            ids = [f"u{i}" for i in range(len(rows))]
            log.update(step * 0.1, EGO, ids, rows)
            exact = distances(EGO, rows)
            brute = min(brute, exact.min())
            brute_contacts |= {(ids[i], step * 0.1) for i in np.flatnonzero(exact <= 0)}
            near = {(o, t) for o, seen in log.near.items() for t, _ in seen if t == step * 0.1}
            assert near == {(ids[i], step * 0.1) for i in np.flatnonzero(exact < NEAR)}
        log.pause()
        assert log.min_clearance == pytest.approx(brute, abs=1e-12)
        seen = {(c.other, round(t, 1)) for c in log.contacts
                for t in np.arange(c.begin, c.end + 0.05, 0.1)}  # fmt: skip
        assert {(o, round(t, 1)) for o, t in brute_contacts} == seen


def test_contacts_seen_by_both_or_reported_every_step_count_once():
    log = ClearanceLog()
    ahead = lambda gap: np.array([(gap + 4.0, 0.0, EAST, 4.0, 2.0)])  # noqa: E731
    for step in range(101):  # checked from 10 s to 20 s: the car overlaps 12.0-12.5 s
        t = round(10.0 + 0.1 * step, 1)
        log.update(t, EGO, ["car"], ahead(-0.5 if 12.0 <= t <= 12.5 else 0.4 + abs(t - 15.0)))
    log.pause()
    sumo = [
        (12.1, "car"),
        (12.2, "car"),
        (12.3, "car"),  # the geometric contact, seen by SUMO
        (15.0, "car"),
        (15.1, "car"),  # SUMO only, while the check saw the car 0.4 m away
        (30.0, "bus"),
        (30.1, "bus"),
        (30.9, "bus"),
    ]  # unchecked: one contact, counted
    merged = merge_contacts(log, sumo)
    assert [(c.other, c.begin, c.end, c.seen_by, c.counted) for c in merged] == [
        ("car", 12.0, 12.5, frozenset({"geometric", "sumo"}), True),
        ("car", 15.0, 15.1, frozenset({"sumo"}), False),
        ("bus", 30.0, 30.9, frozenset({"sumo"}), True),
    ]
    assert merged[1].clearance_m == pytest.approx(0.4) and merged[2].clearance_m is None
    assert merged[0].as_dict() == {"other": "car", "begin": 12.0, "end": 12.5,
                                   "seen_by": "geometric+sumo", "clearance_m": 0.0,
                                   "counted": True}  # fmt: skip
    assert merge_contacts(ClearanceLog(), []) == []
