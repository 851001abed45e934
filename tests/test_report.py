"""Reports: over the smoke sweep (numbers against an independent recomputation with pandas),
over paired runs, the HTML in a real headless Chromium, the markdown's image links, bad input;
over hand-made sweep folders whose answers are known: collisions against the baseline, the
near/far split and its noise floor, runs needed, replicates, case pages and the city map."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image
from scipy import stats as scipy_stats
from scipy.stats import t as t_dist

from dcpp_sumo import cli
from dcpp_sumo.report import data as report_data
from dcpp_sumo.report import document, exposure, figures, statistics, tables
from tests.conftest import NETWORKS, ROOT

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
needs_chromium = pytest.mark.skipif(
    not (CHROMIUM and CHROMEDRIVER),
    reason="Debian's chromium and chromium-driver are not installed (.ci/run installs them)",
)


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


@pytest.mark.slow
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
            # two runs (below 5, where no coverage was measured): Student's t, recomputed with
            # scipy from the two values, and the table says so
            diffs = g["vs_baseline.time_loss_diff_s"]
            assert len(diffs) == 2 and diffs.min() < diffs.max()
            low, high = scipy_stats.t.interval(0.95, 1, loc=mean, scale=scipy_stats.sem(diffs))
            assert summary.loc[strategy, "ci_low_s"] == pytest.approx(low, abs=0.01)
            assert summary.loc[strategy, "ci_high_s"] == pytest.approx(high, abs=0.01)
            assert summary.loc[strategy, "ci_method"] == "t"
    assert summary.loc["dcpp", "runs"] == (sweep_runs["strategy"] == "dcpp").sum()


def headline_of(markdown: str) -> list[str]:
    """The headline's lines in report.md: from the third line to the first empty one."""
    lines = markdown.splitlines()[2:]
    return lines[: lines.index("")]


@pytest.mark.slow
def test_markdown_links_and_headline(report):
    _, out = report
    text = (out / "report.md").read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert links and all((out / link).is_file() for link in links)
    summary = pd.read_csv(out / "tables" / "by_strategy.csv")
    safety = pd.read_csv(out / "tables" / "safety.csv")
    cases = pd.read_csv(out / "tables" / "cases.csv")
    assert headline_of(text) == tables.headline_sentences(summary, safety, cells=cases)
    assert "costs the traffic" in headline_of(text)[0]
    assert "within 100 m of the obstacle" in headline_of(text)[1]
    for name in ("by_strategy", "safety", "cases", "ego", "odd_modifications", "runs"):
        assert (out / "tables" / f"{name}.csv").is_file()
        assert (out / "tables" / f"{name}.parquet").is_file()
    assert "[The animation](animation.gif)" in text and (out / "animation_still.png").is_file()
    pages = re.findall(r"\]\((cases/case-\d+\.md)\)", text)
    assert pages and all((out / page).is_file() for page in pages)
    for page in set(pages):  # every case page's figures are beside it
        body = (out / page).read_text()
        figures_linked = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", body)
        assert figures_linked and all((out / "cases" / f).is_file() for f in figures_linked)


def chromium():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1280,2400"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


IMAGES = "return Array.from(document.images).map(i => [i.complete, i.naturalWidth]);"


def severe(driver) -> list:
    return [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]


