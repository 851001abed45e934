"""Reports: over the smoke sweep (numbers against an independent recomputation with pandas),
over paired runs, the HTML in a real headless Chromium, the markdown's image links, bad input."""

from __future__ import annotations

import re
import shutil

import pandas as pd
import pytest

from dcpp_sumo import cli
from dcpp_sumo.report import document, tables

pytestmark = pytest.mark.slow
CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")


@pytest.fixture(scope="module")
def report(smoke_sweep, tmp_path_factory):
    _, folder, _ = smoke_sweep
    out = tmp_path_factory.mktemp("report") / "smoke"
    document.build_report(folder, out)
    return folder, out


def time_losses(path):
    """timeLoss by vehicle id, read with pandas alone (not with dcpp_sumo's reader)."""
    frame = pd.read_xml(path, xpath=".//tripinfo", parser="etree")
    return frame.set_index("id")["timeLoss"]


def test_numbers_match_a_recomputation_from_the_run_folders(report):
    folder, out = report
    sweep_runs = pd.read_parquet(folder / "runs.parquet")
    reported = pd.read_csv(out / "tables" / "runs.csv")
    assert len(reported) == len(sweep_runs)
    base = sweep_runs[sweep_runs["strategy"] == "baseline"].set_index("combination")["run_id"]
    expected = {}
    for row in sweep_runs.itertuples():
        if row.strategy == "baseline":
            continue
        a = time_losses(folder / "runs" / row.run_id / "tripinfo.xml")
        b = time_losses(folder / "runs" / base[row.combination] / "tripinfo.xml")
        skip = {"ego", "breakdown"}
        a, b = a[~a.index.isin(skip)], b[~b.index.isin(skip)]
        common = a.index.intersection(b.index)
        expected[row.run_id] = (a[common] - b[common]).sum()
    got = reported.set_index("run_id")
    assert (got.loc[got["strategy"] == "baseline", "vs_baseline.time_loss_diff_s"] == 0).all()
    got = got[got["strategy"] != "baseline"]
    assert set(got.index) == set(expected)
    for run_id, value in expected.items():
        assert got.loc[run_id, "vs_baseline.time_loss_diff_s"] == pytest.approx(value, abs=0.01)
    summary = pd.read_csv(out / "tables" / "by_strategy.csv").set_index("strategy")
    for strategy, g in reported.groupby("strategy"):
        if strategy != "baseline":
            mean = g["vs_baseline.time_loss_diff_s"].mean()
            assert summary.loc[strategy, "diff_vs_baseline_s"] == pytest.approx(mean, abs=0.01)
            assert summary.loc[strategy, "ci_low_s"] <= mean + 0.01
            assert summary.loc[strategy, "ci_high_s"] >= mean - 0.01
    assert summary.loc["dcpp", "runs"] == (sweep_runs["strategy"] == "dcpp").sum()


def test_markdown_links_and_headline(report):
    _, out = report
    text = (out / "report.md").read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert links and all((out / link).is_file() for link in links)
    summary = pd.read_csv(out / "tables" / "by_strategy.csv")
    assert text.splitlines()[2] == tables.headline(summary)
    assert "costs the traffic" in text.splitlines()[2]
    for name in ("by_strategy", "ego", "odd_modifications", "runs"):
        assert (out / "tables" / f"{name}.csv").is_file()
        assert (out / "tables" / f"{name}.parquet").is_file()


@pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER), reason="Debian's chromium and "
                    "chromium-driver are not installed (.ci/run installs them)")  # fmt: skip
def test_html_report_in_headless_chromium(report):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    _, out = report
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1280,2400"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        driver.get((out / "report.html").as_uri())
        images = driver.execute_script(
            "return Array.from(document.images).map(i => [i.complete, i.naturalWidth]);"
        )
        rows = driver.execute_script(
            "const t = document.getElementById('headline'); return t ? t.rows.length : 0;"
        )
        errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert driver.save_screenshot(str(out / "screenshot.png"))
    finally:
        driver.quit()
    assert not errors, errors
    assert len(images) >= 3 and all(done and width > 0 for done, width in images)
    assert rows >= 1 + 4  # header and the four strategies
    assert (out / "screenshot.png").stat().st_size > 10_000


def test_report_of_paired_runs(tmp_path):
    from dcpp_sumo import runner
    from tests.test_runner import shortened

    paired = tmp_path / "paired"
    runner.run_paired(shortened(end=300.0), paired, workers=2)
    out = tmp_path / "report"
    assert cli.main(["report", str(paired), "--out", str(out), "--format", "md"]) == 0
    assert (out / "report.md").is_file() and not (out / "report.html").exists()
    assert (out / "time_space.png").is_file()


def test_report_bad_input(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path), "--out", str(tmp_path / "r")]) == 2
    assert "not a run, paired-run or sweep folder" in capsys.readouterr().err
    (tmp_path / "r").mkdir()
    assert cli.main(["report", str(tmp_path), "--out", str(tmp_path / "r")]) == 2
    assert cli.main(["report", str(tmp_path), "--out", str(tmp_path / "x"), "--format", "pdf"]) == 2
