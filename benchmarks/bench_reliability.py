"""Reliability: hostile but realistic probes against the real command line (issue 21).

Each probe runs ``dcpp-sumo`` in a process of its own, in a temporary folder: bad inputs,
damaged run folders and caches, kills, concurrent writers. For each, what the user must see
(exit 2 with one line and no traceback for bad input, or the command's success) and what must
never happen: a user file lost or changed (every file the probe names as the user's is
hashed before and after), exit 1 (an internal error), a traceback, a hang. Prints one JSON
line per category and a total line::

    {"category": "bad_input", "tried": 20, "ok": 20, "lost_data": 0, "exit_1": 0, ...}
    {"total": true, "tried": 60, "ok": 60, "lost_data": 0, "exit_1": 0, "traceback": 0, ...}

and, with ``--verbose``, one line per probe that did not behave. Runs in about 3 minutes on
2 cores (short simulations of ``two_way_single``). ``python benchmarks/bench_reliability.py``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "two_way_single.toml"
PAUSE_ENV = "DCPP_SUMO_PAUSE"  # docs/runs.md: a run stops at a simulated time on a pipe
TIMEOUT = 120.0
"""A probe still running after this many seconds hangs [s]."""


@dataclass
class Probe:
    """One hostile use: ``argv`` (``{w}``: the probe's folder) after ``setup(w)``; ``expect``
    is ``"bad"`` (exit 2, one stderr line naming every one of ``parts``), ``"ok"`` (exit 0) or
    a function of (exit code, stderr, folder) returning the reason it misbehaved (None: ok).
    ``keep``: the user's files (relative to the folder) that must stay as they were."""

    category: str
    item: int
    name: str
    argv: list[str]
    setup: Callable[[Path], None] = lambda w: None
    expect: str | Callable[[int, str, Path], str | None] = "bad"
    parts: tuple[str, ...] = ()
    keep: tuple[str, ...] = ()
    env: dict[str, str] = field(default_factory=dict)
    skip: str = ""


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "dcpp_sumo.cli", *args]


def scenario_text(
    *edits: tuple[str, str], extra: str = "", end: float = 90.0, trips_end: float | None = None
) -> str:
    """two_way_single, absolute paths, ``end`` s long, with ``edits`` and ``extra``."""
    text = SCENARIO.read_text().replace('"../', f'"{ROOT}/')
    edits = (
        ("end = 1200.0\nstep", f"end = {end}\nstep"),
        ("end = 1200 }", f"end = {end if trips_end is None else trips_end} }}"),
        ("depart = 60.0", "depart = 10.0"),
        *edits,
    )
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    return text + extra


def write(name: str, text: str) -> Callable[[Path], None]:
    def setup(w: Path) -> None:
        (w / name).parent.mkdir(parents=True, exist_ok=True)
        (w / name).write_text(text)

    return setup


def both(*setups: Callable[[Path], None]) -> Callable[[Path], None]:
    def setup(w: Path) -> None:
        for s in setups:
            s(w)

    return setup


def digest(folder: Path, names: tuple[str, ...]) -> dict[str, str]:
    """Content hashes of the named files and of every file under the named folders."""
    out = {}
    for name in names:
        path = folder / name
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for p in files:
            if p.is_file():
                out[str(p.relative_to(folder))] = hashlib.sha256(p.read_bytes()).hexdigest()
            else:
                out[str(p.relative_to(folder))] = "missing"
    return out


# --- shared material: one complete run, one small sweep (made once) --------------------------


def make_material(base: Path) -> dict[str, Path]:
    (base / "s.toml").write_text(scenario_text())
    run = base / "run"
    subprocess.run(
        cli("run", str(base / "s.toml"), "--strategy", "baseline", "--out", str(run)),
        check=True,
        capture_output=True,
    )
    (base / "sweep.toml").write_text(
        f'scenario = "{base / "s.toml"}"\nstrategies = '
        '["baseline", "wait"]\n[grid]\n"simulation.seed" = [1]\n'
    )
    sweep = base / "sweep"
    subprocess.run(
        cli("sweep", str(base / "sweep.toml"), "--out", str(sweep)), check=True, capture_output=True
    )
    paired = base / "paired"
    subprocess.run(
        cli(
            "run",
            str(base / "s.toml"),
            "--strategy",
            "baseline",
            "--strategy",
            "wait",
            "--out",
            str(paired),
        ),
        check=True,
        capture_output=True,
    )
    return {"run": run, "sweep": sweep, "paired": paired, "scenario": base / "s.toml"}


