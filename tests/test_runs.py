"""Run folders: SUMO output readers and the per-vehicle time-loss matching (known answers), and
the ego's status and timings from an event timeline (pure)."""

from __future__ import annotations

import pytest

from dcpp_sumo.cosim.assistance import Mode
from dcpp_sumo.errors import InputError
from dcpp_sumo.events import parse
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run.summary import ego_summary

TRIPINFO_BASE = """<tripinfos>
    <tripinfo id="a" depart="0.00" arrival="50.00" duration="50.00" routeLength="500.00"
              waitingTime="0.00" timeLoss="4.50" departDelay="0.00" vType="DEFAULT_VEHTYPE"/>
    <tripinfo id="b" depart="5.00" arrival="60.00" duration="55.00" routeLength="500.00"
              waitingTime="1.00" timeLoss="6.25" departDelay="0.10" vType="DEFAULT_VEHTYPE"/>
    <tripinfo id="c" depart="9.00" arrival="70.00" duration="61.00" routeLength="500.00"
              waitingTime="0.00" timeLoss="2.00" departDelay="0.00" vType="DEFAULT_VEHTYPE"/>
    <tripinfo id="ego" depart="1.00" arrival="40.00" duration="39.00" routeLength="400.00"
              waitingTime="0.00" timeLoss="1.00" departDelay="0.00" vType="ego_av"/>
</tripinfos>
"""
TRIPINFO_RUN = """<tripinfos>
    <tripinfo id="a" depart="0.00" arrival="90.00" duration="90.00" routeLength="500.00"
              waitingTime="30.00" timeLoss="44.50" departDelay="0.00" vType="DEFAULT_VEHTYPE"/>
    <tripinfo id="b" depart="5.00" arrival="63.00" duration="58.00" routeLength="500.00"
              waitingTime="1.00" timeLoss="9.25" departDelay="0.10" vType="DEFAULT_VEHTYPE"/>
    <tripinfo id="d" depart="12.00" arrival="-1.00" duration="188.00" routeLength="300.00"
              waitingTime="100.00" timeLoss="120.00" departDelay="0.00" vType="DEFAULT_VEHTYPE"/>
    <tripinfo id="ego" depart="1.00" arrival="140.00" duration="139.00" routeLength="400.00"
              waitingTime="90.00" timeLoss="101.00" departDelay="0.00" vType="ego_av"/>
</tripinfos>
"""


@pytest.fixture
def trips(tmp_path):
    (tmp_path / "base.xml").write_text(TRIPINFO_BASE)
    (tmp_path / "run.xml").write_text(TRIPINFO_RUN)
    return runs.read_tripinfo(tmp_path / "run.xml"), runs.read_tripinfo(tmp_path / "base.xml")


def test_read_tripinfo_marks_unfinished_vehicles(trips):
    run, base = trips
    assert list(run.index) == ["a", "b", "d", "ego"]
    assert run.loc["a", "timeLoss"] == 44.5 and run.loc["b", "departDelay"] == pytest.approx(0.1)
    assert not run.loc["d", "arrived"] and run.loc["a", "arrived"]
    assert base["arrived"].all()


def test_time_loss_difference_matches_vehicles_by_id(trips):
    run, base = trips
    diff = runs.time_loss_difference(run, base, exclude={"ego"})
    # a: 44.5 - 4.5 = 40, b: 9.25 - 6.25 = 3; c only in the baseline, d only in the run
    assert diff["matched"] == 2
    assert diff["time_loss_diff_s"] == pytest.approx(43.0)
    assert diff["mean_time_loss_diff_s"] == pytest.approx(21.5)
    assert diff["affected"] == 1  # only a lost more than 5 s
    assert diff["only_in_run"] == ["d"] and diff["only_in_baseline"] == ["c"]


def test_readers_name_the_file_on_bad_input(tmp_path):
    bad = tmp_path / "tripinfo.xml"
    bad.write_text("<tripinfos><tripinfo id='a'")
    with pytest.raises(InputError, match=r"tripinfo\.xml: malformed SUMO output"):
        runs.read_tripinfo(bad)
    with pytest.raises(InputError, match=r"summary\.json: not found"):
        runs.read_summary(tmp_path)


def test_read_statistics_and_collisions(tmp_path):
    (tmp_path / "statistics.xml").write_text(
        '<statistics><vehicles loaded="10" inserted="9" running="1" waiting="0"/>'
        '<teleports total="2" jam="2" yield="0" wrongLane="0"/>'
        '<safety collisions="1" emergencyStops="0" emergencyBraking="3"/></statistics>'
    )
    stats = runs.read_statistics(tmp_path / "statistics.xml")
    assert stats["teleports.total"] == 2 and stats["safety.emergencyBraking"] == 3
    (tmp_path / "collisions.xml").write_text(
        '<collisions><collision time="12.30" type="collision" lane="E0_1" pos="50.0" '
        'collider="x" victim="y" colliderType="t" victimType="t" colliderSpeed="3" '
        'victimSpeed="0" colliderPos="0,0" victimPos="0,0" colliderAngle="0" victimAngle="0"/>'
        "</collisions>"
    )
    frame = runs.read_collisions(tmp_path / "collisions.xml")
    assert list(frame["collider"]) == ["x"] and frame["time"].iloc[0] == pytest.approx(12.3)


def test_without_timings_drops_wall_clock_values():
    summary = {"status": "resolved", "timing": {"wall_s": 3.0}, "ego": {"planning_ms": 9.0, "x": 1}}
    assert runs.without_timings(summary) == {"status": "resolved", "ego": {"x": 1}}