@pytest.mark.slow
@needs_chromium
def test_html_report_in_headless_chromium(report):
    from selenium.webdriver.common.by import By

    _, out = report
    driver = chromium()
    try:
        driver.get((out / "report.html").as_uri())
        images = driver.execute_script(IMAGES)
        animation = driver.execute_script(
            "const a = document.querySelector('img.animation');"
            " return a ? [a.complete, a.naturalWidth, a.src.slice(0, 15)] : null;"
        )
        rows = driver.execute_script(
            "const t = document.getElementById('headline'); return t ? t.rows.length : 0;"
        )
        errors = severe(driver)
        assert driver.save_screenshot(str(out / "screenshot.png"))
        links = driver.find_elements(By.CSS_SELECTOR, "#cases a")
        hrefs = sorted({a.get_attribute("href") for a in links})
        links[-1].click()  # the case page opens from the cases table and renders
        page_title = driver.find_element(By.TAG_NAME, "h1").text
        page_images = driver.execute_script(IMAGES)
        page_errors = severe(driver)
        driver.find_element(By.LINK_TEXT, "← the report").click()
        back = driver.current_url
    finally:
        driver.quit()
    assert not errors, errors
    assert len(images) >= 3 and all(done and width > 0 for done, width in images)
    assert animation is not None and animation[0] and animation[1] > 0, animation
    assert animation[2] == "data:image/gif;"
    with Image.open(out / "animation.gif") as gif:  # it decodes, frame by frame, and moves
        assert gif.n_frames > 1
        gif.seek(0)
        first = np.asarray(gif.convert("RGB"))
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB"))
    assert (first != last).any()
    assert rows >= 1 + 4  # header and the four strategies
    assert (out / "screenshot.png").stat().st_size > 10_000
    cases = pd.read_csv(out / "tables" / "cases.csv")["case"].unique()
    assert len(hrefs) == len(cases) == 2  # the smoke sweep's two seeds
    assert all((out / "cases" / Path(h).name).is_file() for h in hrefs)
    assert re.search(r"Case \d+$", page_title), page_title
    assert not page_errors, page_errors
    assert page_images and all(done and width > 0 for done, width in page_images)
    assert back.endswith("/report.html")


@pytest.mark.slow
def test_report_of_paired_runs(tmp_path):
    from dcpp_sumo.run import paired as paired_runs
    from tests.test_runner import shortened

    paired = tmp_path / "paired"
    paired_runs.run_paired(shortened(end=300.0), paired, workers=2)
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


# --- hand-made sweep folders: known answers ------------------------------------------------

NET = NETWORKS / "grid_town" / "net.net.xml"
PROFILE = ROOT / "odd_profiles" / "urban.toml"
ROUTES = {  # the obstacle stands on A2B2_1 (A2 = (0, 300), B2 = (150, 300))
    "pass": "A1A2 A2B2 B2B3",  # drives past the obstacle
    "oncoming": "B2A2 A2A1",  # the lane beside it
    "far1": "D0D1 D1D2",  # the other end of the grid (x = 450)
    "far2": "C0D0 D0D1",
    "rerouted": "D2D3 D3C3",  # its route is far, but it was seen on the obstacle's edge
}


def write_run(folder: Path, strategy: str, losses: dict, lane: str = "A2B2_1", seed: int = 1,
              collisions: int = 0, ego_collisions: int = 0,
              status: str | None = None) -> None:  # fmt: skip
    """A run folder as the runner writes it, with the figures the report reads."""
    folder.mkdir(parents=True)
    obstacle = {"id": "breakdown", "lane": lane, "pos": 60.0, "length": 4.6, "begin": 100.0,
                "duration": 300.0, "kind": "breakdown"}  # fmt: skip
    scenario = {"name": "hand_made", "network": {"net": str(NET), "additional": []},
                "odd": {"profile": str(PROFILE)}, "demand": {"route_files": []},
                "simulation": {"end": 600.0, "seed": seed}, "obstacle": [obstacle]}  # fmt: skip
    (folder / "manifest.json").write_text(json.dumps({"schema": 1, "scenario": scenario}))
    status = status or {"dcpp": "resolved", "wait": "cleared"}.get(strategy, "no_assistance_needed")
    summary = {
        "schema": 1, "strategy": strategy, "seed": seed, "status": status,
        "ego": {"blocked_at": None if strategy == "baseline" else 110.0,
                "resolution_s": 30.0 if status == "resolved" else None, "odd_modifications": []},
        "traffic": {"time_loss_s": float(sum(losses.values())), "collisions": collisions,
                    "ego_collisions": ego_collisions, "teleports": 0, "max_queue_vehicles": 1},
        "timing": {"simulated_s": 600.0},
    }  # fmt: skip
    (folder / "summary.json").write_text(json.dumps(summary))
    trips = "".join(
        f'<tripinfo id="{v}" depart="1.00" arrival="200.00" timeLoss="{t}" vType="car"/>'
        for v, t in losses.items()
    )
    (folder / "tripinfo.xml").write_text(f"<tripinfos>{trips}</tripinfos>")
    vehicles = "".join(
        f'<vehicle id="{v}" depart="1.00"><route edges="{ROUTES[v.split("-")[0]]}"/></vehicle>'
        for v in losses
    )
    (folder / "demand.rou.xml").write_text(f"<routes>{vehicles}</routes>")
    times = np.arange(100.0, 140.0)
    seen = "pass" if lane == "A2B2_1" else "far1"  # a vehicle whose route has the lane
    pd.DataFrame({"time": np.concatenate([times, times]), "vehicle": [seen] * 40 + ["ego"] * 40,
                  "lane": lane, "pos": np.concatenate([times - 100, times - 95]),
                  "speed": 5.0}).to_parquet(folder / "blocked_edge.parquet")  # fmt: skip
    if strategy == "dcpp":
        write_executed_path(folder, lane)


