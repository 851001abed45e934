"""The cache of built segment maps (``load_segment_map(..., cache=DIR)``): a map from the cache
is the map built from the files, and whatever changes or damages the inputs or the cache file
gives a rebuilt map, never a stale one or a crash."""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import pickle

import pytest

from dcpp_sumo.errors import NetworkFileError
from dcpp_sumo.network import segment_cache, segments
from dcpp_sumo.network.segments import Segment, SegmentMap, load_segment_map
from tests.conftest import shared_network

GEOMETRY = ("centerline", "left", "right", "polygon")


def assert_same_map(a: SegmentMap, b: SegmentMap) -> None:
    """Every segment field (geometries exactly, coordinate for coordinate), relation and
    record of the two maps agree."""
    assert list(a.segments) == list(b.segments)
    for seg_id, seg in a.segments.items():
        other = b.segments[seg_id]
        for f in dataclasses.fields(Segment):
            x, y = getattr(seg, f.name), getattr(other, f.name)
            if f.name in GEOMETRY:
                assert type(x) is type(y), (seg_id, f.name)
                assert x.equals_exact(y, 0.0) or (x.is_empty and y.is_empty), (seg_id, f.name)
            else:
                assert x == y and type(x) is type(y), (seg_id, f.name, x, y)
    for name in ("successors", "left", "right", "opposite"):
        assert dict(getattr(a, name)) == dict(getattr(b, name)), name
    assert (a.skipped, a.location, a.source) == (b.skipped, b.location, b.source)


def cache_files(folder):
    return sorted(folder.glob("*.segments"))


@pytest.fixture
def inputs(tmp_path, tiny_net, tiny_add):
    """Copies of the tiny net and its additional file (tests change them)."""
    net, add = tmp_path / "tiny.net.xml", tmp_path / "tiny.add.xml"
    net.write_bytes(tiny_net.read_bytes())
    add.write_bytes(tiny_add.read_bytes())
    return net, add


def test_a_cached_map_is_the_built_map(tmp_path, inputs):
    net, add = inputs
    cache = tmp_path / "cache"
    built = load_segment_map(net, [add])
    first = load_segment_map(net, [add], cache=cache)  # built and stored
    assert len(cache_files(cache)) == 1
    again = load_segment_map(net, [add], cache=cache)  # read from the file
    assert_same_map(built, first)
    assert_same_map(built, again)
    assert again.query(built["E0_1"].polygon)  # the spatial index works on the loaded map


def test_the_source_is_the_net_asked_for(tmp_path, inputs):
    """The same content under another name hits the cache but names the net asked for."""
    net, add = inputs
    cache = tmp_path / "cache"
    load_segment_map(net, [add], cache=cache)
    copy = tmp_path / "elsewhere.net.xml"
    copy.write_bytes(net.read_bytes())
    assert load_segment_map(copy, [add], cache=cache).source == str(copy)


def test_changed_net_content_rebuilds(tmp_path, inputs):
    net, add = inputs
    cache = tmp_path / "cache"
    before = load_segment_map(net, [add], cache=cache)
    net.write_text(net.read_text().replace('speed="13.89"', 'speed="8.33"'))
    after = load_segment_map(net, [add], cache=cache)
    assert_same_map(load_segment_map(net, [add]), after)
    assert (before["E0_1"].speed, after["E0_1"].speed) == (13.89, 8.33)
    assert len(cache_files(cache)) == 2


def test_changed_additional_or_options_rebuild(tmp_path, inputs):
    net, add = inputs
    cache = tmp_path / "cache"
    with_add = load_segment_map(net, [add], cache=cache)
    without = load_segment_map(net, [], cache=cache)
    narrow = load_segment_map(net, [add], off_road_width=0.5, cache=cache)
    assert "busStop:bs0" in with_add.segments and "busStop:bs0" not in without.segments
    assert_same_map(load_segment_map(net, [add], off_road_width=0.5), narrow)
    add.write_text(add.read_text().replace('id="bs0"', 'id="bs9"'))
    renamed = load_segment_map(net, [add], cache=cache)
    assert "busStop:bs9" in renamed.segments and "busStop:bs0" not in renamed.segments
    assert len(cache_files(cache)) == 4


