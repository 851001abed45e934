"""The urban street planned with ``dcpp-sumo plan`` and exported with ``export commonroad``:
the scene the CommonRoad tests read back (the ego at ``E2_1:EGO``, a car at ``E2_1:60``)."""

from __future__ import annotations

from pathlib import Path

from dcpp_sumo import cli
from tests.conftest import ROOT

URBAN = ROOT / "networks" / "urban_street"
PROFILE = ROOT / "odd_profiles" / "urban.toml"


def export_urban_scene(tmp: Path, ego: float) -> Path:
    """The exported scene's folder (``scenario.xml``, solutions, ``meta.json``) in ``tmp``."""
    net, add = URBAN / "net.net.xml", URBAN / "urban_street.add.xml"
    cands = tmp / "c.json"
    base = ["plan", "--net", str(net), "-a", str(add), "--odd", str(PROFILE)]
    ego_at, obstacle = f"E2_1:{ego:g}", "E2_1:60"
    assert cli.main([*base, "--ego", ego_at, "--obstacle", obstacle, "--out", str(cands)]) == 0
    out = tmp / "cr"
    args = ["export", "commonroad", str(cands), "--net", str(net), "-a", str(add), "--out",
            str(out)]  # fmt: skip
    assert cli.main(args) == 0
    return out / "c"
