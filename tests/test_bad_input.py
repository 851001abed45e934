"""Bad and hostile input through the command line (issue 13): exit 2, one line on stderr
naming the file, the key and the reason, nothing written, nothing the user had changed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dcpp_sumo import cli
from dcpp_sumo.cli import main
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import paired as paired_runs
from dcpp_sumo.run import process

REPO = Path(__file__).resolve().parents[1]
SMALL = REPO / "scenarios" / "two_way_single.toml"
TINY = REPO / "tests" / "data" / "tiny.net.xml"
TINY_ADD = REPO / "tests" / "data" / "tiny.add.xml"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


# --- item 2: --force never replaces a complete run with a failed one ------------------------


def fake_simulation(status: str):
    def simulate(scenario, strategy, folder, command=(), watch=None):
        folder.mkdir(parents=True, exist_ok=True)
        summary = {"schema": 1, "status": status, "strategy": strategy, "error": "boom"}
        runs.write_summary(folder, summary)
        return summary

    return simulate


def test_force_keeps_a_complete_run_and_writes_the_failed_one_beside(capsys, tmp_path, monkeypatch):
    out = tmp_path / "run"
    monkeypatch.setattr(process, "simulate_in_process", fake_simulation("ok"))
    assert run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out)[0] == 0
    monkeypatch.setattr(process, "simulate_in_process", fake_simulation("failed"))
    code, _, err = run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out, "--force")
    assert code == 3
    line = one_line(err)
    assert str(out) in line and "kept" in line and f"{out.name}.failed" in line
    assert runs.read_summary(out)["status"] == "ok"
    assert runs.read_summary(tmp_path / "run.failed")["status"] == "failed"


def test_force_replaces_a_failed_run_with_a_failed_one(capsys, tmp_path, monkeypatch):
    out = tmp_path / "run"
    monkeypatch.setattr(process, "simulate_in_process", fake_simulation("failed"))
    assert run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out)[0] == 3
    code, _, err = run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out, "--force")
    assert code == 3 and "kept" not in one_line(err)
    assert not (tmp_path / "run.failed").exists()


def test_force_keeps_complete_paired_runs(capsys, tmp_path, monkeypatch):
    out = tmp_path / "paired"
    argv = ["run", SMALL, "--strategy", "baseline", "--strategy", "wait", "--out", out]
    monkeypatch.setattr(paired_runs, "paired_differences", lambda folder, strategies: {
        "baseline": None,
        "strategies": {s: {"status": runs.read_summary(folder / s)["status"]}
                       for s in strategies},
    })  # fmt: skip
    monkeypatch.setattr(process, "simulate_in_process", fake_simulation("ok"))
    assert run(capsys, *argv)[0] == 0
    monkeypatch.setattr(process, "simulate_in_process", fake_simulation("failed"))
    code, _, err = run(capsys, *argv, "--force")
    assert code == 3 and "kept" in one_line(err)
    paired = json.loads((out / runs.PAIRED).read_text())
    assert {e["status"] for e in paired["strategies"].values()} == {"ok"}
    assert (tmp_path / "paired.failed" / runs.PAIRED).is_file()


# --- helpers for bad files ------------------------------------------------------------------


def scenario_file(tmp_path: Path, *edits: tuple[str, str], extra: str = "") -> Path:
    """The smallest bundled scenario with its paths made absolute, ``edits`` (old, new) applied
    to its text and ``extra`` appended."""
    text = SMALL.read_text().replace('"../', f'"{REPO}/')
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "scenario.toml"
    path.write_text(text + extra)
    return path


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def assert_bad_input(capsys, tmp_path: Path, argv, *parts: str) -> str:
    """Run ``argv``: exit 2, one stderr line holding every one of ``parts``, no file in
    ``tmp_path`` written or changed."""
    before = snapshot(tmp_path)
    code, _, err = run(capsys, *argv)
    line = one_line(err)
    assert code == 2, err
    for part in parts:
        assert str(part) in line, (part, line)
    assert "Traceback" not in err
    assert snapshot(tmp_path) == before
    return line


# --- item 3: every input read through the bounded regular-file reader -----------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["network", "info", "/dev/zero"],
        ["run", "/dev/zero", "--out", "{tmp}/out"],
        ["sweep", "/dev/zero", "--dry-run"],
        ["network", "info", "{tmp}"],
        ["network", "plot", TINY, "--odd", "{tmp}", "--out", "{tmp}/a.png"],
        ["run", "{tmp}", "--out", "{tmp}/out"],
    ],
)
def test_devices_and_folders_are_refused(capsys, tmp_path, argv):
    argv = [str(a).format(tmp=tmp_path) for a in argv]
    target = argv[4] if "--odd" in argv else argv[2] if argv[0] == "network" else argv[1]
    assert_bad_input(capsys, tmp_path, argv, target)


def test_profile_from_a_device_is_refused(capsys, tmp_path):
    path = scenario_file(tmp_path, ('profile = "', 'profile = "/dev/zero" # "'))
    assert_bad_input(capsys, tmp_path, ["run", path, "--out", tmp_path / "out"], "/dev/zero",
                     "not a regular file")  # fmt: skip


def test_gzip_bomb_is_bounded_after_decompression(capsys, tmp_path, monkeypatch):
    import gzip

    from dcpp_sumo.network import sumo_reader

    net = tmp_path / "bomb.net.xml.gz"
    net.write_bytes(gzip.compress(b"<net>" + b" " * 100_000 + b"</net>"))
    monkeypatch.setattr(sumo_reader, "MAX_XML_BYTES", 10_000)
    assert_bad_input(capsys, tmp_path, ["network", "info", net], net, "decompressed")


def test_binary_toml_is_refused(capsys, tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_bytes(bytes(range(256)))
    assert_bad_input(capsys, tmp_path, ["run", path, "--out", tmp_path / "out"], path)


# --- item 5: what SUMO would misread is refused before it runs ------------------------------


@pytest.mark.parametrize(
    ("obstacle_id", "reason"),
    [
        ("a<b", "'<'"),
        ("a&b", "'&'"),
        ("a'b", '"\'"'),
        ('a\\"b', "'\"'"),
        ("a>b", "'>'"),
        ("a b", "' '"),
        ("a\\tb", "'\\t'"),
        ("a\\u0001b", "'\\x01'"),
        ("ego", "already the id of a vehicle"),
    ],
)
def test_obstacle_ids_sumo_accepts(capsys, tmp_path, obstacle_id, reason):
    path = scenario_file(tmp_path, ('id = "parked_car"', f'id = "{obstacle_id}"'))
    argv = ["run", path, "--out", tmp_path / "out"]
    assert_bad_input(capsys, tmp_path, argv, path, "obstacle[0].id", reason)


def test_obstacle_id_equal_to_the_ego_id(capsys, tmp_path):
    path = scenario_file(tmp_path, ("[ego]\n", '[ego]\nid = "parked_car"\n'))
    argv = ["run", path, "--out", tmp_path / "out"]
    assert_bad_input(capsys, tmp_path, argv, path, "obstacle[0].id", "already the id")


def test_ego_id_sumo_accepts(capsys, tmp_path):
    path = scenario_file(tmp_path, ("[ego]\n", '[ego]\nid = "a&b"\n'))
    assert_bad_input(capsys, tmp_path, ["run", path, "--out", tmp_path / "out"], "ego.id")


@pytest.mark.parametrize("key", ["net", "additional"])
def test_no_comma_in_sumo_file_paths(capsys, tmp_path, key):
    folder = tmp_path / "a,b"
    folder.mkdir()
    source = REPO / "networks" / "two_way_single"
    name = "net.net.xml" if key == "net" else "two_way_single.add.xml"
    (folder / name).write_bytes((source / name).read_bytes())
    old = f'"{REPO}/networks/two_way_single/{name}"'
    path = scenario_file(tmp_path, (old, f'"{folder / name}"'))
    argv = ["run", path, "--out", tmp_path / "out"]
    assert_bad_input(capsys, tmp_path, argv, path, f"network.{key}", "comma")


def test_no_comma_in_route_files(capsys, tmp_path):
    routes = tmp_path / "a,b.rou.xml"
    routes.write_text("<routes/>\n")
    path = scenario_file(tmp_path, ("[demand]\n", f'[demand]\nroute_files = ["{routes}"]\n'))
    argv = ["run", path, "--out", tmp_path / "out"]
    assert_bad_input(capsys, tmp_path, argv, path, "demand.route_files[0]", "comma")


@pytest.mark.parametrize("where", ["file", "cli"])
def test_seed_fits_sumo(capsys, tmp_path, where):
    if where == "file":
        path = scenario_file(tmp_path, ("seed = 42", "seed = 2147483648"))
        argv = ["run", path, "--out", tmp_path / "out"]
    else:
        path = scenario_file(tmp_path)
        argv = ["run", path, "--seed", "2147483648", "--out", tmp_path / "out"]
    assert_bad_input(capsys, tmp_path, argv, "simulation.seed", "2147483647")


# --- item 6: exit 2 instead of an internal error --------------------------------------------


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ('index="1" disallow', 'index="x" disallow', "lane E0_1 index"),
        ('shape="0.00,-4.80 98.00,-4.80"', 'shape="0,0 abc"', "lane E0_1 shape"),
        ('netOffset="0.00,0.00"', 'netOffset="a,b"', "location netOffset"),
        ('length="98.00" shape="0.00,-4.80', 'length="nan" shape="0.00,-4.80', "lane E0_1 length"),
        ('index="1" disallow', 'index="-5" disallow', "lane E0_1 index"),
        ('encoding="UTF-8"', 'encoding="abc"', "malformed XML"),
    ],
)
def test_net_attributes_that_are_not_numbers(capsys, tmp_path, old, new, key):
    net = tmp_path / "bad.net.xml"
    net.write_text(TINY.read_text().replace(old, new, 1))
    assert_bad_input(capsys, tmp_path, ["network", "info", net], net, key, new.split('"')[1])


def test_parking_area_width_that_is_not_a_number(capsys, tmp_path):
    add = tmp_path / "bad.add.xml"
    add.write_text(TINY_ADD.read_text().replace('width="2.5"', 'width="wide"'))
    argv = ["network", "info", TINY, "-a", add]
    assert_bad_input(capsys, tmp_path, argv, add, "parkingArea pa0 width", "'wide'")


BIG = "1" + "0" * 400


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("end = 1200.0", f"end = {BIG}", "simulation.end"),
        ("duration = -1 ", f"duration = {BIG} ", "obstacle[0].duration"),
        ("[ego]\n", f"[ego]\nvtype = {{ length = {BIG} }}\n", "ego.vtype.length"),
        ("latency = 0.1", f"latency = {BIG}", "latency"),
        ("median = 8.0", f"median = {BIG}", "response_time.median"),
        ("seed = 42", f"seed = {BIG}", "simulation.seed"),
    ],
)
def test_integers_too_large(capsys, tmp_path, old, new, key):
    path = scenario_file(tmp_path, (old, new))
    argv = ["run", path, "--out", tmp_path / "out"]
    assert_bad_input(capsys, tmp_path, argv, path, key, "too large")


def profile_file(tmp_path: Path, extra: str = "", *edits: tuple[str, str]) -> Path:
    text = (REPO / "odd_profiles" / "nominal.toml").read_text()
    for old, new in edits:
        text = text.replace(old, new)
    path = tmp_path / "profile.toml"
    path.write_text(extra + text)
    return path


@pytest.mark.parametrize(
    ("extra", "edit", "key", "reason"),
    [
        ("parameters = 5\n", ("", ""), "parameters", "expected a table"),
        ("", ("preference = 10.0", f"preference = {BIG}"), "nominal.preference", "too large"),
        ("", ('"passenger"', '"spaceship"'), "nominal.vehicle_class", "'spaceship'"),
        ("", ('["driving", "junction"]', "5"), "nominal.attributes", "expected a list"),
        ("", ('["driving", "junction"]', "[[1]]"), "nominal.attributes", "expected a list"),
        ("remove = [[1]]\n", ("", ""), "remove", "is not a parameter"),
    ],
)
def test_bad_profiles(capsys, tmp_path, extra, edit, key, reason):
    path = profile_file(tmp_path, extra, edit)
    argv = ["network", "plot", TINY, "--odd", path, "--out", tmp_path / "a.png"]
    assert_bad_input(capsys, tmp_path, argv, path, key, reason)


def sweep_file(tmp_path: Path, grid: str) -> Path:
    text = (REPO / "sweeps" / "smoke.toml").read_text().replace('"../', f'"{REPO}/')
    text = text.replace('"simulation.seed" = [1, 2]', grid)
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("grid", "key", "reason"),
    [
        ('"odd.profile" = [1, 2]', "grid.odd.profile", "expected a non-empty string"),
        (f'"simulation.end" = [{BIG}]', "grid.simulation.end", "too large"),
        ('"obstacle.duration" = [1e300]', "grid.obstacle.duration", "1e+300"),
    ],
)
def test_bad_sweeps(capsys, tmp_path, grid, key, reason):
    path = sweep_file(tmp_path, grid)
    assert_bad_input(capsys, tmp_path, ["sweep", path, "--dry-run"], path, key, reason)


def test_sweep_strategy_that_is_no_name(capsys, tmp_path):
    path = sweep_file(tmp_path, '"simulation.seed" = [1, 2]')
    path.write_text(path.read_text().replace('strategies = ["baseline"', 'strategies = [["x"]'))
    argv = ["sweep", path, "--dry-run"]
    assert_bad_input(capsys, tmp_path, argv, path, "strategies", "unknown strategy")


def test_binary_sweep(capsys, tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_bytes(b"\x00\xff\xfe" * 10)
    assert_bad_input(capsys, tmp_path, ["sweep", path, "--dry-run"], path)


@pytest.mark.parametrize(
    "argv",
    [
        ["network", "convert", TINY, "-o", "{file}"],
        ["network", "convert", TINY, "-o", "{file}/sub"],
        ["sweep", REPO / "sweeps" / "smoke.toml", "--out", "{file}"],
        ["run", SMALL, "--out", "{file}", "--force"],
        ["report", REPO / "runs", "--out", "{file}", "--force"],
    ],
)
def test_out_names_a_file(capsys, tmp_path, argv):
    file = tmp_path / "FILE"
    file.write_text("the user's\n")
    argv = [str(a).format(file=file) for a in argv]
    option = "-o" if "-o" in argv else "--out"
    assert_bad_input(capsys, tmp_path, argv, file, option, "is a file, expected a folder")


def test_out_parent_not_writable(capsys, tmp_path, monkeypatch):
    import os

    def refuse(path, *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(os, "mkdir", refuse)
    out = tmp_path / "ro" / "x"
    argv = ["network", "convert", TINY, "-o", out]
    assert_bad_input(capsys, tmp_path, argv, tmp_path / "ro", "permission denied")


# --- item 7: report skips a corrupt run with one warning, or exits 2 ------------------------

TRIPS = ('<tripinfos>\n    <tripinfo id="car{i}" depart="0" arrival="60" duration="60" '
         'routeLength="500" waitingTime="0" timeLoss="{loss}" departDelay="0" vType="t"/>\n'
         "</tripinfos>\n")  # fmt: skip


def fake_run(folder: Path, strategy: str, loss: float = 2.0) -> Path:
    """A hand-made complete run folder: what the report reads of one."""
    folder.mkdir(parents=True)
    (folder / runs.MANIFEST).write_text(json.dumps({"scenario": {
        "name": "fake", "simulation": {"end": 100.0}, "obstacle": [],
    }}))  # fmt: skip
    (folder / runs.TRIPINFO).write_text(
        "".join(TRIPS.format(i=i, loss=loss) for i in range(1)).replace(
            "</tripinfos>\n<tripinfos>\n", ""
        )
    )
    runs.write_summary(folder, {
        "schema": 1, "status": "ok", "strategy": strategy, "seed": 1,
        "ego": {"arrived": True, "time_loss_s": 1.0, "odd_modifications": []},
        "traffic": {"time_loss_s": loss, "vehicles": 1},
        "timing": {"simulated_s": 100.0},
    })  # fmt: skip
    return folder


def fake_paired(root: Path, strategies=("baseline", "wait", "human")) -> Path:
    folder = root / "paired"
    for s in strategies:
        fake_run(folder / s, s)
    (folder / runs.PAIRED).write_text(json.dumps({
        "baseline": "baseline", "strategies": {s: {"status": "ok"} for s in strategies},
    }))  # fmt: skip
    return folder


def test_report_of_hand_made_runs(capsys, tmp_path):
    folder = fake_paired(tmp_path)
    code, _, err = run(capsys, "report", folder, "--out", tmp_path / "report", "--format", "md")
    assert code == 0, err
    assert err == ""


def write_corrupt(folder: Path, what: str) -> None:
    if what == "summary []":
        (folder / runs.SUMMARY).write_text("[]")
    elif what == "summary {}":
        (folder / runs.SUMMARY).write_text("{}")
    elif what == "no ego":
        summary = json.loads((folder / runs.SUMMARY).read_text())
        del summary["ego"]
        (folder / runs.SUMMARY).write_text(json.dumps(summary))
    elif what == "timeLoss":
        (folder / runs.TRIPINFO).write_text(TRIPS.format(i=0, loss="abc"))
    elif what == "parquet":
        (folder / runs.EDGE_SAMPLES).write_bytes(b"PAR1 not really parquet")
    elif what == "trajectory":
        (folder / runs.TRAJECTORY).write_bytes(b"PAR1 not really parquet")
    elif what == "candidates":
        (folder / runs.CANDIDATES).mkdir()
        (folder / runs.CANDIDATES / "round-1.json").write_text("{not json")
    elif what == "manifest":
        (folder / runs.MANIFEST).write_text(json.dumps({"scenario": 5}))


CORRUPTIONS = ["summary []", "summary {}", "no ego", "timeLoss", "parquet", "trajectory",
               "candidates", "manifest"]  # fmt: skip


def warnings_of(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]


@pytest.mark.parametrize("what", CORRUPTIONS)
def test_report_skips_a_corrupt_run(capsys, caplog, tmp_path, what):
    folder = fake_paired(tmp_path)
    write_corrupt(folder / "wait", what)
    out = tmp_path / "report"
    code, _, err = run(capsys, "report", folder, "--out", out, "--format", "md")
    assert code == 0, err
    (line,) = warnings_of(caplog)
    assert str(folder / "wait") in line and "skipped" in line
    table = (out / "tables" / "runs.csv").read_text()
    assert "unreadable" in table
    assert "1 of them could not be read and count as failed" in (out / "report.md").read_text()


@pytest.mark.parametrize("what", CORRUPTIONS)
def test_report_of_nothing_readable_exits_2(capsys, caplog, tmp_path, what):
    folder = fake_paired(tmp_path, strategies=("baseline",))
    write_corrupt(folder / "baseline", what)
    out = tmp_path / "report"
    line = assert_bad_input(capsys, tmp_path, ["report", folder, "--out", out], folder)
    assert "no readable run (1 skipped" in line
    assert len(warnings_of(caplog)) == 1 and not out.exists()


def test_report_warning_is_one_stderr_line(tmp_path):
    folder = fake_paired(tmp_path)
    write_corrupt(folder / "human", "timeLoss")
    out = tmp_path / "report"
    argv = ["report", str(folder), "--out", str(out), "--format", "md"]
    done = subprocess.run([sys.executable, "-m", "dcpp_sumo.cli", *argv], capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    line = one_line(done.stderr)
    assert line.startswith("WARNING") and str(folder / "human") in line and "timeLoss" in line


@pytest.mark.parametrize("content", ["[]", "{}", '{"ego": 1}'])
def test_report_of_a_corrupt_single_run_exits_2(capsys, tmp_path, content):
    folder = fake_run(tmp_path / "one", "wait")
    (folder / runs.SUMMARY).write_text(content)
    argv = ["report", folder, "--out", tmp_path / "report"]
    assert_bad_input(capsys, tmp_path, argv, folder / runs.SUMMARY, "not a run summary")


# --- items 1, 3 and 4 (done before): the lock, the empirical file, report confinement -----


def test_empirical_file_content_is_not_echoed(capsys, tmp_path):
    secret = tmp_path / "shadow"
    secret.write_text("root:$6$s3cr3tHash:19000:0:99999:7:::\n")
    table = f'response_time = {{ dist = "empirical", file = "{secret}" }}'
    path = scenario_file(
        tmp_path, ('response_time = { dist = "lognormal", median = 8.0, sigma = 0.5 }', table)
    )
    argv = ["run", path, "--out", tmp_path / "out"]
    line = assert_bad_input(capsys, tmp_path, argv, path, "response_time.file", secret)
    assert "s3cr3t" not in line and "root:" not in line


def test_paired_strategy_key_cannot_leave_the_folder(capsys, tmp_path):
    folder = fake_paired(tmp_path)
    paired = json.loads((folder / runs.PAIRED).read_text())
    paired["strategies"]["../../x"] = {"status": "ok"}
    (folder / runs.PAIRED).write_text(json.dumps(paired))
    argv = ["report", folder, "--out", tmp_path / "report"]
    assert_bad_input(capsys, tmp_path, argv, folder / runs.PAIRED, "'../../x'", "not a folder")


@pytest.mark.slow
def test_two_runs_into_the_same_out(tmp_path):
    """The second run fails at once (exit 2, one line); the first one's result survives."""
    import time

    path = scenario_file(tmp_path)  # 1200 s: long enough to outlast the second's start
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "dcpp_sumo.cli", "run", str(path), "--strategy", "baseline",
            "--out", str(out)]  # fmt: skip
    first = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lock = tmp_path / ".out.lock"
    deadline = time.monotonic() + 60
    while not lock.exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert lock.exists(), first.communicate()
    second = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert second.returncode == 2
    line = one_line(second.stderr)
    assert str(out) in line and "is being written by another run" in line
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert runs.read_summary(out)["status"] != "failed"
    assert not lock.exists()


