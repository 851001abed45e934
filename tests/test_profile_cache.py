"""The disk cache of what a map and a profile make (``dcpp.profile_cache``): a request on a map
whose view and cost graph were read from the cache plans the same candidates, costs and
modifications as one on a map that built them; a damaged entry is rebuilt; the key follows the
map, the profile's values and nothing else. On a real city net and the bundled one, no mocks."""

from __future__ import annotations

import contextlib
import io
import json
import logging
from dataclasses import replace
from pathlib import Path

import pytest
from shapely.geometry import box

from dcpp_sumo.cli import main
from dcpp_sumo.dcpp import candidates, drivable, graph_cache, odd, profile_cache
from dcpp_sumo.dcpp.cost_graph import CostGraph
from dcpp_sumo.network.segments import load_segment_map
from tests import real_streets
from tests.conftest import NETWORKS, PROFILES, shared_network

GRAPH_FIELDS = ("node", "data", "succ", "pred", "pieces", "segment", "params_at",
                "transitions", "special", "spans", "built", "free")  # fmt: skip


@pytest.fixture(scope="module")
def city(tmp_path_factory):
    """Doerpfeldstr: its net, two of its real-street scenes and a fresh cache root."""
    net = shared_network(real_streets.NETS["Doerpfeldstr"])
    scenes = real_streets.scenes_of("Doerpfeldstr", net, 1)
    return net, scenes, tmp_path_factory.mktemp("cache")


def _load(net: Path, root: Path):
    """A new map object of ``net`` (through the segment-map cache under ``root``)."""
    return load_segment_map(net, cache=root / "segments")


def _planned(scene, segment_map, profile) -> list[dict]:
    """The candidate JSON of ``scene`` without timings."""
    return [candidates.to_json(real_streets.plan(scene, segment_map, profile), timings=False)]


def _entries(root: Path) -> list[Path]:
    return sorted((root / "graphs").glob("*.graph"))


def _assert_same_graph(a: CostGraph, b: CostGraph) -> None:
    for name in GRAPH_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert dict(x) == dict(y) if hasattr(x, "keys") else x == y, name
        if hasattr(x, "keys"):
            assert list(x) == list(y), name  # the same order, too


def test_cold_and_warm_plan_the_same(city, caplog):
    net, scenes, root = city
    profile = odd.load_profile(PROFILES / "urban.toml")
    built_map = _load(net, root)
    built = profile_cache.prepare(built_map, profile, root / "graphs")
    (entry,) = _entries(root)
    stamp = entry.stat().st_mtime_ns
    read_map = _load(net, root)  # another process's view: a new map object
    assert read_map is not built_map
    with caplog.at_level(logging.WARNING):
        read = profile_cache.prepare(read_map, profile, root / "graphs")
    assert not caplog.records and entry.stat().st_mtime_ns == stamp  # read, not rebuilt
    assert (dict(read.params), dict(read.preference), read.nominal) == (
        dict(built.params), dict(built.preference), built.nominal)  # fmt: skip
    _assert_same_graph(graph_cache.free_graph(built), graph_cache.free_graph(read))
    assert graph_cache.beside(read_map) == graph_cache.beside(built_map)
    plain_map = load_segment_map(net)  # no cache at all
    for scene in scenes:
        cold = _planned(scene, built_map, profile)
        assert cold == _planned(scene, read_map, profile) == _planned(scene, plain_map, profile)
        assert cold[0]["candidates"], scene.label