def write_executed_path(folder: Path, lane: str) -> None:
    """One candidate round and the ego's assisted trajectory: 3 m to the left of the lane."""
    from dcpp_sumo.network.sumo_reader import read_net

    record = read_net(NET).lanes[lane]
    at = np.linspace(30.0, 90.0, 31)
    centre = np.array([exposure.point_on_lane(record.shape, record.length, a) for a in at])
    d = np.gradient(centre, axis=0)
    left = np.column_stack([-d[:, 1], d[:, 0]]) / np.linalg.norm(d, axis=1)[:, None]
    path = centre + left * 3.0 * np.exp(-(((at - 58.0) / 12.0) ** 2))[:, None]
    box = [centre[14] - left[14], centre[15] - left[15], centre[15] + left[15],
           centre[14] + left[14]]  # fmt: skip
    (folder / "candidates").mkdir()
    (folder / "candidates" / "round-1.json").write_text(json.dumps({
        "schema": 1, "obstacles": [{"polygon": [p.tolist() for p in box]}],
        "candidates": [{"rank": 1, "recommended": True, "path": [[*p, 0.0, 1] for p in path]}],
    }))  # fmt: skip
    pd.DataFrame({"time": 110.0 + np.arange(len(path)), "x": path[:, 0], "y": path[:, 1],
                  "yaw": 0.0, "speed": 3.0, "lane": lane, "pos": at, "segment": lane,
                  "phase": "executing", "assisted": True,
                  "odd_parameter": ""}).to_parquet(folder / "ego.parquet")  # fmt: skip


def write_sweep(folder: Path, rows: list[dict], replicates: bool = False) -> Path:
    """sweep.json and runs.parquet over run folders written under runs/<run_id>."""
    table = pd.DataFrame(rows)
    if not replicates:
        table = table.drop(columns=["replicate"], errors="ignore")
    table.to_parquet(folder / "runs.parquet", index=False)
    (folder / "sweep.json").write_text(json.dumps({"schema": 1, "name": "hand_made", "axes": {}}))
    return folder


BASE_LOSSES = {"pass": 10.0, "oncoming": 10.0, "far1": 10.0, "far2": 10.0, "rerouted": 10.0}


@pytest.fixture
def two_cases(tmp_path):
    """Case 0 on A2B2_1: baseline 2 collisions, wait 2, dcpp 3 (the ego 1); wait makes the
    vehicles near the obstacle lose 30 s, 10 s and 20 s (pass, oncoming, rerouted), the far
    ones +5 s and -5 s. Case 1 on D0D1_1 (where only far1 and far2 pass): nothing changes."""
    folder = tmp_path / "sweep"
    rows = []
    cases = {
        0: ("A2B2_1", {"baseline": ({}, 2, 0), "wait": ({"pass": 30, "oncoming": 10,
            "rerouted": 20, "far1": 5, "far2": -5}, 2, 0), "dcpp": ({"pass": 2}, 3, 1)}),
        1: ("D0D1_1", {"baseline": ({}, 0, 0), "wait": ({}, 0, 0), "dcpp": ({}, 0, 0)}),
    }  # fmt: skip
    for combination, (lane, by_strategy) in cases.items():
        for strategy, (extra, collisions, ego) in by_strategy.items():
            run_id = f"{combination}{strategy}"
            losses = {v: t + extra.get(v, 0.0) for v, t in BASE_LOSSES.items()}
            write_run(folder / "runs" / run_id, strategy, losses, lane, collisions=collisions,
                      ego_collisions=ego)  # fmt: skip
            rows.append({"run_id": run_id, "strategy": strategy, "combination": combination,
                         "placement.lane": lane})  # fmt: skip
    # the rerouted vehicle was seen on the obstacle's edge in case 0's wait run
    seen = folder / "runs" / "0wait" / "blocked_edge.parquet"
    frame = pd.read_parquet(seen)
    pd.concat([frame, frame.assign(vehicle="rerouted")]).to_parquet(seen)
    return write_sweep(folder, rows)