@pytest.mark.slow
def test_force_keeps_a_complete_run_when_sumo_fails(capsys, tmp_path):
    """In real SUMO: a complete run, then ``--force`` with a run that SUMO cannot start."""
    short = (("end = 1200.0", "end = 150.0"), ("end = 1200 }", "end = 150 }"))
    good = scenario_file(tmp_path, *short)
    out = tmp_path / "out"
    argv = ["run", good, "--strategy", "baseline", "--out", out]
    assert run(capsys, *argv)[0] == 0
    before = snapshot(out)
    bad_add = tmp_path / "bad.add.xml"
    bad_add.write_text('<additional><vType id="broken" accel="fast"/></additional>\n')
    add = f'"{REPO}/networks/two_way_single/two_way_single.add.xml"'
    bad = scenario_file(tmp_path, *short, (f"[{add}]", f'[{add}, "{bad_add}"]'))
    code, _, err = run(capsys, "run", bad, "--strategy", "baseline", "--out", out, "--force")
    assert code == 3
    assert "kept" in one_line(err) and "out.failed" in one_line(err)
    assert snapshot(out) == before
    assert runs.read_summary(tmp_path / "out.failed")["status"] == "failed"


@pytest.mark.parametrize(
    ("sweep_json", "table"),
    [("{}", b"PAR1 broken"), ("[]", None), ("{}", "no run_id")],
)
def test_report_of_a_sweep_with_a_corrupt_index_exits_2(capsys, tmp_path, sweep_json, table):
    import pandas as pd

    folder = tmp_path / "sweep"
    fake_run(folder / "runs" / "r1", "baseline")
    (folder / "sweep.json").write_text(sweep_json)
    frame = pd.DataFrame({"run_id": ["r1"], "strategy": ["baseline"], "combination": [0]})
    if table == "no run_id":
        frame = frame.drop(columns="run_id")
    if isinstance(table, bytes):
        (folder / "runs.parquet").write_bytes(table)
    else:
        frame.to_parquet(folder / "runs.parquet")
    argv = ["report", folder, "--out", tmp_path / "report"]
    assert_bad_input(capsys, tmp_path, argv, folder)


