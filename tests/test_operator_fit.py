"""``operator fit``: decisions drawn from the simulated operator's response-time model and
policy, answered through ``ControlCentre.answer`` (a person's path) and written by the run's
own ``requests.csv`` writer, are fitted back; practice runs are left out; the fitted table
loads as a scenario's and a sweep's operator and reproduces the source distribution."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from scipy import stats

from dcpp_sumo.cli import main
from dcpp_sumo.errors import InputError
from dcpp_sumo.fileio import write_json
from dcpp_sumo.operators import fit
from dcpp_sumo.operators.control_centre import ControlCentre
from dcpp_sumo.operators.remote_operator import POLICIES, Fixed, LogNormal
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run.summary import write_requests
from dcpp_sumo.study.scenario import load_scenario, parse_scenario
from dcpp_sumo.sweep.spec import combinations, document, load_sweep
from tests.conftest import ROOT

MEDIAN, SIGMA = 6.0, 0.5
TRUE_ORDER = ("sidewalk", "bus_lane", "opposite_lane")
TWO_WAY = ROOT / "scenarios" / "two_way_single.toml"


class _Mod:
    def __init__(self, parameter):
        self.parameter = parameter


class _Cand:
    def __init__(self, rank, cost, params):
        self.rank, self.cost = rank, cost
        self.odd_modifications = tuple(_Mod(p) for p in params)


class _Set:
    def __init__(self, candidates):
        self.candidates = tuple(candidates)

    @property
    def recommended(self):
        return self.candidates[0]


def _candidate_sets(rng, n):
    """Two or three candidates, each on one O+ parameter, in a random order of cost."""
    out = []
    for _ in range(n):
        params = list(TRUE_ORDER if rng.random() < 0.7 else TRUE_ORDER[1:])
        rng.shuffle(params)
        out.append(_Set(_Cand(i + 1, 10.0 + i, [p]) for i, p in enumerate(params)))
    return out


def _seat_run(folder, rt, n, seed, practice=None):
    """``n`` requests of the ego, each answered by seat "p1" through ``centre.answer`` after
    a wall-clock time drawn from ``rt`` (the simulated operator's model), choosing as the
    ``preference_order`` policy of :data:`TRUE_ORDER` does; ``requests.csv`` by the run's
    writer, the candidate sets as the ego's rounds, ``study.json`` when ``practice`` is
    given."""
    rng = np.random.default_rng(seed)
    centre = ControlCentre(0, "recommended", Fixed(1.0), seed=seed, seats=("p1",))
    port = centre.port("ego")
    folder.mkdir(parents=True)
    times = []
    for i, cset in enumerate(_candidate_sets(rng, n)):
        now = 100.0 * i
        port.request(cset, now)
        (offer,) = centre.offers("p1", now)
        choice, _ = POLICIES["preference_order"](cset, rng, {"preference_order": TRUE_ORDER})
        shown = 1000.0 + 50.0 * i
        think = float(rt.sample(rng))
        times.append(think)
        centre.answer("p1", offer.request, "approve", cset.candidates[choice].rank, shown,
                      shown + think, now + 5.0)  # fmt: skip
        write_json(runs.candidates_path(folder, i + 1), {"candidates": [
            {"rank": c.rank, "cost": c.cost,
             "odd_modifications": [{"parameter": m.parameter} for m in c.odd_modifications]}
            for c in cset.candidates
        ]})  # fmt: skip
    write_requests(folder, centre, 100.0 * n)
    if practice is not None:
        write_json(folder / "study.json", {"schema": 1, "participant": "P01", "position": 0,
                                           "practice": practice, "order": []})  # fmt: skip
    return np.array(times)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    root = tmp_path_factory.mktemp("fit")
    source = _seat_run(root / "study" / "P01" / "1_a", LogNormal(MEDIAN, SIGMA), 240, 3, False)
    _seat_run(root / "study" / "P01" / "0_practice", Fixed(60.0), 120, 4, True)
    out = root / "operator.toml"
    code = main(["operator", "fit", str(root / "study"), "--out", str(out)])
    assert code == 0
    return root, out, source


def test_the_fit_recovers_the_lognormal_and_leaves_the_practice_out(fitted):
    root, _, source = fitted
    report = json.loads((root / "operator-fit.json").read_text())
    assert report["practice_runs_left_out"] == [str(root / "study" / "P01" / "0_practice")]
    rt = report["response_time"]
    assert rt["n"] == 240
    assert report["people"] == {"human:p1": {"n": 240, "median_s": pytest.approx(
        float(np.median(source)), abs=1e-3)}}  # fmt: skip
    assert rt["median"] == pytest.approx(MEDIAN, rel=0.10)
    assert rt["sigma"] == pytest.approx(SIGMA, rel=0.10)
    assert rt["median_ci"][0] < MEDIAN < rt["median_ci"][1]
    assert rt["sigma_ci"][0] < SIGMA < rt["sigma_ci"][1]
    # the estimates, checked independently: the log times' mean and (divisor n) deviation
    logs = np.log(source)
    assert rt["median"] == pytest.approx(math.exp(logs.mean()))
    assert rt["sigma"] == pytest.approx(logs.std(ddof=0))
    empirical = (root / "operator-empirical.csv").read_text().split()
    assert empirical[0] == "response_time_s" and len(empirical) == 241
    assert sorted(map(float, empirical[1:])) == pytest.approx(sorted(source))
    assert (root / "operator-fit.png").stat().st_size > 10_000


def test_the_choices_give_back_the_preference_order(fitted):
    root, _, _ = fitted
    choice = json.loads((root / "operator-fit.json").read_text())["choice"]
    assert choice["policy"] == "preference_order" and choice["agreement"] == 1.0
    assert choice["preference_order"] == list(TRUE_ORDER)
    assert choice["with_candidate_sets"] == 240 and choice["approved"] == 240
    assert 0.0 < choice["share_recommended"] < 1.0


def test_the_table_loads_in_a_scenario_and_a_sweep_and_reproduces_the_source(fitted, tmp_path):
    root, out, source = fitted
    table = tomllib.loads(out.read_text())
    assert set(table) == {"operator"}
    base = load_scenario(TWO_WAY)
    doc = base.resolved()
    doc["operator"] = table["operator"]
    scenario = parse_scenario(doc, base.source)
    assert scenario.operator.policy == "preference_order"
    assert scenario.operator.preference_order == TRUE_ORDER
    sweep_file = tmp_path / "sweep.toml"
    op = table["operator"]
    rt = op["response_time"]
    sweep_file.write_text(
        f'scenario = "{TWO_WAY}"\nstrategies = ["dcpp"]\n[set]\n'
        f'"operator.policy" = "{op["policy"]}"\n'
        f'"operator.preference_order" = {json.dumps(op["preference_order"])}\n'
        f'"operator.response_time" = {{ dist = "lognormal", median = {rt["median"]}, '
        f"sigma = {rt['sigma']} }}\n"
    )
    sweep = load_sweep(sweep_file)
    (combo,) = combinations(sweep)
    swept = parse_scenario(document(sweep, combo), base.source)
    for key in ("policy", "preference_order", "response_time"):  # (latency: the base's)
        assert getattr(swept.operator, key) == getattr(scenario.operator, key)
    operator = swept.operator.build(seed=11)
    cset = _Set([_Cand(1, 1.0, ["sidewalk"])])
    drawn = [operator.request(cset, 0.0).response_time for _ in range(400)]
    assert stats.ks_2samp(drawn, source).pvalue > 0.05
    # and the empirical table beside it loads as a distribution too
    doc["operator"] = {**table["operator"], "response_time": {
        "dist": "empirical", "file": str(root / "operator-empirical.csv")}}  # fmt: skip
    values = parse_scenario(doc, base.source).operator.response_time.values
    assert sorted(values) == pytest.approx(sorted(source))


def test_bad_inputs_exit_2_and_nothing_is_overwritten(fitted, tmp_path, capsys):
    root, out, _ = fitted
    before = out.read_text()
    assert main(["operator", "fit", str(root / "study"), "--out", str(out)]) == 2
    assert "exists already" in capsys.readouterr().err and out.read_text() == before
    assert main(["operator", "fit", str(tmp_path / "nope"), "--out", str(tmp_path / "o.toml")]) == 2
    assert "not a folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert (
        main(["operator", "fit", str(tmp_path / "empty"), "--out", str(tmp_path / "o.toml")]) == 2
    )
    assert "no run with requests.csv" in capsys.readouterr().err
    with pytest.raises(InputError, match="at least 2 needed"):
        fit.fit_operator([root / "study" / "P01" / "0_practice"], tmp_path / "p.toml")
    assert not (tmp_path / "p.toml").exists()