def test_damaged_entry_is_rebuilt(city, caplog):
    net, scenes, root = city
    profile = odd.load_profile(PROFILES / "urban.toml")
    profile_cache.prepare(_load(net, root), profile, root / "graphs")
    (entry,) = _entries(root)
    data = bytearray(entry.read_bytes())
    data[len(data) // 2] ^= 0x01  # one bit of the payload
    entry.write_bytes(bytes(data))
    damaged_map = _load(net, root)
    with caplog.at_level(logging.WARNING):
        profile_cache.prepare(damaged_map, profile, root / "graphs")
    assert any("damaged cached profile-graph" in r.getMessage() for r in caplog.records)
    assert entry.read_bytes() != bytes(data)  # replaced by a good one
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        fresh_map = _load(net, root)
        profile_cache.prepare(fresh_map, profile, root / "graphs")
    assert not caplog.records
    plain = load_segment_map(net)
    assert _planned(scenes[0], damaged_map, profile) == _planned(scenes[0], plain, profile)
    assert _planned(scenes[0], fresh_map, profile) == _planned(scenes[0], plain, profile)


def test_key_follows_map_and_profile_values(tmp_path, tiny_net):
    urban = odd.load_profile(PROFILES / "urban.toml")
    segment_map = load_segment_map(tiny_net, cache=tmp_path / "segments")
    key = profile_cache.cache_key(segment_map, urban)
    assert key is not None
    again = odd.load_profile(PROFILES / "urban.toml")
    assert profile_cache.cache_key(load_segment_map(tiny_net, cache=tmp_path / "segments"),
                                   again) == key  # fmt: skip
    renamed = replace(urban, name="other", description="another text", source="x.toml")
    assert profile_cache.cache_key(segment_map, renamed) == key
    zone = odd.Zone("works", "net_xy", box(0.0, 0.0, 50.0, 20.0), forbidden=False, preference=2.0)
    moved = replace(zone, polygon=box(0.0, 0.0, 50.0, 20.5))
    with_zone = replace(urban, zones=(zone,))
    assert profile_cache.cache_key(segment_map, with_zone) != key
    for changed in (
        replace(urban, zones=(moved,)),
        replace(urban, zones=(replace(zone, forbidden=True),)),
        replace(urban, w2=urban.w2 + 1.0),
        replace(urban, nominal_preference=9.0),
        replace(urban, parameters={}),
        odd.load_profile(PROFILES / "paper.toml"),
    ):
        assert profile_cache.cache_key(segment_map, changed) != key
        assert profile_cache.cache_key(segment_map, changed) != profile_cache.cache_key(
            segment_map, with_zone)  # fmt: skip
    wider = load_segment_map(tiny_net, off_road_width=3.0, cache=tmp_path / "segments")
    assert profile_cache.cache_key(wider, urban) != key
    edited = tmp_path / "edited.net.xml"  # the same net, one byte more: another network file
    edited.write_bytes(tiny_net.read_bytes() + b"\n")
    other = load_segment_map(edited, cache=tmp_path / "segments")
    assert profile_cache.cache_key(other, urban) not in (None, key)
    assert profile_cache.cache_key(load_segment_map(tiny_net), urban) is None  # no map key


@pytest.mark.parametrize("mode, warning", [(0o777, "writable by other users"),
                                           (0o555, "read-only")])  # fmt: skip
def test_unsafe_or_read_only_folder_is_not_used(tmp_path, tiny_net, caplog, mode, warning):
    """The profile graphs share the one cache mechanism: a folder others may write is refused,
    a read-only one means no caching; one warning each, and the request is prepared anyway."""
    urban = odd.load_profile(PROFILES / "urban.toml")
    folder = tmp_path / "graphs"
    folder.mkdir()
    folder.chmod(mode)
    try:
        with caplog.at_level(logging.WARNING):
            areas = []
            for _ in range(2):
                segment_map = load_segment_map(tiny_net, cache=tmp_path / "segments")
                areas.append((segment_map, profile_cache.prepare(segment_map, urban, folder)))
        assert not list(folder.iterdir())  # nothing written, nothing read
        assert [r.getMessage() for r in caplog.records if warning in r.getMessage()]
        assert len([r for r in caplog.records if warning in r.getMessage()]) == 1
        for segment_map, area in areas:
            assert graph_cache.free_graph(area).free
            assert drivable.profile_view(segment_map, urban)[1] == area.preference
    finally:
        folder.chmod(0o755)


def test_map_without_key_is_prepared_in_memory(tmp_path, tiny_net):
    urban = odd.load_profile(PROFILES / "urban.toml")
    segment_map = load_segment_map(tiny_net)
    area = profile_cache.prepare(segment_map, urban, tmp_path / "graphs")
    assert not (tmp_path / "graphs").exists()
    assert drivable.profile_view(segment_map, urban) == (area.params, area.preference,
                                                        area.nominal)  # fmt: skip
    assert graph_cache.free_graph(area).free


def _plan_cli(*argv) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["plan", *(str(a) for a in argv)])
    return code, err.getvalue()


def test_plan_command_fills_and_reads_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DCPP_SUMO_CACHE", str(tmp_path / "cache"))
    folder = NETWORKS / "urban_street"
    scene = ["--net", folder / "net.net.xml", "--additional", folder / "urban_street.add.xml",
             "--odd", PROFILES / "urban.toml", "--ego", "E2_1:52.5",
             "--obstacle", "E2_1:60:5"]  # fmt: skip
    docs = []
    for i in range(2):
        out = tmp_path / f"c{i}.json"
        code, err = _plan_cli(*scene, "--out", out)
        assert code == 0, err
        docs.append({k: v for k, v in json.loads(out.read_text()).items() if k != "timing_ms"})
        assert len(_entries(tmp_path / "cache")) == 1
    assert docs[0] == docs[1] and docs[0]["candidates"]
