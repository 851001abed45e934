"""The command line: outputs, exit codes, and bad input that never gives a traceback."""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys

import pytest

from dcpp_sumo.cli import build_parser, main
from dcpp_sumo.network.segments import load_segment_map


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_info_json(capsys, tiny_net, tiny_add):
    code, out, _ = run(capsys, "network", "info", tiny_net, "--additional", tiny_add, "--json")
    assert code == 0
    info = json.loads(out)
    assert info["segments"] == len(load_segment_map(tiny_net, [tiny_add]))
    assert info["by_attribute"]["sidewalk"] == 1 and info["by_attribute"]["bus_lane"] == 1
    assert info["solid_line_sides"] == 1 and info["skipped"] == 1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["network", "info", "{tmp}/missing.net.xml"], "missing.net.xml: file not found"),
        (["network", "info", "{data}/tiny.add.xml"], "tiny.add.xml: not a SUMO net file"),
        (["network", "info", "{tmp}/cut.net.xml"], "cut.net.xml: malformed XML"),
        (
            ["network", "info", "{data}/tiny.net.xml", "-a", "{data}/bad_lane.add.xml"],
            "bad_lane.add.xml: busStop bsX: lane 'NOPE_0' is not in",
        ),
        (["network", "info", "{data}/tiny.net.xml", "--off-road-width", "-1"], "--off-road-width"),
        (
            [
                "network",
                "plot",
                "{data}/tiny.net.xml",
                "--odd",
                "{tmp}/none.toml",
                "--out",
                "{tmp}/a.png",
            ],
            "none.toml: file not found",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, tmp_path, tiny_net, argv, message):
    (tmp_path / "cut.net.xml").write_text(tiny_net.read_text()[:700])
    argv = [a.format(tmp=tmp_path, data=tiny_net.parent) for a in argv]
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_console_script_bad_input_no_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "dcpp_sumo.cli", "network", "info", str(tmp_path / "x.net.xml")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"dcpp-sumo: error: {tmp_path / 'x.net.xml'}: file not found"


