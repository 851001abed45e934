"""The operator console end to end: ``dcpp-sumo console`` in its own process (real SUMO), the
page in headless Chromium driven by Selenium, a person's clicks checked against the run
folder it writes (candidates JSON, requests.csv, the trajectory against the sidewalk's shape
from sumolib)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pandas as pd
import pytest

from tests.conftest import ROOT
from tests.test_report import CHROMEDRIVER, CHROMIUM, needs_chromium

pytest.importorskip("starlette")
pytestmark = [pytest.mark.slow, needs_chromium]

BROWSER_FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--window-size=1500,950")  # fmt: skip


def browser(profile: Path):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in (*BROWSER_FLAGS, f"--user-data-dir={profile}"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


def scenario_file(tmp: Path, name: str, end: float, base: str = "two_way_single",
                  seed: int | None = None) -> Path:  # fmt: skip
    """A bundled scenario, shorter (``end`` [s]), its paths made absolute."""
    text = (ROOT / "scenarios" / f"{base}.toml").read_text()
    text = text.replace('"../', f'"{ROOT}/')
    text = re.sub(r"(?m)^end = [0-9.]+", f"end = {end}", text)
    text = re.sub(r'(?m)^name = "[^"]*"', f'name = "{name}"', text)
    if seed is not None:
        text = re.sub(r"(?m)^seed = \d+", f"seed = {seed}", text)
    path = tmp / f"{name}.toml"
    path.write_text(text)
    return path


class Console:
    """``dcpp-sumo console ARGS`` in a process of its own; :attr:`url` once it serves."""

    def __init__(self, *args: str) -> None:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "dcpp_sumo.cli", "console", *args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT,
        )  # fmt: skip
        self.lines: list[str] = []
        self.errors: list[str] = []
        self._url = threading.Event()
        threading.Thread(
            target=self._read, args=(self.proc.stdout, self.lines), daemon=True
        ).start()
        threading.Thread(
            target=self._read, args=(self.proc.stderr, self.errors), daemon=True
        ).start()
        if not self._url.wait(120):
            self.proc.kill()
            raise AssertionError(f"no URL: {self.lines} {self.errors}")
        self.url = next(ln.split("open ", 1)[1] for ln in self.lines if "console: open " in ln)

    def _read(self, stream, into: list[str]) -> None:
        for line in stream:
            into.append(line.rstrip("\n"))
            if "console: open " in line:
                self._url.set()

    def wait(self, timeout: float = 240) -> int:
        return self.proc.wait(timeout)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(30)


def wait_for(driver, script: str, timeout: float = 120.0, poll: float = 0.05):
    """Poll ``script`` in the page until it returns something truthy."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = driver.execute_script(script)
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out waiting for: {script}")


ROWS = """
const box = document.getElementById('request');
if (box.classList.contains('hidden')) return null;
return {request: document.getElementById('request-id').textContent,
        rows: Array.from(document.querySelectorAll('#candidates tbody tr')).map(r => ({
          rank: +r.dataset.rank, recommended: r.classList.contains('recommended'),
          cost: r.querySelector('.cost').textContent,
          length: r.querySelector('.length').textContent,
          mods: Array.from(r.querySelectorAll('.mod')).map(m => m.textContent)}))};
"""


def expected_rows(candidates_json: Path) -> list[dict]:
    """The rows the page should list, from the run folder's candidates JSON."""
    from dcpp_sumo.terminal import modification_label

    data = json.loads(candidates_json.read_text())
    return [{"rank": c["rank"], "recommended": c["recommended"], "cost": f"{c['cost']:.1f}",
             "length": f"{c['length_m']:.1f} m",
             "mods": [modification_label(m) for m in c["odd_modifications"]] or ["nominal ODD"]}
            for c in data["candidates"]]  # fmt: skip


def status_of(url: str) -> int:
    try:
        with urllib.request.urlopen(url) as r:
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code


TOAST = """const t = document.getElementById('toast');
return !t.classList.contains('hidden') && t.textContent;"""