def test_collisions_against_the_baseline_of_the_same_case(two_cases, tmp_path):
    data = report_data.collect(two_cases)
    t = data.table.set_index("run_id")
    assert t.loc["0dcpp", "vs_baseline.collisions"] == 1  # 3 against the baseline's 2
    assert t.loc["0wait", "vs_baseline.collisions"] == 0  # as many as the baseline
    assert t.loc["0dcpp", "vs_baseline.ego_collisions"] == 1
    safety = tables.safety(data).set_index("strategy")
    assert safety.loc["baseline", "collisions"] == 2
    assert safety.loc["dcpp", ["collisions", "collisions_vs_baseline", "cases_more_collisions",
                               "ego_collisions"]].tolist() == [3, 1, 1, 1]  # fmt: skip
    assert safety.loc["wait", ["collisions", "collisions_vs_baseline"]].tolist() == [2, 0]
    html = document.html_table(tables.safety(data), "safety")
    cells = dict(re.findall(r"<tr><td>(\w+)</td>(.*?)</tr>", html))
    assert cells["dcpp"].count('class="bad"') == 5  # collisions, +1, 1 case, ego 1, ego +1
    assert 'class="bad"' not in cells["wait"] and 'class="bad"' not in cells["baseline"]
    text = tables.headline(tables.by_strategy(data), tables.safety(data))
    assert "more collisions than the baseline of the same cases: dcpp +1 (3 against 2)" in text
    assert "the ego collided: dcpp 1" in text


SCALE3 = math.sqrt(1 + 2 * exposure.NEAR_CORRELATION)
"""What three near vehicles' correlation makes of a sum of three independent far ones."""


def test_near_and_far_vehicles_and_the_noise_floor(two_cases):
    data = report_data.collect(two_cases)
    wait = data.table.set_index("run_id").loc["0wait"]
    # near: pass (through the obstacle), oncoming (beside it), rerouted (seen on its edge)
    assert (wait["near.vehicles"], wait["near.diff_s"]) == (3, 60.0)
    assert (wait["far.vehicles"], wait["far.diff_s"]) == (2, 0.0)
    assert wait["vs_baseline.time_loss_diff_s"] == 60.0
    # three far vehicles drawn from {+5, -5}: |sum| is 5 or 15; 15 with probability 1/4, scaled
    # for three near vehicles' correlation ρ
    assert wait["noise_floor_s"] == pytest.approx(15.0 * SCALE3, abs=1e-3)
    assert bool(wait["within_noise"]) is False
    runs = two_cases / "runs"  # on D0D1 the far ones are the near ones
    near = exposure.near_vehicles(runs / "1wait", runs / "1baseline")
    assert near.vehicles - {"ego"} == {"far1", "far2"}  # (the ego is left out of every figure)
    assert data.table.set_index("run_id").loc["1wait", "near.vehicles"] == 2
    assert sorted(data.delays.loc[data.delays["run_id"] == "0wait", "vehicle"]) == [
        "oncoming", "pass", "rerouted"]  # fmt: skip


def test_noise_floor_of_known_draws():
    draws = exposure.noise_draws(np.full(10, -4.0), 3, "run")
    assert np.allclose(draws, -12.0 * SCALE3) and exposure.noise_floor(draws) == 12.0 * SCALE3
    assert np.isnan(exposure.noise_floor(exposure.noise_draws(np.array([]), 3, "run")))
    assert np.all(exposure.noise_draws(np.array([1.0, 2.0]), 0, "run") == 0)