def copy_of(source: Path, name: str) -> Callable[[Path], None]:
    return lambda w: shutil.copytree(source, w / name, symlinks=True)


# --- the probes ------------------------------------------------------------------------------

PROCESS = (
    "\n[[obstacle_process]]\nrate_per_h = {rate}\nwhere = {where}\nduration = {{ dist = "
    '"lognormal", median = 240.0, sigma = {sigma} }}\nlength = {length}\n'
)


def process(rate=60.0, where='"single_lane_roads"', sigma=0.5, length=5.0) -> str:
    return PROCESS.format(rate=rate, where=where, sigma=sigma, length=length)


def bad_scenario(item: int, name: str, text: str, *parts: str) -> Probe:
    return Probe(
        "bad_input",
        item,
        name,
        cli("run", "{w}/s.toml", "--out", "{w}/out"),
        write("s.toml", text),
        "bad",
        ("s.toml", *parts),
        ("s.toml",),
    )


def input_probes() -> list[Probe]:
    sigma = ("median = 8.0, sigma = 0.5", "median = 8.0, sigma = 1000")
    link = '[link]\nlatency = { dist = "lognormal", median = 0.1, sigma = 1000 }\n'
    fleet = (ROOT / "scenarios" / "grid_town_fleet.toml").read_text().replace('"../', f'"{ROOT}/')
    day = fleet.replace("end = 900.0\nstep", "end = 86400.0\nstep").replace(
        "rate_per_h = 120.0", "rate_per_h = 10000.0"
    )
    sweep_day = 'scenario = "{w}/day.toml"\nstrategies = ["baseline"]\n'
    sweep_sigma = (
        'scenario = "{w}/s.toml"\nstrategies = ["baseline"]\n[grid]\n"link.latency" = '
        '[{ dist = "lognormal", median = 0.1, sigma = 0.5 }, { dist = "lognormal", '
        "median = 0.1, sigma = 1e6 }]\n"
    )
    return [
        Probe(
            "bad_input",
            7,
            "a day at 10000/h validates",
            cli("sweep", "{w}/sw.toml", "--dry-run"),
            lambda w: (
                write("day.toml", day)(w),
                write("sw.toml", sweep_day.replace("{w}", str(w)))(w),
            ),
            "ok",
            keep=("day.toml", "sw.toml"),
        ),
        bad_scenario(
            7,
            "more obstacles than supported",
            scenario_text(extra=process(rate=1.0), end=1e9, trips_end=90.0),
            "obstacle_process[0].rate_per_h",
        ),
        bad_scenario(8, "response_time sigma 1000", scenario_text(sigma), "sigma"),
        bad_scenario(8, "link.latency sigma 1000", scenario_text(extra=link), "sigma"),
        bad_scenario(
            8, "process duration sigma 1000", scenario_text(extra=process(sigma=1000)), "sigma"
        ),
        Probe(
            "bad_input",
            8,
            "sweep axis sigma 1e6",
            cli("sweep", "{w}/sw.toml", "--dry-run"),
            lambda w: (
                write(
                    "s.toml",
                    scenario_text(extra='[link]\nlatency = { dist = "fixed", value = 0.1 }\n'),
                )(w),
                write("sw.toml", sweep_sigma.replace("{w}", str(w)))(w),
            ),
            "bad",
            ("sigma",),
            ("s.toml", "sw.toml"),
        ),
        bad_scenario(
            9,
            "obstacle id proc0_0",
            scenario_text(('id = "parked_car"', 'id = "proc0_0"'), extra=process()),
            "obstacle[0].id",
        ),
        bad_scenario(10, "process where = []", scenario_text(extra=process(where="[]")), "where"),
        bad_scenario(
            10,
            "process on an internal lane",
            scenario_text(extra=process(where='[":E_0_0"]')),
            "where",
        ),
        bad_scenario(
            10, "process on the sidewalk", scenario_text(extra=process(where='["E0_0"]')), "where"
        ),
        bad_scenario(10, "process length 1e9", scenario_text(extra=process(length=1e9)), "length"),
        bad_scenario(
            11,
            "step_length 0.0001",
            scenario_text(("step_length = 0.1", "step_length = 0.0001")),
            "step_length",
        ),
        bad_scenario(
            11,
            "end 0.0001",
            scenario_text(("depart = 10.0", "depart = 0.0"), end=0.0001),
            "simulation",
        ),
        bad_scenario(
            11,
            "step_length > end",
            scenario_text(("step_length = 0.1", "step_length = 500.0")),
            "step_length",
        ),
        bad_scenario(
            11,
            "random_trips.period 1e-9",
            scenario_text(("period = 4.0", "period = 1e-9")),
            "period",
        ),
    ]


