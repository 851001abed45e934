"""A user study end to end: two participants, a practice and two scenarios, played in the
console (its own process, real SUMO) by headless Chromium clicking through the pause pages
and the requests; one participant's console is killed mid-scenario and resumed."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import pandas as pd
import pytest

from dcpp_sumo.report.operator_fit import fit_operator
from tests.test_console_page import Console, browser, scenario_file
from tests.test_report import needs_chromium

pytest.importorskip("starlette")
pytestmark = [pytest.mark.slow, needs_chromium]

STEP = """
const visible = (id) => !document.getElementById(id).classList.contains('hidden');
if (visible('ended')) return 'ended';
if (visible('paused')) {
  const b = document.getElementById('continue');
  if (!b.disabled) b.click();
  return 'paused:' + document.getElementById('paused-title').textContent;
}
if (visible('request')) {
  const b = document.querySelector('#candidates button.approve');
  if (arguments[0] && b && !b.disabled) b.click();
  return 'request';
}
return 'running';
"""


def play(console: Console, driver, stop_at_request: int | None = None) -> list[str]:
    """Click through the pages until the study ends (or, at request number
    ``stop_at_request`` of this sitting run, stop without answering); the states seen."""
    driver.get(console.url)
    seen: list[str] = []
    requests, exited = 0, None
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:
        answer = stop_at_request is None or requests + 1 < stop_at_request
        state = driver.execute_script(STEP, answer)
        if not seen or seen[-1] != state:
            seen.append(state)
            if state == "request":
                requests += 1
                if not answer:
                    return seen
        if state == "ended":
            return seen
        if console.proc.poll() is not None and exited is None:
            exited = time.monotonic()  # the page may still be receiving the end
        if exited is not None and time.monotonic() - exited > 10:
            raise AssertionError(f"the console ended with {console.proc.returncode} at "
                                 f"{seen}: {console.lines} {console.errors}")  # fmt: skip
        time.sleep(0.2)
    raise AssertionError(f"the study did not end: {seen}")


def study_file(tmp: Path) -> Path:
    for name, seed in (("practice", 7), ("a", 11), ("b", 13)):
        scenario_file(tmp, name, end=150.0, seed=seed)
    text = (f'name = "pilot"\noutput = "{tmp / "study"}"\npractice = "practice.toml"\n'
            'scenarios = ["a.toml", "b.toml"]\nseats = ["participant"]\n'
            "speed = 20.0\n")  # fmt: skip
    path = tmp / "study.toml"
    path.write_text(text)
    return path


def orders(folder: Path) -> list[list[str]]:
    return [json.loads((f / "study.json").read_text())["order"] for f in sorted(folder.iterdir())
            if (f / "summary.json").is_file()]  # fmt: skip


def test_a_study_of_two_participants_with_a_resume(tmp_path):
    study = study_file(tmp_path)
    out = tmp_path / "study"
    driver = browser(tmp_path / "profile")
    try:
        first = Console("--study", str(study), "--participant", "P01")
        play(first, driver)
        assert first.wait() == 0, first.errors
        second = Console("--study", str(study), "--participant", "P02")
        # the practice, then the console dies while the first scenario's request is shown
        seen = play(second, driver, stop_at_request=2)
        assert seen.count("request") == 2
        second.kill()
        p02 = out / "P02"
        assert (p02 / "0_practice" / "summary.json").is_file()
        assert not (p02 / "1_b").exists()  # the killed sitting left no folder
        resumed = Console("--study", str(study), "--participant", "P02")
        assert any("sitting 2 of 3 next" in line for line in resumed.lines), resumed.lines
        seen = play(resumed, driver)
        assert next(s for s in seen if s.startswith("paused:")) == "paused:Short break"
        assert resumed.wait() == 0, resumed.errors
    finally:
        driver.quit()
    p01, p02 = out / "P01", out / "P02"
    assert sorted(f.name for f in p01.iterdir()) == ["0_practice", "1_a", "2_b"]
    assert sorted(f.name for f in p02.iterdir()) == ["0_practice", "1_b", "2_a"]
    assert orders(p01) == [["practice", "a", "b"]] * 3  # rows of the Latin square
    assert orders(p02) == [["practice", "b", "a"]] * 3
    for folder in (*p01.iterdir(), *p02.iterdir()):
        rows = (folder / "requests.csv").read_text().splitlines()
        assert re.search(r",human:participant,", rows[1]), folder  # a person answered
    report = fit_operator([out], tmp_path / "operator.toml")
    scenario_runs = [f for f in (*p01.iterdir(), *p02.iterdir()) if f.name != "0_practice"]
    assert sorted(report["runs"]) == sorted(str(f) for f in scenario_runs)
    assert sorted(Path(r).name for r in report["practice_runs_left_out"]) == ["0_practice"] * 2
    decided = sum(
        int((pd.read_csv(f / "requests.csv")["action"] == "approve").sum()) for f in scenario_runs
    )
    assert report["response_time"]["n"] == decided >= 4
