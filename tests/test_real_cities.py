"""The bundled real-city sweeps (integration, slow): each validates, and the first placement of
each city simulates with ``dcpp`` in real SUMO without failing (``sweeps/*_city.toml`` on the
networks in ``../shared/networks``; about 20 s per city once the prepared net and the demand
are cached)."""

from __future__ import annotations

import pytest

from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import process
from dcpp_sumo.study.scenario import parse_scenario
from dcpp_sumo.sweep import spec
from tests.conftest import ROOT, shared_network

pytestmark = pytest.mark.slow
CITIES = {
    "hamburg_tavf": "TAVF-Hamburg/network.net.xml.gz",
    "doerpfeldstr": "Doerpfeldstr/net.net.xml.gz",
    "bologna_pasubio": "bologna/pasubio/pasubio_buslanes.net.xml",
}
"""City → its net in ../shared/networks (the sweep is ``sweeps/<city>_city.toml``)."""


def load(city: str) -> spec.Sweep:
    shared_network(CITIES[city])
    return spec.load_sweep(ROOT / "sweeps" / f"{city}_city.toml")


@pytest.mark.parametrize("city", sorted(CITIES))
def test_the_sweep_places_cars_on_single_lane_streets(city):
    sweep = load(city)
    specs = spec.expand(sweep)
    assert len(sweep.placements) >= 10
    assert {s.strategy for s in specs} == {"baseline", "wait", "dcpp"}
    assert len(spec.unique_runs(specs)) == 3 * len(sweep.placements)
    assert sweep.base.network.prepare  # the real nets have no <neigh> opposites


@pytest.mark.parametrize("city", sorted(CITIES))
def test_one_placement_runs_with_dcpp(city, tmp_path):
    sweep = load(city)
    first = next(s for s in spec.expand(sweep) if s.strategy == "dcpp")
    scenario = parse_scenario(spec.scenario_of(sweep, first), sweep.base.source)
    summary = process.run_isolated(scenario, "dcpp", tmp_path / city)
    assert summary["status"] != "failed", summary.get("error")
    events = runs.read_events(tmp_path / city)
    assert "obstacle_placed" in set(events["kind"])