def exit_3_with_reason(code: int, err: str, w: Path) -> str | None:
    if code not in (2, 3):
        return f"exit {code}"
    if "At line/column" in err or len(err.strip().splitlines()) != 1:
        return f"error line is not the reason: {err.strip()[-160:]!r}"
    return None


def no_temporary_names(code: int, err: str, w: Path) -> str | None:
    if code != 0:
        return f"exit {code}"
    for p in (w / "paired").rglob("*.xml"):
        if ".tmp" in p.read_text(errors="replace")[:65536]:
            return f"{p.relative_to(w)} names a temporary folder"
    return None


def folder_probes(m: dict[str, Path]) -> list[Probe]:
    s = str(m["scenario"])
    long_name = "x" * 250
    broken = write("broken.rou.xml", "<routes><vehicle></routes>\n")
    bad_routes = scenario_text(extra="")  # route_files added below
    bad_routes = bad_routes.replace(
        "[demand]\n", '[demand]\nroute_files = ["{w}/broken.rou.xml"]\n'
    )

    def failing(w: Path) -> None:
        broken(w)
        (w / "f.toml").write_text(bad_routes.replace("{w}", str(w)))

    def both_complete(code: int, err: str, w: Path) -> str | None:
        lost = [n for n in ("exp", "exp.v2") if not (w / n / "summary.json").is_file()]
        return f"incomplete: {lost}" if lost else None

    def lock_target_absent(code: int, err: str, w: Path) -> str | None:
        return "the lock's symlink target was created" if (w / "planted").exists() else None

    def restored(code: int, err: str, w: Path) -> str | None:
        if not (w / "exp" / "summary.json").is_file():
            return "no complete run at exp"
        return ".exp.old left, never restored" if (w / ".exp.old").exists() else None

    def crash_between_renames(w: Path) -> None:
        shutil.copytree(m["run"], w / ".exp.old")

    probes = [
        Probe(
            "concurrent",
            1,
            "run exp beside run exp.v2",
            ["concurrent", s],
            lambda w: None,
            both_complete,
        ),
        Probe(
            "force",
            2,
            "failed single run --force over a complete paired folder",
            cli("run", "{w}/f.toml", "--strategy", "baseline", "--out", "{w}/paired", "--force"),
            both(failing, copy_of(m["paired"], "paired")),
            exit_3_with_reason,
            keep=("paired",),
        ),
        Probe(
            "force",
            3,
            "report S --out S --force",
            cli("report", "{w}/sweep", "--out", "{w}/sweep", "--force"),
            copy_of(m["sweep"], "sweep"),
            "bad",
            keep=("sweep",),
        ),
        Probe(
            "force",
            3,
            "report runs/K --out runs --force",
            cli(
                "report",
                "{w}/sweep/runs/" + next(p.name for p in (m["sweep"] / "runs").iterdir()),
                "--out",
                "{w}/sweep/runs",
                "--force",
            ),
            copy_of(m["sweep"], "sweep"),
            "bad",
            keep=("sweep",),
        ),
        Probe(
            "force",
            3,
            "run --out <a sweep folder> --force",
            cli("run", s, "--strategy", "baseline", "--out", "{w}/sweep", "--force"),
            copy_of(m["sweep"], "sweep"),
            "bad",
            keep=("sweep",),
        ),
        Probe(
            "force",
            3,
            "run --out <a folder of user files> --force",
            cli("run", s, "--strategy", "baseline", "--out", "{w}/mine", "--force"),
            write("mine/thesis.tex", "years of work"),
            "bad",
            keep=("mine",),
        ),
        Probe(
            "kill",
            4,
            "crash between the renames of the swap",
            cli("run", s, "--strategy", "baseline", "--out", "{w}/exp"),
            crash_between_renames,
            restored,
        ),
        Probe("kill", 4, "SIGKILL during a run, then run again", ["kill", s], lambda w: None, "ok"),
        Probe(
            "output",
            5,
            "dangling symlink as --out",
            cli("run", s, "--strategy", "baseline", "--out", "{w}/out"),
            lambda w: (w / "out").symlink_to(w / "nowhere" / "x"),
            "bad",
        ),
        Probe(
            "output",
            12,
            "--out name of 250 characters",
            cli("run", s, "--strategy", "baseline", "--out", "{w}/" + long_name),
            expect="bad",
        ),
        Probe(
            "output",
            12,
            "--out path over 4096 characters",
            cli("run", s, "--strategy", "baseline", "--out", "{w}/" + "/".join(["d" * 200] * 21)),
            expect="bad",
        ),
        Probe(
            "output",
            12,
            "report --out name of 250 characters",
            cli("report", "{w}/sweep", "--out", "{w}/" + long_name),
            copy_of(m["sweep"], "sweep"),
            "bad",
            keep=("sweep",),
        ),
        Probe(
            "output",
            12,
            "sweep --out in a read-only folder",
            cli("sweep", "{w}/sw.toml", "--out", "{w}/ro/out"),
            lambda w: (
                write("sw.toml", f'scenario = "{s}"\nstrategies = ["baseline"]\n')(w),
                (w / "ro").mkdir(),
                (w / "ro").chmod(0o555),
            ),
            "bad",
            skip="root writes into read-only folders" if os.geteuid() == 0 else "",
        ),
        Probe(
            "output",
            15,
            "planted symlink as the lock",
            cli("run", s, "--strategy", "baseline", "--out", "{w}/exp"),
            lambda w: (w / ".exp.lock").symlink_to(w / "planted"),
            lock_target_absent,
        ),
        Probe(
            "output",
            16,
            "a failed run's error line is its reason",
            cli("run", "{w}/f.toml", "--strategy", "baseline", "--out", "{w}/out"),
            failing,
            exit_3_with_reason,
        ),
        Probe(
            "output",
            17,
            "paired run: no temporary folder named in SUMO's files",
            cli(
                "run",
                s,
                "--strategy",
                "baseline",
                "--strategy",
                "wait",
                "--out",
                "{w}/paired",
                "--workers",
                "2",
            ),
            expect=no_temporary_names,
            env={"DCPP_SUMO_CACHE": "{w}/cache"},
        ),
    ]
    return probes


