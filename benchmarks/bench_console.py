"""The operator console's cost, as JSON lines: wall time per simulation step with and without
a connected page, updates per second the page receives with the vehicles in its view, and
the bytes per update.

The city is the largest real net in ``../shared/networks`` (TAVF Hamburg, ~1,300 lanes) with
its own demand (``run_simulation.sumocfg``'s route files: ~3,500 vehicles over 1,200 s), the
scenario ``scenarios/hamburg_tavf.toml`` otherwise (its ego and parked van), strategy ``wait``
(no planning: what is measured is the console, not the planner), cut at ``--end`` s. Without
a page: the run in this process (``run_strategy``). With a page: ``console`` with headless
Chromium connected, zoomed out to the whole city (every vehicle in view), fast-forward (no
request is pending, so nothing holds the pace): the page gets a frame at most 20 times a
second of wall-clock time, whatever the step rate.

    python benchmarks/bench_console.py [--end 500] [--keep DIR]

Goal (issue 23): the page costs at most 20 % more per step and gets at least 10 updates/s
with 500 vehicles in view.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dcpp_sumo.console.live import Options  # noqa: E402
from dcpp_sumo.console.runner import ConsoleHost, Serving, for_people, seats_of  # noqa: E402
from dcpp_sumo.run.runner import run_strategy  # noqa: E402
from dcpp_sumo.study.scenario import load_scenario  # noqa: E402

TAVF = ROOT.parent / "shared" / "networks" / "TAVF-Hamburg"
DEMAND = ("bus_route.rou.xml", "vType.xml", "PKW_automatic.rou.xml.gz", "LKW_automatic.rou.xml")
GOAL_RATIO, GOAL_UPDATES, GOAL_VIEW = 1.2, 10.0, 500


def scenario_file(folder: Path, end: float) -> Path:
    """hamburg_tavf.toml with the city's own demand instead of random trips, cut at ``end``."""
    lines = (ROOT / "scenarios" / "hamburg_tavf.toml").read_text().splitlines()
    out = []
    for line in lines:
        if line.startswith("random_trips"):
            files = ", ".join(f'"{TAVF / name}"' for name in DEMAND)
            line = f"route_files = [{files}]"
        line = line.replace('"../../shared/', f'"{ROOT.parent}/shared/')
        line = line.replace('"../odd_profiles/', f'"{ROOT}/odd_profiles/')
        if line.startswith("prepare = "):  # the buses stop at the city's bus stops
            out.append(f'additional = ["{TAVF / "busStops.add.xml"}"]')
        if line.startswith("end = "):
            line = f"end = {end}"
        if line.startswith("strategies"):
            line = 'strategies = ["wait"]'
        out.append(line)
    path = folder / "hamburg_own_demand.toml"
    path.write_text("\n".join(out) + "\n")
    return path


PAGE = """
const n = st.curr ? st.curr.size : 0;
const w = canvas.clientWidth, h = canvas.clientHeight;
let inView = 0;
if (st.curr) for (const [, p] of st.curr) {
  const [x, y] = p; const sx = (x - st.view.cx) * st.view.s + w / 2;
  const sy = h / 2 - (y - st.view.cy) * st.view.s;
  if (sx >= 0 && sx <= w && sy >= 0 && sy <= h) inView += 1;
}
return [window.benchFrames || 0, window.benchBytes || 0, n, inView, st.t];
"""
COUNT = """
window.benchFrames = 0; window.benchBytes = 0;
st.ws.addEventListener('message', (e) => {
  if (!e.data.startsWith('{"type":"frame"')) return;
  window.benchFrames += 1; window.benchBytes += e.data.length;
});
st.follow = false; fitBounds(st.bounds);
"""


def watch_page(url: str, samples: list, stop: threading.Event, profile: Path) -> None:
    """Headless Chromium on the page, zoomed out to the city; samples every second."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    flags = ("--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update",
             "--disable-sync", "--window-size=1500,950")  # fmt: skip
    for arg in (*flags, f"--user-data-dir={profile}"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)
    try:
        driver.get(url)
        while not driver.execute_script("return !!(st.ws && st.ws.readyState === 1 && st.bounds)"):
            time.sleep(0.05)
        driver.execute_script(COUNT)
        while not stop.is_set():
            samples.append((time.monotonic(), *driver.execute_script(PAGE)))
            time.sleep(1.0)
    finally:
        driver.quit()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--end", type=float, default=500.0, help="simulated seconds")
    parser.add_argument("--keep", type=Path, help="keep the runs here")
    parser.add_argument("--no-warm", action="store_true", help="no warm-up run (warm caches)")
    args = parser.parse_args()
    if not TAVF.is_dir():
        print(json.dumps({"skipped": f"{TAVF} not found"}))
        return
    work = Path(tempfile.mkdtemp(prefix="bench_console_"))
    scenario = for_people(load_scenario(scenario_file(work, args.end)), ["bench"])
    steps = args.end / scenario.simulation.step_length
    summaries = {}
    if not args.no_warm:  # the caches: prepared net, segment map
        summaries["warm"] = run_strategy(scenario, "wait", work / "warm")
    summaries["bare"] = run_strategy(scenario, "wait", work / "bare")
    samples: list = []
    stop = threading.Event()
    host = ConsoleHost(seats_of(scenario), Serving(), say=lambda line: None)
    page = threading.Thread(target=watch_page, args=(host.url, samples, stop, work / "profile"),
                            daemon=True)  # fmt: skip
    page.start()
    while not host.hub.connected_once:  # the browser's start is not the run's
        time.sleep(0.1)
    summaries["paged"], _ = host.sitting(scenario, work / "paged", "wait", Options(linger_s=60.0))
    stop.set()
    page.join(30)
    host.close()
    per_step = {k: s["timing"]["simulation_wall_s"] / steps * 1000.0
                for k, s in summaries.items()}  # fmt: skip
    busy = [s for s in samples if s[5] > 0]  # (wall, frames, bytes, vehicles, in view, t)
    (t0, f0, b0, *_), (t1, f1, b1, *_) = busy[0], busy[-1]
    updates = (f1 - f0) / (t1 - t0) if t1 > t0 else 0.0
    crowded = [s for s in busy if s[4] >= GOAL_VIEW]
    rate = None  # frames per second over the samples with >= 500 vehicles in view
    if len(crowded) >= 2 and crowded[-1][0] > crowded[0][0]:
        rate = (crowded[-1][1] - crowded[0][1]) / (crowded[-1][0] - crowded[0][0])
    rows = [
        {"case": "without_page", "ms_per_step": round(per_step["bare"], 3),
         "steps": int(steps)},
        {"case": "with_page", "ms_per_step": round(per_step["paged"], 3),
         "updates_per_s": round(updates, 2), "bytes_per_update": round((b1 - b0) / max(f1 - f0, 1)),
         "max_vehicles_in_view": max(s[4] for s in busy),
         "updates_per_s_with_500_in_view": None if rate is None else round(rate, 2),
         "seconds_with_500_in_view": len(crowded)},
    ]  # fmt: skip
    ratio = per_step["paged"] / per_step["bare"]
    rows.append({"case": "goal", "page_cost_ratio": round(ratio, 3), "goal_ratio": GOAL_RATIO,
                 "ok_ratio": ratio <= GOAL_RATIO, "goal_updates_per_s": GOAL_UPDATES,
                 "ok_updates": rate is not None and rate >= GOAL_UPDATES})  # fmt: skip
    for row in rows:
        print(json.dumps(row), flush=True)
    if args.keep:
        shutil.copytree(work, args.keep, dirs_exist_ok=True)
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