def test_a_person_chooses_the_sidewalk_on_two_way_single(tmp_path):
    scenario = scenario_file(tmp_path, "tws_short", end=220.0)
    out = tmp_path / "run"
    console = Console(str(scenario), "--out", str(out), "--speed", "5", "--seat", "alice")
    driver = browser(tmp_path / "profile")
    try:
        base = console.url.split("?")[0]
        assert status_of(base) == 403  # no token
        assert status_of(base + "static/console.js") == 403
        driver.get(console.url)
        seen = wait_for(driver, ROWS)
        first_seen = time.monotonic()
        driver.refresh()  # a reload mid-request shows the same request
        again = wait_for(driver, ROWS)
        assert again == seen
        driver.execute_script("st.ws.send('{not json')")  # a malformed message: refused
        toast = wait_for(driver, TOAST)
        assert "refused" in toast and "not JSON" in toast
        delay = 2.0
        time.sleep(max(0.0, first_seen + delay - time.monotonic()))
        driver.find_element("css selector", "#candidates button[data-rank='2']").click()
        clicked = time.monotonic() - first_seen
        wait_for(driver, "return !document.getElementById('ended').classList.contains('hidden')",
                 timeout=200)  # fmt: skip
        severe = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert not severe, severe
    finally:
        driver.quit()
        code = console.wait()
    assert code == 0, console.errors
    assert (out / "summary.json").is_file()
    # the page listed exactly the candidates of the request
    assert seen["request"] == "#1"
    assert seen["rows"] == expected_rows(out / "candidates" / "round-1.json")
    requests = pd.read_csv(out / "requests.csv")
    first = requests.iloc[0]
    assert first["operator"] == "human:alice" and first["chosen_rank"] == 2
    assert first["action"] == "approve" and first["recommended_rank"] == 1
    assert abs(first["decision_wall_s"] - clicked) <= 0.3  # the test's own delay
    # the ego drove the sidewalk (its centre inside the lane's outline, from sumolib)
    import sumolib
    from shapely.geometry import LineString, Point

    net = sumolib.net.readNet(str(ROOT / "networks" / "two_way_single" / "net.net.xml"))
    lane = net.getLane("E0_0")
    assert "pedestrian" in lane.getPermissions()
    sidewalk = LineString(lane.getShape()).buffer(lane.getWidth() / 2, cap_style="flat")
    track = pd.read_parquet(out / "ego.parquet")
    on = [t for t, x, y in zip(track.time, track.x, track.y, strict=True)
          if sidewalk.contains(Point(x, y))]  # fmt: skip
    events = (out / "events.csv").read_text()
    assert len(on) >= 10 and min(on) > first["decided"], events
    # an ordinary run folder: the report reads it
    done = subprocess.run([sys.executable, "-m", "dcpp_sumo.cli", "report", str(out), "--out",
                           str(tmp_path / "report"), "--format", "md"],
                          capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert done.returncode == 0, done.stderr


SEEN = """
const id = document.getElementById('request-id').textContent;
return document.getElementById('request').classList.contains('hidden') ? null : +id.slice(1);
"""


APPROVE_FIRST = """
const id = +document.getElementById('request-id').textContent.slice(1);
const button = document.querySelector('#candidates button.approve');
if (id !== arguments[0] || !button || button.disabled) return false;
button.click();
return true;
"""


def test_two_seats_serve_a_fleet_and_no_request_is_decided_twice(tmp_path):
    scenario = scenario_file(tmp_path, "fleet_short", end=330.0, base="grid_town_fleet")
    text = scenario.read_text().replace("count = 2", 'seats = ["ana", "ben"]')
    text = text.replace('policy = "recommended"', 'policy = "human"')
    scenario.write_text(text)
    out = tmp_path / "fleet"
    console = Console(str(scenario), "--out", str(out), "--speed", "20")
    driver = browser(tmp_path / "profile")
    shown: dict[str, set[int]] = {"ana": set(), "ben": set()}
    try:
        driver.get(console.url + "&seat=ana")
        windows = {"ana": driver.current_window_handle}
        driver.switch_to.new_window("window")
        driver.set_window_size(1500, 950)
        driver.get(console.url + "&seat=ben")
        windows["ben"] = driver.current_window_handle
        ended = False
        while not ended:
            for seat, handle in windows.items():
                driver.switch_to.window(handle)
                request = driver.execute_script(SEEN)
                if request and request not in shown[seat]:
                    shown[seat].add(request)
                    driver.execute_script(APPROVE_FIRST, request)
                ended = ended or driver.execute_script(
                    "return !document.getElementById('ended').classList.contains('hidden')"
                )
            time.sleep(0.25)
            assert console.proc.poll() is None or ended or console.proc.returncode == 0
    finally:
        driver.quit()
        code = console.wait()
    assert code == 0, console.errors
    requests = pd.read_csv(out / "requests.csv")
    answered = requests[requests["action"] == "approve"]  # (not those withdrawn meanwhile)
    assert set(answered["operator"]) == {"human:ana", "human:ben"}  # both seats served, only
    assert (requests["operator"].dropna().astype(str).str.startswith("human:")).all()  # people
    assert answered["request"].is_unique
    assert not shown["ana"] & shown["ben"]  # no request on both screens
    by_seat = {s: set(answered[answered["operator"] == f"human:{s}"]["request"]) for s in shown}
    for seat in shown:
        assert by_seat[seat] <= shown[seat]


def test_ctrl_c_ends_the_run_with_a_complete_folder(tmp_path):
    scenario = scenario_file(tmp_path, "tws_stop", end=600.0)
    out = tmp_path / "run"
    console = Console(str(scenario), "--out", str(out))
    driver = browser(tmp_path / "profile")
    try:
        driver.get(console.url)
        wait_for(driver, "return parseFloat(document.getElementById('clock').textContent) > 20")
        console.proc.send_signal(signal.SIGINT)
        code = console.wait(120)
    finally:
        driver.quit()
        console.kill()
    assert code == 0, console.errors
    summary = json.loads((out / "summary.json").read_text())
    assert 20 < summary["timing"]["simulated_s"] < 600
    assert (out / "tripinfo.xml").is_file() and (out / "ego.parquet").is_file()


def test_closing_the_last_page_ends_the_run_with_a_complete_folder(tmp_path):
    scenario = scenario_file(tmp_path, "tws_leave", end=600.0)
    out = tmp_path / "run"
    console = Console(str(scenario), "--out", str(out))
    driver = browser(tmp_path / "profile")
    try:
        driver.get(console.url)
        wait_for(driver, "return parseFloat(document.getElementById('clock').textContent) > 20")
    finally:
        driver.quit()
    try:
        code = console.wait(120)
    finally:
        console.kill()
    assert code == 0, console.errors
    assert any("the last page closed" in line for line in console.lines), console.lines
    summary = json.loads((out / "summary.json").read_text())
    assert summary["timing"]["simulated_s"] < 600