def _commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """Every command path of the parser (``("network", "info")``, ...), read from argparse."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield (*prefix, name)
                yield from _commands(sub, (*prefix, name))


def test_every_command_has_help(capsys):
    parser = build_parser()
    commands = list(_commands(parser))
    expected = {"demo", "run", "sweep", "report", "routes", "plan", "network"}
    assert expected <= {c[0] for c in commands}
    assert {("network", a) for a in ("info", "convert", "plot", "prepare")} <= set(commands)
    for command in [(), *commands]:
        with pytest.raises(SystemExit) as info:
            parser.parse_args([*command, "--help"])
        assert info.value.code == 0
        text = capsys.readouterr().out
        assert text.startswith(f"usage: dcpp-sumo {' '.join(command)}".rstrip()), command
        assert "options:" in text, command


def test_bad_bbox_is_a_usage_error(capsys, tiny_net, tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["network", "plot", str(tiny_net), "--out", str(tmp_path / "a.png"), "--bbox=5,0,1,1"])
    assert info.value.code == 2
    assert "empty box" in capsys.readouterr().err


def test_convert_writes_geojson_and_never_overwrites(capsys, tmp_path, tiny_net, tiny_add):
    out = tmp_path / "out"
    code, stdout, _ = run(capsys, "network", "convert", tiny_net, "-a", tiny_add, "-o", out)
    assert code == 0 and "segments.geojson" in stdout
    data = json.loads((out / "segments.geojson").read_text())
    assert data["type"] == "FeatureCollection" and data["dcpp_sumo"]["coordinates"] == "net_xy"
    props = {f["properties"]["id"]: f["properties"] for f in data["features"]}
    assert len(props) == len(load_segment_map(tiny_net, [tiny_add]))
    assert props["E0_1"]["left"] == "E0_2" and props["E0_1"]["left_can_change"] is False
    assert props["E0_2"]["opposite"] == "-E0_0" and props["E0_2"]["successors"] == ["E1_1"]
    assert data["features"][0]["geometry"]["type"] in ("Polygon", "MultiPolygon")
    (out / "segments.geojson").write_text("mine")
    code, _, err = run(capsys, "network", "convert", tiny_net, "-o", out)
    assert code == 2 and "exists already" in err
    assert (out / "segments.geojson").read_text() == "mine"
    assert run(capsys, "network", "convert", tiny_net, "-o", out, "--force")[0] == 0
    assert (out / "segments.geojson").read_text() != "mine"


def test_plot_writes_a_png(capsys, tmp_path, tiny_net, tiny_add):
    import matplotlib.image

    png = tmp_path / "map.png"
    code, _, _ = run(
        capsys, "network", "plot", tiny_net, "-a", tiny_add, "--out", png, "--bbox=0,-12,200,12"
    )
    assert code == 0
    image = matplotlib.image.imread(png)
    assert image.shape[0] > 200 and image.shape[1] > 800
    # the nominal green and the beyond-ODD red are both drawn
    rgb = (image[..., :3] * 255).round().reshape(-1, 3)
    assert (abs(rgb - [60, 180, 75]).sum(axis=1) < 40).any()
    assert (abs(rgb - [230, 25, 75]).sum(axis=1) < 40).any()


def test_prepare_adds_opposite_lanes(capsys, tmp_path):
    from tests.conftest import NETWORKS

    source = NETWORKS / "two_way_single" / "net.net.xml"
    stripped = tmp_path / "plain.net.xml"
    stripped.write_text(re.sub(r"\s*<neigh [^>]*/>", "", source.read_text()))
    out = tmp_path / "prepared.net.xml"
    code, _, _ = run(capsys, "network", "prepare", stripped, "-o", out)
    assert code == 0
    assert "<neigh" not in stripped.read_text()
    assert 'lane="-E0_1"' in out.read_text() and "<neigh" in out.read_text()
    assert load_segment_map(out).opposite["E0_1"] == "-E0_1"
    assert run(capsys, "network", "prepare", stripped, "-o", out)[0] == 2  # exists


def test_prepared_net_is_cached_by_content(tmp_path):
    from dcpp_sumo.network.prepare import prepared_net
    from tests.conftest import NETWORKS

    net = tmp_path / "n.net.xml"
    shutil.copy(NETWORKS / "two_way_single" / "net.net.xml", net)
    first = prepared_net(net, tmp_path / "cache")
    stamp = first.stat().st_mtime_ns
    assert prepared_net(net, tmp_path / "cache") == first and first.stat().st_mtime_ns == stamp
    net.write_text(net.read_text().replace('speed="13.89"', 'speed="13.80"', 1))
    assert prepared_net(net, tmp_path / "cache") != first


@pytest.mark.slow  # the whole demo: segment map, paired runs, candidates, report
def test_demo_writes_its_folder_and_refuses_a_foreign_one(capsys, tmp_path):
    out = tmp_path / "demo"
    code, stdout, _ = run(capsys, "demo", "--out", out)
    assert code == 0 and "two_way_single" in stdout
    names = (
        "segments.geojson",
        "lanelet2.osm",
        "info.json",
        "nominal_odd.png",
        "demo.json",
        "candidates.json",
        "candidates.png",
        "report.html",
        "report.md",
        "runs/paired.json",
    )
    for name in names:
        assert (out / name).stat().st_size > 0, name
    assert not (out / "report").exists()  # the report's files sit beside the demo's
    info = json.loads((out / "info.json").read_text())
    assert info["by_attribute"]["sidewalk"] >= 1 and info["opposite_lanes"] >= 2
    assert "candidate 1 (recommended)" in stdout
    _check_demo_story(out, stdout)
    assert run(capsys, "demo", "--out", out)[0] == 0  # its own folder: replaced
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    code, _, err = run(capsys, "demo", "--out", foreign)
    assert code == 2 and "not a demo folder" in err
    assert (foreign / "notes.txt").read_text() == "keep"


def test_version_names_ours_and_the_sumo_in_use(capsys):
    from importlib import metadata

    from dcpp_sumo import __version__

    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(["--version"])
    assert info.value.code == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"dcpp-sumo {__version__}"
    assert lines[1] == f"libsumo {metadata.version('libsumo')} (the co-simulation)"
    assert re.fullmatch(r"sumo 1\.\d+\.\d+ \(.*sumo\)", lines[2]), lines[2]


def _check_demo_story(out, stdout):
    """The demo's point: waiting holds the traffic up, DCPP much less; the operator chooses
    among distinct ODD modifications; the run's own scene is pictured; the report is named."""
    plan = json.loads((out / "candidates.json").read_text())
    assert plan["schema"] == 1 and plan["candidates"][0]["recommended"]
    used = [{m["parameter"] for m in c["odd_modifications"]} for c in plan["candidates"]]
    assert len(used) >= 2 and len({frozenset(u) for u in used}) == len(used), used
    offered = json.loads((out / "runs" / "dcpp" / "candidates" / "round-1.json").read_text())
    assert plan["obstacles"] == offered["obstacles"]  # the scenario's own obstacle
    assert plan["candidates"][0]["path"][0] == offered["candidates"][0]["path"][0]  # and ego
    paired = json.loads((out / "runs" / "paired.json").read_text())["strategies"]
    wait, dcpp = (paired[s]["vs_baseline"]["time_loss_diff_s"] for s in ("wait", "dcpp"))
    assert paired["dcpp"]["status"] == "resolved" and dcpp < wait / 5, (wait, dcpp)
    lines = stdout.splitlines()
    assert lines[-2] == f"demo: report: {out / 'report.html'}"
    headline = next(x for x in (out / "report.md").read_text().splitlines()[1:] if x.strip())
    assert lines[-1] == f"demo: {headline}" and "waits behind the obstacle" in headline