def test_the_noise_sentence_says_on_which_nets_the_floor_was_measured():
    """Both measured false-alarm rates (grid_town held out, the real city), nothing beyond."""
    row = {"strategy": "wait", "diff_vs_baseline_s": 50.0, "ci_low_s": 20.0, "ci_high_s": 80.0,
           "near_diff_s": 40.0, "noise_floor_s": 30.0, "runs": 12, "failed": 0,
           "near_ci_low_s": 10.0, "near_ci_high_s": 70.0}  # fmt: skip
    text = next(s for s in tables.headline_sentences(pd.DataFrame([row])) if "noise" in s)
    assert "wait 40 s" in text and "above the noise, unadjusted, floor 30 s" in text
    assert "4.8 % of 480 null comparisons on grid_town held out from the fit" in text
    assert "6.4 % of 960 on Bologna Pasubio (not measured on other networks" in text


def test_runs_needed_from_the_variance():
    # s = 141.42 s and the t quantile (z gave 8 and 31): 11 runs give 2.228 * 141.42 / √11 =
    # 95.0 s (10: 101.2 s); for 50 s, 34 give 49.3 s (33: 50.1 s)
    assert tables.runs_needed([100.0, 300.0], 100.0) == 11
    assert tables.runs_needed([100.0, 300.0], 50.0) == 34
    assert (
        t_dist.ppf(0.975, 33) * 141.4214 / 34**0.5
        <= 50.0
        < t_dist.ppf(0.975, 32) * 141.4214 / 33**0.5
    )
    assert tables.runs_needed([100.0], 100.0) != tables.runs_needed([100.0], 100.0)  # NaN


def test_routes_of_flows_trips_and_named_routes():
    routes = exposure.parse_routes(b"""<routes>
        <route id="r" edges="A B"/>
        <vehicle id="v1" route="r" depart="0"/>
        <vehicle id="v2" depart="0"><routeDistribution><route edges="C"/><route edges="D"/>
        </routeDistribution></vehicle>
        <trip id="t" from="E" to="F" via="G"/>
        <flow id="f" from="H" to="I" begin="0" end="9" number="3"/>
    </routes>""")
    assert routes.edges("v1") == {"A", "B"} and routes.edges("v2") == {"C", "D"}
    assert routes.edges("t") == {"E", "F", "G"} and routes.edges("f.2") == {"H", "I"}
    near = exposure.Near(frozenset({"v1"}), frozenset({"f"}))
    assert near.mask(pd.Index(["v1", "f.0", "f", "t"])).tolist() == [True, True, False, False]


def test_case_pages_linked_and_the_city_map(two_cases, tmp_path):
    out = tmp_path / "report"
    assert cli.main(["report", str(two_cases), "--out", str(out), "--near-radius", "100",
                     "--ci-half-width", "10"]) == 0  # fmt: skip
    html = (out / "report.html").read_text()
    for case in (0, 1):
        assert f'href="cases/case-00{case}.html"' in html
        page = (out / "cases" / f"case-00{case}.html").read_text()
        assert "href='../report.html'" in page and page.count("data:image/png;base64,") == 2
        assert f"(cases/case-00{case}.md)" in (out / "report.md").read_text()
        md = (out / "cases" / f"case-00{case}.md").read_text()
        assert f"](case-00{case}/time_space.png)" in md and f"](case-00{case}/scene.png)" in md
    cases = pd.read_csv(out / "tables" / "cases.csv")
    wait = cases[(cases["case"] == 0) & (cases["strategy"] == "wait")].iloc[0]
    assert (wait["near_diff_s"], wait["far_diff_s"]) == (60, 0)
    assert wait["noise_floor_s"] == pytest.approx(15 * SCALE3, abs=0.01)
    assert (cases.loc[cases["strategy"] == "dcpp", "collisions_vs_baseline"] == [1, 0]).all()
    assert (out / "city_map.png").is_file()