def cache_probes(m: dict[str, Path]) -> list[Probe]:
    s = str(m["scenario"])
    argv = cli("run", s, "--strategy", "baseline", "--out", "{w}/again")

    def filled(damage: Callable[[Path], None]) -> Callable[[Path], None]:
        def setup(w: Path) -> None:
            cache = w / "cache"
            subprocess.run(
                cli("run", s, "--strategy", "baseline", "--out", str(w / "first")),
                env={**os.environ, "DCPP_SUMO_CACHE": str(cache)},
                check=True,
                capture_output=True,
            )
            for path in sorted(p for p in cache.rglob("*") if p.is_file()):
                damage(path)

        return setup

    def same_figures(code: int, err: str, w: Path) -> str | None:
        if code != 0:
            return f"exit {code}"
        a, b = (
            json.loads((w / n / "summary.json").read_text())["traffic"] for n in ("first", "again")
        )
        return None if a == b else f"other figures from a damaged cache: {a} vs {b}"

    env = {"DCPP_SUMO_CACHE": "{w}/cache"}
    return [
        Probe(
            "cache",
            6,
            "truncated cache entries",
            argv,
            filled(lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2])),
            same_figures,
            env=env,
        ),
        Probe(
            "cache",
            6,
            "emptied cache entries",
            argv,
            filled(lambda p: p.write_bytes(b"")),
            same_figures,
            env=env,
        ),
        Probe(
            "cache",
            6,
            "cache folder writable by others",
            argv,
            filled(lambda p: p.parent.chmod(0o777)),
            same_figures,
            env=env,
        ),
        Probe(
            "cache",
            6,
            "read-only cache folder",
            argv,
            filled(lambda p: p.parent.chmod(0o555)),
            same_figures,
            env=env,
            skip="root writes into read-only folders" if os.geteuid() == 0 else "",
        ),
    ]