def _routes_args(net="urban_street", profile="paper", *extra):
    from tests.conftest import NETWORKS, ROOT

    folder = NETWORKS / net
    add = ["-a", str(folder / f"{net}.add.xml")]
    return [
        "routes",
        "--net",
        str(folder / "net.net.xml"),
        *add,
        "--odd",
        str(ROOT / "odd_profiles" / f"{profile}.toml"),
        *extra,
    ]


def test_routes_json(capsys):
    code, out, _ = run(
        capsys,
        *_routes_args(
            "urban_street", "paper", "--from", "E2_1:40", "--obstacle", "E2_1:60", "--json"
        ),
    )
    assert code == 0
    result = json.loads(out)
    assert result["target"] == {"segment": "E2_1", "pos": 90.0}  # 30 m past the obstacle
    routes = result["routes"]
    assert [r["rank"] for r in routes] == [1, 2, 3]
    assert routes[1]["segments"] == ["E2_1", "parkingArea:pa_E2"]
    assert routes[1]["odd_modifications"] == [{"parameter": "parking", "length_m": 9.0, "count": 0}]
    assert set(routes[0]) >= {
        "rank",
        "cost",
        "distance_m",
        "preference_cost",
        "segments",
        "odd_modifications",
    }
    assert set(result["timing_ms"]) >= {"map_update", "drivable_area", "phase1", "total"}
    assert len(result["obstacles"][0]["polygon"]) == 5


def test_routes_zero_candidates_and_bad_input(capsys):
    code, _, err = run(
        capsys,
        *_routes_args("two_way_single", "nominal", "--from", "E0_1:80", "--obstacle", "E0_1:100"),
    )
    assert code == 1 and "Zero candidates found" in err
    code, _, err = run(
        capsys, *_routes_args("two_way_single", "nominal", "--from", "NOPE_1:3", "--to", "E0_1")
    )
    assert code == 2 and "'NOPE_1' is not a segment" in err
    code, _, err = run(
        capsys, *_routes_args("two_way_single", "nominal", "--from", "E0_1:9999", "--to", "E0_1")
    )
    assert code == 2 and "position 9999 m outside" in err
    code, _, err = run(
        capsys,
        *_routes_args("two_way_single", "nominal", "--from", "E0_1", "--obstacle", "E0_1:abc"),
    )
    assert code == 2 and "expected LANE:POS[:LENGTH]" in err


def test_location_parsing_keeps_lane_ids_whole():
    from dcpp_sumo.cli import obstacle_spec, split_numbers

    assert split_numbers(":J1_0_0:3.5", 1) == (":J1_0_0", [3.5])
    assert split_numbers("123_0", 1) == ("123_0", [])  # float("123_0") would be 1230
    assert obstacle_spec("E0_1:80") == ("E0_1", 80.0, 5.0)
    assert obstacle_spec("-E0_1:80:7") == ("-E0_1", 80.0, 7.0)