@pytest.mark.parametrize(
    "args",
    [
        ["network", "plot", "NET", "--out", "OUT/p.png", "--bbox=nan,0,10,10"],
        ["network", "info", "NET", "--off-road-width", "inf"],
        ["network", "info", "NET", "--off-road-width", "nan"],
    ],
)
def test_non_finite_options_give_one_line(tmp_path, capsys, args):
    net = str(REPO / "networks" / "urban_street" / "net.net.xml")
    argv = [a.replace("NET", net).replace("OUT", str(tmp_path / "new")) for a in args]
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse's usage error: usage, then the one error line
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert args[-1].split("=")[0] in err[-1] or args[-2] in err[-1], err
    assert sum("error" in line for line in err) == 1, err  # one line says what is wrong
    assert not (tmp_path / "new").exists()  # no folder left behind


# --- human seats (issue 23): the new keys through the same validation ------------------------


@pytest.mark.parametrize(
    ("extra", "key", "reason"),
    [
        ('[operators]\nseats = ["al ice"]\n', "operators.seats[0]", "1 to 40 letters"),
        ('[operators]\nseats = ["a"]\nhuman_timeout_s = -5\n', "operators.human_timeout_s",
         "must be > 0"),
        ('[operators]\nseats = ["a"]\non_timeout = "ignore"\n', "operators.on_timeout",
         "unknown on_timeout 'ignore'"),
        ('[operators]\nseats = ["a"]\ncount = true\n', "operators.count", "expected an integer"),
    ],
)  # fmt: skip
def test_bad_seat_keys(capsys, tmp_path, extra, key, reason):
    path = scenario_file(tmp_path, extra=extra)
    assert_bad_input(capsys, tmp_path, ["run", path, "--out", tmp_path / "out"], path, key, reason)


def test_a_human_operator_with_simulated_ones_is_refused(capsys, tmp_path):
    path = scenario_file(tmp_path, ('policy = "preference_order"', 'policy = "human"'),
                         extra="[operators]\ncount = 2\n")  # fmt: skip
    argv = ["run", path, "--out", tmp_path / "out"]
    assert_bad_input(capsys, tmp_path, argv, path, "operators.count", "the seats are the people")
