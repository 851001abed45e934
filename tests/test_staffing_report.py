"""A small staffing sweep end to end: real SUMO runs with a shared control centre, the report's
staffing curves checked against the runs' requests.csv read with pandas alone, the operators'
intervals, and the HTML in a real headless Chromium."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from dcpp_sumo.report import document
from tests.conftest import ROOT
from tests.test_report import IMAGES, chromium, needs_chromium, severe

pytestmark = pytest.mark.slow

SWEEP = f"""
name = "staffing_small"
scenario = "{ROOT}/scenarios/grid_town_fleet.toml"
strategies = ["baseline", "dcpp"]
[set]
"simulation.end" = 500.0
"demand.random_trips.end" = 500.0
"fleet.automated_share" = 0.3
[grid]
"operators.count" = [1, 4]
"""


@pytest.fixture(scope="module")
def staffing_report(tmp_path_factory):
    from dcpp_sumo.sweep import execute, spec

    base = tmp_path_factory.mktemp("staffing")
    (base / "staffing.toml").write_text(SWEEP)
    folder, out = base / "sweep", base / "report"
    sweep = spec.load_sweep(base / "staffing.toml")
    execute.run_sweep(sweep, folder, workers=2)
    document.build_report(folder, out)
    return folder, out


def test_curves_follow_the_runs_requests(staffing_report):
    folder, out = staffing_report
    table = pd.read_csv(out / "tables" / "staffing.csv").set_index("operators")
    assert list(table.index) == [1, 4]
    runs = pd.read_parquet(folder / "runs.parquet")
    dcpp = runs[runs["strategy"] == "dcpp"].set_index("operators.count")["run_id"]
    p95 = {}
    for count, run_id in dcpp.items():
        rq = pd.read_csv(folder / "runs" / run_id / "requests.csv")
        # no operator handles two requests at once
        for _, g in rq.dropna(subset=["assigned", "decided"]).groupby("operator"):
            g = g.sort_values("assigned")
            assert (g["assigned"].to_numpy()[1:] >= g["decided"].to_numpy()[:-1] - 1e-6).all()
        end = 500.0
        stop = rq["assigned"].fillna(rq["withdrawn"].fillna(end))
        waits = (stop - rq["requested"]).clip(lower=0.0)
        p95[count] = np.percentile(waits, 95)
        assert table.loc[count, "requests"] == len(rq)
        assert table.loc[count, "p95_wait_s"] == pytest.approx(p95[count], abs=0.05)
    assert p95[1] > p95[4]  # one operator keeps the fleet waiting longer than four
    assert table.loc[1, "utilisation"] > table.loc[4, "utilisation"]
    assert (out / "staffing.png").stat().st_size > 20_000
    text = (out / "report.md").read_text()
    headline = text.splitlines()[2]
    assert re.search(r"automated vehicles in service\): (\d+ operators? \(|no staffing)", headline)


@needs_chromium
def test_staffing_section_in_headless_chromium(staffing_report):
    _, out = staffing_report
    driver = chromium()
    try:
        driver.get((out / "report.html").as_uri())
        images = driver.execute_script(IMAGES)
        rows = driver.execute_script(
            "const t = document.getElementById('staffing'); return t ? t.rows.length : 0;"
        )
        heading = driver.execute_script(
            "return Array.from(document.querySelectorAll('h2')).map(h => h.textContent);"
        )
        errors = severe(driver)
        assert driver.save_screenshot(str(out / "staffing_screenshot.png"))
    finally:
        driver.quit()
    assert not errors, errors
    assert rows == 1 + 2  # header, one and four operators
    assert heading[0] == "Staffing"
    assert images and all(done and width > 0 for done, width in images)