def report_probes(m: dict[str, Path]) -> list[Probe]:
    sweep = m["sweep"]
    table = pd.read_parquet(sweep / "runs.parquet")
    rid = str(table.loc[table["strategy"] == "wait", "run_id"].iloc[0])

    def summary(value: str, key: str = "traffic.time_loss_s") -> Callable[[Path], None]:
        def setup(w: Path) -> None:
            shutil.copytree(sweep, w / "sweep")
            path = w / "sweep" / "runs" / rid / "summary.json"
            data = json.loads(path.read_text())
            section, name = key.split(".")
            data[section][name] = "@@"
            path.write_text(json.dumps(data).replace('"@@"', value))

        return setup

    def axis(name: str, value=None) -> Callable[[Path], None]:
        def setup(w: Path) -> None:
            shutil.copytree(sweep, w / "sweep")
            t = pd.read_parquet(w / "sweep" / "runs.parquet")
            info = json.loads((w / "sweep" / "sweep.json").read_text())
            if value is None:
                t = t.rename(columns={"simulation.seed": name})
                info["axes"] = {name: info["axes"]["simulation.seed"]}
            else:
                t[name] = value
                info["axes"][name] = [value]
            t.to_parquet(w / "sweep" / "runs.parquet")
            (w / "sweep" / "sweep.json").write_text(json.dumps(info))

        return setup

    def huge(w: Path) -> None:
        shutil.copytree(sweep, w / "sweep")
        os.truncate(w / "sweep" / "runs" / rid / "summary.json", 2 * 1024**3)

    def skipped(code: int, err: str, w: Path) -> str | None:
        lines = err.strip().splitlines()
        if code != 0 or len(lines) != 1 or rid not in lines[0]:
            return f"exit {code}, expected 0 and one warning: {err.strip()[-200:]!r}"
        return None

    def escaped(code: int, err: str, w: Path) -> str | None:
        if code != 0:
            return f"exit {code}"
        for page in (w / "rep").rglob("*.md"):
            if "<" in page.read_text().replace("\\<", ""):
                return f"raw markup in {page.relative_to(w)}"
        return None

    argv = cli("report", "{w}/sweep", "--out", "{w}/rep")
    probes = [
        Probe("report", 13, f"summary {name}", argv, setup, skipped, keep=("sweep",))
        for name, setup in (
            ("text as a figure", summary('"abc"')),
            ("text as an ego figure", summary('"abc"', "ego.blocked_s")),
            ("NaN", summary("NaN")),
            ("Infinity", summary("Infinity")),
            ("1e400", summary("1e400")),
            ("nested 100000 deep", summary("[" * 100_000 + "]" * 100_000)),
            ("of 2 GiB", huge),
        )
    ]
    probes += [
        Probe("report", 13, f"axis name {label}", argv, axis(name), "bad", ("axes",), ("sweep",))
        for label, name in (("with /", "a/b"), ("with NUL", "a\x00b"), ("of 300 chars", "x" * 300))
    ]
    probes.append(
        Probe(
            "report",
            14,
            "<script> in a swept value",
            argv,
            axis("odd.profile", "/p/<script>alert(1)</script>.toml"),
            escaped,
            keep=("sweep",),
        )
    )
    return probes


# --- running ---------------------------------------------------------------------------------


def special(kind: str, s: str, w: Path, env: dict) -> tuple[int, str]:
    """The probes of several processes: two runs at once, a run killed then run again."""
    if kind == "concurrent":
        procs = [
            subprocess.Popen(
                cli("run", s, "--strategy", "baseline", "--out", str(w / n)),
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
                env=env,
            )
            for n in ("exp", "exp.v2")
        ]
        errs = [p.communicate(timeout=TIMEOUT)[1] for p in procs]
        return max(p.returncode for p in procs), "".join(errs)
    (w / "long.toml").write_text(scenario_text(end=1200.0))
    gate = w / "gate"  # the run stops at simulated 30 s on this pipe (DCPP_SUMO_PAUSE)
    os.mkfifo(gate)
    p = subprocess.Popen(
        cli("run", str(w / "long.toml"), "--strategy", "baseline", "--out", str(w / "exp")),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**env, PAUSE_ENV: f"30:{gate}"},
        start_new_session=True,
    )
    held = os.open(gate, os.O_WRONLY)  # returns once the run waits at the gate: mid-run
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    os.close(held)
    again = subprocess.run(
        cli("run", s, "--strategy", "baseline", "--out", str(w / "exp")),
        capture_output=True,
        text=True,
        env=env,
        timeout=TIMEOUT,
    )
    if not (w / "exp" / "summary.json").is_file():
        return 9, "no complete run after the kill and a second run"
    return again.returncode, again.stderr


