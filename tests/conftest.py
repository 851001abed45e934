"""Shared paths and fixtures."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
NETWORKS = ROOT / "networks"
PROFILES = ROOT / "odd_profiles"
SHARED_NETWORKS = ROOT.parent / "shared" / "networks"


@pytest.fixture
def tiny_net() -> Path:
    return DATA / "tiny.net.xml"


@pytest.fixture
def tiny_add() -> Path:
    return DATA / "tiny.add.xml"


@cache
def bundled_map(name: str):
    """The segment map of bundled network ``name`` (``networks/NAME``, with its additional
    file), once per test session."""
    from dcpp_sumo.network.segments import load_segment_map

    folder = NETWORKS / name
    return load_segment_map(folder / "net.net.xml", [folder / f"{name}.add.xml"])


@cache
def bundled_profile(name: str):
    """The bundled ODD profile ``odd_profiles/NAME.toml``, once per test session."""
    from dcpp_sumo.dcpp import odd

    return odd.load_profile(PROFILES / f"{name}.toml")


def shared_network(relative: str) -> Path:
    """A real network from ../shared/networks, or skip the test with the reason."""
    path = SHARED_NETWORKS / relative
    if not path.exists():
        pytest.skip(
            f"real network {relative} not found: {SHARED_NETWORKS} is absent on this checkout"
        )
    return path


@pytest.fixture(scope="session")
def smoke_sweep(tmp_path_factory):
    """The bundled smoke sweep run once per test session: (sweep, folder, outcome)."""
    from dcpp_sumo.sweep import execute, spec

    out = tmp_path_factory.mktemp("smoke") / "sweep"
    sweep = spec.load_sweep(ROOT / "sweeps" / "smoke.toml")
    return sweep, out, execute.run_sweep(sweep, out, workers=2)
