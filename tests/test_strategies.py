"""The strategy registry: one entry reaches scenario validation, the CLI help and the report."""

from __future__ import annotations

import pytest

from dcpp_sumo import cli
from dcpp_sumo.cosim.assistance import Mode
from dcpp_sumo.errors import InputError
from dcpp_sumo.report import tables
from dcpp_sumo.study import scenario as sc
from dcpp_sumo.study import strategies
from tests.conftest import ROOT

CREEP = strategies.Strategy(
    "the automated ego creeps past", obstacles=True, automated=True, mode=Mode.OBSERVE,
    colour="#123456", default=False,
)  # fmt: skip


def _scenario():
    return sc.load_scenario(ROOT / "scenarios" / "two_way_single.toml")


def test_an_unregistered_strategy_is_rejected():
    with pytest.raises(InputError, match="unknown strategy 'creep'"):
        _scenario().with_overrides(strategies=["creep"])


def test_a_strategy_added_to_the_registry_shows_everywhere(monkeypatch, capsys):
    monkeypatch.setitem(strategies.STRATEGIES, "creep", CREEP)
    assert _scenario().with_overrides(strategies=["creep"]).simulation.strategies == ("creep",)
    assert "creep" not in _scenario().simulation.strategies  # not a default
    with pytest.raises(SystemExit):
        cli.main(["run", "--help"])
    assert "creep" in capsys.readouterr().out
    assert list(tables.STRATEGY_ORDER)[-1] == "creep"
    assert strategies.colour("creep") == "#123456"
    assert strategies.plan("creep").mode == Mode.OBSERVE


def test_defaults_and_display_order():
    assert strategies.defaults() == ("baseline", "human", "wait", "dcpp")
    assert strategies.names() == ("baseline", "human", "wait", "nominal_reroute", "dcpp")
    assert strategies.colour("unknown") == strategies.OTHER_COLOUR