def test_city_map_frames_the_placements_and_marks_the_unresolved(two_cases, tmp_path):
    import matplotlib.pyplot as plt

    drawn = {}
    original = figures.save_figure

    def keep(fig, out):
        drawn["axes"] = [(ax.get_xlim(), ax.get_ylim(), ax.collections) for ax in fig.axes]
        return original(fig, out)

    status = two_cases / "runs" / "1dcpp" / "summary.json"
    summary = json.loads(status.read_text())
    status.write_text(json.dumps({**summary, "status": "mrm"}))
    data = report_data.collect(two_cases)
    figures.save_figure = keep
    try:
        assert figures.city_map(data, tmp_path / "city.png") is not None
    finally:
        figures.save_figure = original
    plt.close("all")
    (x0, x1), (y0, y1), collections = drawn["axes"][0]
    # the placements: (65, 298) on A2B2 and (452, 60) on D0D1 (the net: 0-450 m x 0-450 m)
    assert -40 < x0 < 65 - 60 and 452 + 60 < x1 < 560 and -80 < y0 < 0 and 298 < y1 < 420
    from matplotlib.collections import PathCollection
    from matplotlib.markers import MarkerStyle

    markers = {tuple(c.get_offsets()[0].round()): c.get_paths()[0] for c in collections
               if isinstance(c, PathCollection)}  # fmt: skip
    assert len(markers) == 2  # a circle at case 0 (resolved), a cross at case 1 (mrm)
    cross = MarkerStyle("X").get_path().vertices
    by_x = sorted(markers.items())
    assert by_x[0][0][0] < 100 and by_x[0][1].vertices.shape != cross.shape
    assert by_x[1][0][0] > 400 and np.allclose(by_x[1][1].vertices, cross)


@pytest.fixture
def replicated(tmp_path):
    """One case, three replicates (seeds): wait's total differences 60, 20 and 100 s."""
    folder = tmp_path / "sweep"
    rows = []
    for r, extra in enumerate((60.0, 20.0, 100.0)):
        for strategy in ("baseline", "wait"):
            run_id = f"{r}{strategy}"
            losses = dict(BASE_LOSSES, **{"pass": 10.0 + (extra if strategy == "wait" else 0)})
            write_run(folder / "runs" / run_id, strategy, losses, seed=100 + r)
            rows.append({"run_id": run_id, "strategy": strategy, "combination": r,
                         "placement.lane": "A2B2_1", "replicate": r})  # fmt: skip
    return write_sweep(folder, rows, replicates=True)


def test_replicates_are_one_case_with_the_runs_needed(replicated, tmp_path):
    data = report_data.collect(replicated)
    assert set(data.table["case"]) == {0} and sorted(data.table["replicate"].unique()) == [0, 1, 2]
    cases = tables.cases(data, half_width=20.0)
    row = cases.iloc[0]
    assert (row["replicates"], row["diff_vs_baseline_s"]) == (3, 60.0)
    assert row["sd_s"] == pytest.approx(40.0)
    # all three differences above 0: 2 of the 8 sign patterns reach |60 + 20 + 100| (one cell)
    assert (row["p_value"], row["q_value"], row["differs"]) == (0.25, 0.25, False)
    # t: 18 runs (2.110 * 40 / √18 = 19.9 s; 17: 20.6 s), and at least the runs at which the
    # interval covered 95 % at skewness 0 (the benchmark's table)
    needed = max(18, statistics.runs_to_reach(0.0) or math.inf)
    assert row["runs_needed"] == needed
    out = tmp_path / "report"
    document.build_report(replicated, out, ci_half_width=20.0)
    assert sorted(p.name for p in (out / "cases").glob("*.html")) == ["case-000.html"]
    page = (out / "cases" / "case-000.md").read_text()
    assert "(the first replicate)" in page and page.count("| wait |") == 3
    expected = "more than 50" if needed == math.inf else f"{needed:.0f}"
    assert f"wait {expected}" in (out / "report.md").read_text()


def test_report_options_are_checked(two_cases, tmp_path, capsys):
    for option, value in (("--near-radius", "0"), ("--ci-half-width", "nan")):
        code = cli.main(["report", str(two_cases), "--out", str(tmp_path / "r"), option, value])
        assert code == 2 and option in capsys.readouterr().err
        assert not (tmp_path / "r").exists()