def test_changed_code_rebuilds(tmp_path, inputs, monkeypatch):
    """The key holds the code that builds maps: another version never reads this one's file."""
    net, add = inputs
    cache = tmp_path / "cache"
    key = segment_cache.cache_key(net, [add], 2.0)
    monkeypatch.setattr(segment_cache, "code_digest", lambda: b"another version of the code")
    assert segment_cache.cache_key(net, [add], 2.0) != key
    load_segment_map(net, [add], cache=cache)
    monkeypatch.undo()
    load_segment_map(net, [add], cache=cache)
    assert len(cache_files(cache)) == 2


def _damaged(data: bytes) -> dict[str, bytes]:
    head = len(segment_cache.CACHE_MAGIC) + 2 * 65  # magic, key and checksum lines
    middle = head + (len(data) - head) // 2
    return {
        "empty": b"",
        "truncated": data[: len(data) // 2],
        "flipped byte": data[:middle] + bytes([data[middle] ^ 0xFF]) + data[middle + 1 :],
        "garbage": b"\x00\xff" * 1000,
        "another file's key": data.replace(data[len(segment_cache.CACHE_MAGIC) :][:64], b"0" * 64),
    }


@pytest.mark.parametrize("damage", list(_damaged(b"x" * 400)))
def test_a_damaged_cache_file_is_rebuilt(tmp_path, inputs, damage, caplog):
    net, add = inputs
    cache = tmp_path / "cache"
    built = load_segment_map(net, [add], cache=cache)
    (path,) = cache_files(cache)
    good = path.read_bytes()
    path.write_bytes(_damaged(good)[damage])
    with caplog.at_level(logging.WARNING, logger="dcpp_sumo.network.segments"):
        again = load_segment_map(net, [add], cache=cache)
    assert_same_map(built, again)
    assert "rebuilt" in caplog.text
    assert path.read_bytes() == good  # written anew


def test_a_cache_file_never_runs_code(tmp_path, inputs):
    """A file with the right key and checksum whose payload names a callable (what a pickle of
    an object does) is refused: the cache holds plain data only."""
    net, add = inputs
    cache = tmp_path / "cache"
    built = load_segment_map(net, [add], cache=cache)
    (path,) = cache_files(cache)
    key = segment_cache.cache_key(net, [add], segments.DEFAULT_OFF_ROAD_WIDTH)

    class Boom:
        def __reduce__(self):
            return (pytest.fail, ("the cache file ran code",))

    payload = pickle.dumps({"fields": Boom()})
    digest = hashlib.sha256(payload).hexdigest()
    path.write_bytes(segment_cache.CACHE_MAGIC + f"{key}\n{digest}\n".encode() + payload)
    with pytest.raises(pickle.UnpicklingError, match="not plain data"):
        segment_cache.decode_segment_map(path.read_bytes(), key, str(net))
    assert_same_map(built, load_segment_map(net, [add], cache=cache))


def test_an_unwritable_cache_is_only_a_warning(tmp_path, inputs, caplog):
    net, add = inputs
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("a file where the cache folder would be")
    with caplog.at_level(logging.WARNING, logger="dcpp_sumo.network.segments"):
        got = load_segment_map(net, [add], cache=blocker / "cache")
    assert_same_map(load_segment_map(net, [add]), got)
    assert "not cached" in caplog.text


def test_bad_inputs_raise_as_without_a_cache(tmp_path, inputs):
    net, _ = inputs
    cache = tmp_path / "cache"
    with pytest.raises(NetworkFileError, match="not found"):
        load_segment_map(tmp_path / "missing.net.xml", [], cache=cache)
    net.write_text("<net><edge id='E'")
    with pytest.raises(NetworkFileError):
        load_segment_map(net, [], cache=cache)
    assert not cache_files(cache)


@pytest.mark.parametrize(
    ("net", "additional"),
    [
        ("Doerpfeldstr/net.net.xml.gz", []),
        ("TAVF-Hamburg/network.net.xml.gz", ["busStops.add.xml"]),
    ],
)
def test_real_city_maps_round_trip(tmp_path, net, additional):
    path = shared_network(net)
    extra = [path.parent / a for a in additional]
    built = load_segment_map(path, extra)
    load_segment_map(path, extra, cache=tmp_path)
    assert_same_map(built, load_segment_map(path, extra, cache=tmp_path))