def judge(probe: Probe, code: int, err: str, w: Path) -> str | None:
    if probe.expect == "bad":
        lines = err.strip().splitlines()
        if code != 2 or len(lines) != 1:
            return f"exit {code}, expected 2 with one line: {err.strip()[-200:]!r}"
        missing = [p for p in probe.parts if p not in lines[0]]
        return f"line lacks {missing}: {lines[0][-200:]!r}" if missing else None
    if probe.expect == "ok":
        return None if code == 0 else f"exit {code}: {err.strip()[-200:]!r}"
    return probe.expect(code, err, w)


def run_probe(probe: Probe, base: Path) -> dict:
    w = Path(tempfile.mkdtemp(prefix="probe-", dir=base))
    env = {**os.environ, **{k: v.replace("{w}", str(w)) for k, v in probe.env.items()}}
    out = {"category": probe.category, "item": probe.item, "probe": probe.name}
    if probe.skip:
        return {**out, "skipped": probe.skip}
    probe.setup(w)
    before = digest(w, probe.keep)
    start = time.perf_counter()
    try:
        if probe.argv[0] in ("concurrent", "kill"):
            code, err = special(probe.argv[0], probe.argv[1], w, env)
        else:
            argv = [a.replace("{w}", str(w)) for a in probe.argv]
            done = subprocess.run(argv, capture_output=True, text=True, timeout=TIMEOUT, env=env)
            code, err = done.returncode, done.stderr
    except subprocess.TimeoutExpired:
        code, err = -1, "hung"
    out["seconds"] = round(time.perf_counter() - start, 1)
    out["exit"] = code
    out["lost_data"] = digest(w, probe.keep) != before
    out["traceback"] = "Traceback" in err
    out["problem"] = judge(probe, code, err, w) if code != -1 else "hung"
    for p in w.rglob("*"):  # a read-only folder of a probe must not stop the clean-up
        if p.is_dir() and not p.is_symlink():
            p.chmod(0o755)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--verbose", action="store_true", help="a line per failing probe")
    args = parser.parse_args()
    base = Path(tempfile.mkdtemp(prefix="bench_reliability-"))
    try:
        material = make_material(base)
        probes = [
            *input_probes(),
            *folder_probes(material),
            *cache_probes(material),
            *report_probes(material),
        ]
        results = [run_probe(p, base) for p in probes]
    finally:
        shutil.rmtree(base, ignore_errors=True)
    totals: dict[str, Counter] = {}
    for r in results:
        c = totals.setdefault(r["category"], Counter())
        if "skipped" in r:
            c["skipped"] += 1
            if args.verbose:
                print(json.dumps(r))
            continue
        c["tried"] += 1
        c["ok"] += r["problem"] is None and not r["lost_data"] and r["exit"] != 1
        c["lost_data"] += r["lost_data"]
        c["exit_1"] += r["exit"] == 1
        c["traceback"] += r["traceback"]
        c["hung"] += r["exit"] == -1
        c["misbehaved"] += r["problem"] is not None
        if args.verbose and (r["problem"] or r["lost_data"]):
            print(json.dumps({"failed": True, **r}))
    keys = ("tried", "ok", "lost_data", "exit_1", "traceback", "hung", "misbehaved", "skipped")
    for name, c in totals.items():
        print(json.dumps({"category": name, **{k: c[k] for k in keys}}))
    total = sum(totals.values(), Counter())
    failing = sorted({r["item"] for r in results if r.get("problem") or r.get("lost_data")})
    print(json.dumps({"total": True, **{k: total[k] for k in keys}, "items_failing": failing}))


if __name__ == "__main__":
    main()
