"""The simulated remote operator: policies, response times, timing, reproducibility, validation.

Candidate sets are built directly from the frozen dataclasses with tiny fake paths: the
operator only reads ranks, costs and ODD modifications.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dcpp_sumo.dcpp.candidates import Candidate, CandidateSet
from dcpp_sumo.dcpp.planning import PlannedPath, Vehicle
from dcpp_sumo.dcpp.routing import OddModification, Route
from dcpp_sumo.errors import InputError
from dcpp_sumo.operators import remote_operator as ro

ORDER = ["bus_lane", "parking", "opposite_lane", "sidewalk"]


def candidate(cost: float, *parameters: str) -> Candidate:
    mods = tuple(OddModification(p, 10.0, 0) for p in parameters)
    route = Route(("a", "b"), ("a", "b"), cost, cost, 0.0, 20.0, mods)
    poses = np.array([[0.0, 0.0, 0.0, 1.0], [0.5, 0.0, 0.0, 1.0]])
    path = PlannedPath(poses, 0.5, 0, 0.0)
    return Candidate(route, path, mods, {}, cost, 1.0)


def candidate_set(*candidates: Candidate) -> CandidateSet:
    """Ranked as FindPathCandidates ranks: by cost, the cheapest recommended."""
    ranked = sorted(candidates, key=lambda c: c.cost)
    out = tuple(
        Candidate(
            c.route, c.path, c.odd_modifications, c.cost_terms, c.cost, c.min_clearance, r, r == 1
        )
        for r, c in enumerate(ranked, 1)
    )
    return CandidateSet(Vehicle(), (), out)


def params_of(cs: CandidateSet, i: int) -> set[str]:
    return {m.parameter for m in cs.candidates[i].odd_modifications}


def make(policy: str = "recommended", seed: int = 1, base_dir: Path = Path("."), **extra):
    config = {"policy": policy, "response_time": {"dist": "fixed", "value": 0.0}, **extra}
    return ro.operator_from_config(config, seed, base_dir)


def decide(op: ro.RemoteOperator, cs: CandidateSet, now: float = 0.0) -> ro.Decision:
    pending = op.request(cs, now)
    decision = op.poll(pending, pending.due)
    assert decision is not None
    return decision


# --- policies ----------------------------------------------------------------------------------

SET = candidate_set(
    candidate(10.0, "parking"),
    candidate(12.0, "bus_lane"),
    candidate(15.0, "bus_lane", "sidewalk"),
    candidate(9.0, "parking", "solid_line"),
)


def test_registry_names():
    assert set(ro.POLICIES) == {
        "recommended",
        "preference_order",
        "random",
        "reject_first",
        "reject_all",
    }
    assert set(ro.DISTRIBUTIONS) == {"fixed", "lognormal", "empirical"}
    assert "human" not in ro.POLICIES


def test_recommended_takes_the_cheapest():
    d = decide(make("recommended"), SET)
    assert d.choice == 0
    assert SET.candidates[0].recommended and SET.candidates[0].cost == 9.0
    assert "recommended" in d.reason


def test_preference_order_worst_parameter_decides():
    # costs 9 (parking+solid_line: solid_line unlisted, ranks last), 10 (parking),
    # 12 (bus_lane), 15 (bus_lane+sidewalk: worst is sidewalk) → bus_lane alone wins
    d = decide(make("preference_order", preference_order=ORDER), SET)
    assert params_of(SET, d.choice) == {"bus_lane"}
    assert d.choice == 2
    assert "bus_lane" in d.reason


def test_preference_order_other_order():
    order = ["parking", "bus_lane"]
    d = decide(make("preference_order", preference_order=order), SET)
    assert params_of(SET, d.choice) == {"parking"}  # not the cheaper parking+solid_line
    assert d.choice == 1


def test_preference_order_unlisted_ranks_last_but_is_acceptable():
    cs = candidate_set(candidate(5.0, "off_road"), candidate(30.0, "sidewalk", "shoulder"))
    d = decide(make("preference_order", preference_order=["sidewalk"]), cs)
    # both have an unlisted worst parameter: a tie on rank, so the lower cost
    assert d.choice == 0
    assert "not in the list" in d.reason
    d = decide(make("preference_order", preference_order=["sidewalk", "shoulder"]), cs)
    assert d.choice == 1


def test_preference_order_nominal_preferred_even_if_dearer():
    cs = candidate_set(candidate(10.0, "bus_lane"), candidate(50.0))
    assert cs.candidates[1].odd_modifications == ()
    d = decide(make("preference_order", preference_order=ORDER), cs)
    assert d.choice == 1
    assert "nominal" in d.reason


def test_preference_order_tie_goes_to_lower_cost():
    cs = candidate_set(candidate(8.0, "sidewalk"), candidate(14.0, "parking"))
    cs = CandidateSet(cs.vehicle, (), (*cs.candidates, candidate(11.0, "parking")))
    # indices: 0 sidewalk 8, 1 parking 14, 2 parking 11 → parking at the lower cost
    d = decide(make("preference_order", preference_order=ORDER), cs)
    assert d.choice == 2


def test_random_is_uniform_and_seeded():
    op = make("random", seed=3)
    choices = [decide(op, SET).choice for _ in range(4000)]
    counts = np.bincount(choices, minlength=4)
    assert counts.sum() == 4000 and len(counts) == 4
    assert np.all(np.abs(counts - 1000) < 120), counts
    again = make("random", seed=3)
    assert [decide(again, SET).choice for _ in range(50)] == choices[:50]
    other = make("random", seed=4)
    assert [decide(other, SET).choice for _ in range(50)] != choices[:50]


def test_reject_first_once_per_case():
    op = make("reject_first")
    first = decide(op, SET)
    assert first.choice is None and "first request" in first.reason
    assert decide(op, SET).choice == 0
    assert decide(op, SET).choice == 0
    assert op.request_count == 3
    op.reset_case()
    assert op.request_count == 0
    assert decide(op, SET).choice is None
    assert decide(op, SET).choice == 0


def test_reject_all():
    op = make("reject_all")
    assert [decide(op, SET).choice for _ in range(3)] == [None, None, None]
    op.reset_case()
    assert decide(op, SET).choice is None


def test_empty_candidate_set_is_rejected():
    d = decide(make("random"), CandidateSet(Vehicle(), (), ()))
    assert d.choice is None


# --- response times and timing ------------------------------------------------------------------


def test_fixed_exact_and_latency_twice():
    config = {"policy": "recommended", "response_time": {"dist": "fixed", "value": 3}}
    op = ro.operator_from_config({**config, "latency": 0.25}, 1, Path("."))
    pending = op.request(SET, 10.0)
    assert pending.response_time == 3.0
    assert pending.due == pytest.approx(13.5)
    assert op.poll(pending, 13.49) is None
    assert op.poll(pending, 10.0) is None
    d = op.poll(pending, 13.5)
    assert d == ro.Decision(0, d.reason, 13.5, 3.5)
    later = op.poll(pending, 20.0)
    assert later is not None and later.decided_at == pytest.approx(13.5)
    assert later.latency == pytest.approx(3.5)


def test_poll_tolerates_accumulated_step_error():
    op = make("recommended", response_time={"dist": "fixed", "value": 1.0})
    pending = op.request(SET, 0.0)
    now = sum([0.1] * 10)  # ten 0.1 s steps: 0.9999999999999999
    assert now < pending.due
    assert op.poll(pending, now) is not None
    assert op.poll(pending, 0.99) is None


def test_no_latency_by_default():
    op = make("recommended", response_time={"dist": "fixed", "value": 2.0})
    assert op.latency == 0.0
    assert op.request(SET, 1.0).due == 3.0


def lognormal_op(seed: int, median: float = 4.0, sigma: float = 0.5) -> ro.RemoteOperator:
    config = {
        "policy": "reject_all",
        "response_time": {"dist": "lognormal", "median": median, "sigma": sigma},
    }
    return ro.operator_from_config(config, seed, Path("."))


def test_lognormal_median_and_spread():
    op = lognormal_op(7)
    times = np.array([op.request(SET, 0.0).response_time for _ in range(5000)])
    assert np.median(times) == pytest.approx(4.0, rel=0.04)
    assert np.std(np.log(times)) == pytest.approx(0.5, rel=0.05)
    assert times.min() > 0


def test_lognormal_reproducible_and_seed_dependent():
    def times(seed):
        op = lognormal_op(seed)
        return [op.request(SET, 0.0).response_time for _ in range(20)]

    assert times(11) == times(11)
    assert times(11) != times(12)


def test_lognormal_sigma_zero_is_the_median():
    op = lognormal_op(1, median=2.5, sigma=0.0)
    assert {op.request(SET, 0.0).response_time for _ in range(10)} == {2.5}


@pytest.mark.parametrize("header", [True, False])
def test_empirical_samples_only_file_values(tmp_path, header):
    values = [1.5, 2.0, 7.25]
    text = ("response_time_s\n" if header else "") + "\n".join(map(str, values)) + "\n\n"
    (tmp_path / "rt.csv").write_text(text)
    config = {"policy": "recommended", "response_time": {"dist": "empirical", "file": "rt.csv"}}
    op = ro.operator_from_config(config, 5, tmp_path)
    drawn = [op.request(SET, 0.0).response_time for _ in range(300)]
    assert set(drawn) == set(values)  # only file values, and with replacement all of them
    assert op.response_time.source == tmp_path / "rt.csv"


def test_empirical_absolute_path_ignores_base_dir(tmp_path):
    (tmp_path / "rt.csv").write_text("4\n")
    config = {
        "policy": "recommended",
        "response_time": {"dist": "empirical", "file": str(tmp_path / "rt.csv")},
    }
    op = ro.operator_from_config(config, 5, tmp_path / "elsewhere")
    assert op.request(SET, 1.0).due == 5.0


# --- reproducibility -----------------------------------------------------------------------------


def run(seed: int, poll_every: float | None = None) -> list[tuple]:
    config = {
        "policy": "random",
        "response_time": {"dist": "lognormal", "median": 3.0, "sigma": 0.7},
        "latency": 0.1,
    }
    op = ro.operator_from_config(config, seed, Path("."))
    out, now = [], 0.0
    for _ in range(10):
        pending = op.request(SET, now)
        if poll_every:  # polling often, or not, must not change anything
            t = now
            while op.poll(pending, t) is None:
                t += poll_every
        decision = op.poll(pending, pending.due + 5.0)
        out.append((decision.choice, decision.decided_at, decision.latency))
        now = decision.decided_at + 1.0
        if decision.choice is not None:
            op.reset_case()
    return out


def test_same_seed_same_decisions_and_times():
    assert run(42) == run(42)
    assert run(42) == run(42, poll_every=0.1)


def test_different_seed_different_run():
    a, b = run(42), run(43)
    assert [x[2] for x in a] != [x[2] for x in b]


def test_operators_do_not_share_a_generator():
    a, b = lognormal_op(9), lognormal_op(9)
    first = a.request(SET, 0.0).response_time
    for _ in range(5):
        a.request(SET, 0.0)
    assert b.request(SET, 0.0).response_time == first


def test_policy_params_are_passed_with_the_request_number(monkeypatch):
    seen = []

    def spy(cs, rng, params):
        seen.append(dict(params))
        return 0, "spy"

    monkeypatch.setitem(ro.POLICIES, "spy", spy)
    op = ro.RemoteOperator("spy", ro.Fixed(1.0), 0, params={"preference_order": ("x",)})
    decide(op, SET)
    decide(op, SET)
    assert seen == [
        {"preference_order": ("x",), "request_number": 1},
        {"preference_order": ("x",), "request_number": 2},
    ]


def test_a_policy_choosing_outside_the_set_fails(monkeypatch):
    monkeypatch.setitem(ro.POLICIES, "bad", lambda cs, rng, params: (4, "bad"))
    with pytest.raises(ValueError, match=r"not in 0\.\.3"):
        ro.RemoteOperator("bad", ro.Fixed(1.0), 0).request(SET, 0.0)


# --- validation ----------------------------------------------------------------------------------

FIXED = {"dist": "fixed", "value": 1.0}


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"response_time": FIXED}, "operator.policy: missing (one of: recommended, "),
        (
            {"policy": "best", "response_time": FIXED},
            "operator.policy: unknown policy 'best' (valid: recommended, preference_order, "
            "random, reject_first, reject_all)",
        ),
        ({"policy": 3, "response_time": FIXED}, "operator.policy: unknown policy 3"),
        ({"policy": "human", "response_time": FIXED}, "operator.policy: 'human' has no simulated"),
        ({"policy": "recommended"}, "operator.response_time: missing"),
        ({"policy": "recommended", "response_time": 2.0}, "operator.response_time: expected"),
        (
            {"policy": "recommended", "response_time": {"value": 1}},
            "operator.response_time.dist: missing (one of: fixed, lognormal, empirical)",
        ),
        (
            {"policy": "recommended", "response_time": {"dist": "gamma"}},
            "operator.response_time.dist: unknown distribution 'gamma' (valid: fixed, lognormal",
        ),
        (
            {"policy": "recommended", "response_time": {"dist": "fixed"}},
            "operator.response_time.value: missing",
        ),
        (
            {"policy": "recommended", "response_time": {"dist": "fixed", "value": -1}},
            "operator.response_time.value: must be >= 0, got -1",
        ),
        (
            {"policy": "recommended", "response_time": {"dist": "fixed", "value": "2s"}},
            "operator.response_time.value: expected a number, got '2s'",
        ),
        (
            {"policy": "recommended", "response_time": {"dist": "fixed", "value": True}},
            "operator.response_time.value: expected a number, got True",
        ),
        (
            {"policy": "recommended", "response_time": {"dist": "fixed", "value": math.inf}},
            "operator.response_time.value: expected a number, got inf",
        ),
        (
            {"policy": "recommended", "response_time": {"dist": "lognormal", "sigma": 0.5}},
            "operator.response_time.median: missing",
        ),
        (
            {"policy": "recommended", "response_time": {"dist": "lognormal", "median": 3}},
            "operator.response_time.sigma: missing",
        ),
        (
            {
                "policy": "recommended",
                "response_time": {"dist": "lognormal", "median": 0, "sigma": 0.5},
            },
            "operator.response_time.median: must be > 0, got 0",
        ),
        (
            {
                "policy": "recommended",
                "response_time": {"dist": "lognormal", "median": 3, "sigma": -0.5},
            },
            "operator.response_time.sigma: must be >= 0, got -0.5",
        ),
        (
            {
                "policy": "recommended",
                "response_time": {"dist": "lognormal", "mean": 3, "sigma": 0.5},
            },
            "operator.response_time.mean: unknown key (valid: dist, median, sigma)",
        ),
        (
            {"policy": "recommended", "response_time": {"dist": "empirical"}},
            "operator.response_time.file: missing",
        ),
        (
            {"policy": "recommended", "response_time": {"dist": "empirical", "file": 3}},
            "operator.response_time.file: expected a file path, got 3",
        ),
        (
            {"policy": "recommended", "response_time": FIXED, "latency": -0.1},
            "operator.latency: must be >= 0, got -0.1",
        ),
        (
            {"policy": "recommended", "response_time": FIXED, "latency": "fast"},
            "operator.latency: expected a number, got 'fast'",
        ),
        (
            {"policy": "recommended", "response_time": FIXED, "latancy": 0.1},
            "operator.latancy: unknown key (valid: latency, policy, preference_order, "
            "response_time)",
        ),
        (
            {"policy": "preference_order", "response_time": FIXED},
            "operator.preference_order: missing (required by policy 'preference_order')",
        ),
        (
            {"policy": "preference_order", "response_time": FIXED, "preference_order": "parking"},
            "operator.preference_order: expected a list of O+ parameter names, got 'parking'",
        ),
        (
            {"policy": "preference_order", "response_time": FIXED, "preference_order": []},
            "operator.preference_order: empty",
        ),
        (
            {"policy": "preference_order", "response_time": FIXED, "preference_order": [1]},
            "operator.preference_order: expected parameter names, got 1",
        ),
        (
            {
                "policy": "preference_order",
                "response_time": FIXED,
                "preference_order": ["parking", "sidewalk", "parking"],
            },
            "operator.preference_order: 'parking' listed more than once",
        ),
    ],
)
def test_validation_errors(config, message):
    with pytest.raises(InputError) as info:
        ro.operator_from_config(config, 1, Path("."))
    assert str(info.value).startswith(message), str(info.value)
    assert isinstance(info.value, ValueError)


def test_human_policy_has_no_simulated_operator():
    """People answer in a control centre's seat: a simulated operator of policy human is an
    error that says where to use it and what to use instead."""
    with pytest.raises(InputError, match="has no simulated operator") as info:
        make("human")
    assert "seat" in str(info.value) and "recommended" in str(info.value)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("", "no response times in the file"),
        ("\n \n", "no response times in the file"),
        ("response_time_s\n", "no response times in the file"),
        ("1.0\nabout 3\n", "line 2: not a number"),
        ("seconds\n1.0\n", "line 1: not a number (the only header allowed is "),
        ("1.0\n-2\n", "line 2: expected seconds >= 0"),
        ("1.0\nnan\n", "line 2: expected seconds >= 0"),
        ("response_time_s,id\n1.0,a\n", "line 1: expected one column, got 2"),
    ],
)
def test_empirical_file_errors(tmp_path, text, reason):
    (tmp_path / "rt.csv").write_text(text)
    config = {"policy": "recommended", "response_time": {"dist": "empirical", "file": "rt.csv"}}
    with pytest.raises(InputError) as info:
        ro.operator_from_config(config, 1, tmp_path)
    message = str(info.value)
    assert message.startswith(f"operator.response_time.file: {tmp_path / 'rt.csv'}: "), message
    assert reason in message


def test_empirical_file_not_found(tmp_path):
    config = {"policy": "recommended", "response_time": {"dist": "empirical", "file": "no.csv"}}
    with pytest.raises(InputError) as info:
        ro.operator_from_config(config, 1, tmp_path)
    assert str(info.value) == f"operator.response_time.file: {tmp_path / 'no.csv'}: file not found"


def test_empirical_file_content_is_never_echoed(tmp_path):
    """Scenario files travel between people: an error names the file and line, not its text."""
    (tmp_path / "secret.csv").write_text("root:x:0:0:SECRET\n")
    config = {"policy": "recommended", "response_time": {"dist": "empirical", "file": "secret.csv"}}
    with pytest.raises(InputError) as info:
        ro.operator_from_config(config, 1, tmp_path)
    assert "line 1: not a number" in str(info.value)
    assert "SECRET" not in str(info.value) and "x:0:0" not in str(info.value)


@pytest.mark.parametrize(
    ("name", "reason"), [("/dev/zero", "not a regular file"), (".", "a folder")]
)
def test_empirical_file_must_be_a_regular_file(tmp_path, name, reason):
    config = {"policy": "recommended", "response_time": {"dist": "empirical", "file": name}}
    with pytest.raises(InputError, match=reason):
        ro.operator_from_config(config, 1, tmp_path)


def test_empirical_file_is_bounded(tmp_path):
    (tmp_path / "big.csv").write_text("1.0\n" * (ro.MAX_EMPIRICAL_BYTES // 4 + 1))
    config = {"policy": "recommended", "response_time": {"dist": "empirical", "file": "big.csv"}}
    with pytest.raises(InputError, match="larger than"):
        ro.operator_from_config(config, 1, tmp_path)


@pytest.mark.parametrize("seed", [-1, 1.5, "1", True])
def test_bad_seed(seed):
    with pytest.raises(InputError, match=r"^seed: expected a non-negative integer"):
        make(seed=seed)


def test_not_a_table():
    with pytest.raises(InputError, match=r"^operator: expected a table"):
        ro.operator_from_config(["recommended"], 1, Path("."))


def test_preference_order_is_kept_for_other_policies():
    op = make("recommended", preference_order=ORDER)
    assert op.params["preference_order"] == tuple(ORDER)


def test_draw_order_response_time_then_policy():
    """Known answer from an independent generator: one normal, then one integer per request."""
    op = ro.RemoteOperator("random", ro.LogNormal(3.0, 0.7), 21)
    g = np.random.default_rng(21)
    for now in (0.0, 5.0, 9.0):
        expected_rt = 3.0 * math.exp(0.7 * g.standard_normal())
        expected_choice = int(g.integers(len(SET.candidates)))
        pending = op.request(SET, now)
        assert pending.response_time == pytest.approx(expected_rt, rel=1e-12)
        assert op.poll(pending, pending.due).choice == expected_choice