def events(*pairs):
    """Typed events from ``(time, kind[, details])`` as events.csv writes them."""
    return [parse(t, kind, *details) for t, kind, *details in pairs]


class Round:
    def __init__(self, ms):
        self.timing_ms = {"total": ms}


def moved_after(times):
    return lambda t: next((m for m in times if m >= t), None)


def test_ego_summary_of_a_resolved_case():
    timeline = events(
        (10.0, "blocked"),
        (15.0, "assistance_requested"),
        (15.1, "candidates_ready", "round 1: 2 candidate(s)"),
        (23.1, "operator_decision", "reject"),
        (23.1, "candidates_ready", "round 2: 2 candidate(s)"),
        (30.1, "operator_decision", "candidate 1: recommended"),
        (30.1, "executing", "candidate 1"),
        (45.0, "resumed", "rest of the route from E0"),
    )
    out = ego_summary(timeline, [Round(120.0), Round(80.0)], [], Mode.ASSIST, 100.0,
                      moved_after([31.0]))  # fmt: skip
    assert out["status"] == "resolved"
    assert out["blocked_s"] == pytest.approx(21.0)  # standing from 10 s until it moved at 31 s
    assert out["detection_s"] == pytest.approx(5.0)
    assert out["operator_s"] == pytest.approx(15.0)  # 8 s for the rejection + 7 s
    assert out["execution_s"] == pytest.approx(14.9)
    assert out["resolution_s"] == pytest.approx(35.0)
    assert out["planning_ms"] == pytest.approx(200.0)
    assert out["rounds"] == 2 and out["rejections"] == 1 and out["mrm"] == 0


@pytest.mark.parametrize(
    ("tail", "execution"),
    [
        # the way cleared before the manoeuvre began (Drive.VOID)
        ([(21.0, "cleared", "the obstacle left before the manoeuvre began")], 1.0),
        # the path driven, the hand-back failed: it stands, then plans its way on
        ([(30.0, "handback_failed", "no continuation of the route"),
          (30.0, "mrm", "hand-back failed: it stands where it is")], 10.0),
        # a deadlock under way: it stands while it re-plans, a second path from 60 s
        ([(26.0, "deadlock", "standing 5.0 s held by a gap check; in the way: bg1"),
          (26.0, "assistance_requested",
           "re-plan from the pose now after a deadlock; changed: k ×1 → ×2"),
          (26.1, "candidates_ready", "round 2: 1 candidate(s)"),
          (60.0, "operator_decision", "candidate 1: recommended"),
          (60.0, "executing", "candidate 1"), (70.0, "resumed", "rest of the route from E0")],
         6.0 + 10.0),
    ],
)  # fmt: skip
def test_execution_ends_at_every_way_out_of_executing(tail, execution):
    """executing at 20 s, then the tail; the run ends at 1200 s: ``execution_s`` counts only
    the time spent driving a path (a ``cleared`` at 21 s gave 1180 s once)."""
    timeline = events(
        (10.0, "blocked"), (15.0, "assistance_requested"),
        (15.1, "candidates_ready", "round 1: 1 candidate(s)"),
        (20.0, "operator_decision", "candidate 1: recommended"), (20.0, "executing", "candidate 1"),
        *tail,
    )  # fmt: skip
    out = ego_summary(timeline, [], [], Mode.ASSIST, 1200.0)
    assert out["execution_s"] == pytest.approx(execution)
    assert out["operator_s"] == pytest.approx(4.9 + (33.9 if len(tail) > 2 else 0.0))


def test_a_request_withdrawn_ends_the_operator_span():
    """The way cleared while the request waited (withdrawn): the operator's time ends there."""
    timeline = events(
        (10.0, "blocked"), (15.0, "assistance_requested"),
        (15.1, "candidates_ready", "round 1: 2 candidate(s)"),
        (18.0, "cleared", "the obstacle left while the request waited"),
    )  # fmt: skip
    out = ego_summary(timeline, [], [], Mode.ASSIST, 1200.0)
    assert out["operator_s"] == pytest.approx(2.9) and out["execution_s"] == 0.0
    assert out["status"] == "cleared"


def test_short_episodes_before_the_blockage_do_not_count():
    timeline = events(
        (20.0, "blocked"), (20.7, "cleared"),  # a moment in a queue at a junction
        (91.4, "blocked"), (552.7, "cleared"),
    )  # fmt: skip
    out = ego_summary(timeline, [], [], Mode.OBSERVE, 700.0, moved_after([20.8, 553.0]), 5.0)
    assert out["blocked_at"] == 91.4 and out["status"] == "cleared"
    assert out["blocked_s"] == pytest.approx(553.0 - 91.4)
    assert out["resolution_s"] == pytest.approx(552.7 - 91.4)


@pytest.mark.parametrize(
    ("timeline", "mode", "status"),
    [
        ([], Mode.ASSIST, "no_assistance_needed"),
        ([(10.0, "blocked"), (60.0, "cleared")], Mode.OBSERVE, "cleared"),
        ([(10.0, "blocked")], Mode.OBSERVE, "unresolved"),
        ([(10.0, "blocked"), (15.1, "mrm", "2 rejections")], Mode.ASSIST, "mrm"),
        ([(10.0, "blocked"), (15.0, "rerouted")], Mode.REROUTE, "resolved"),
        ([(10.0, "blocked"), (15.0, "reroute_failed")], Mode.REROUTE, "unresolved"),
    ],
)
def test_ego_status(timeline, mode, status):
    out = ego_summary(events(*timeline), [], [], mode, 100.0)
    assert out["status"] == status
    if status == "unresolved":
        assert out["blocked_s"] == pytest.approx(90.0) and out["resolution_s"] is None
