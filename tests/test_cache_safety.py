"""The disk caches as a hostile or careless user leaves them (docs/guarantees.md, "Disk
caches"): an entry edited with its checksum recomputed, an empty or truncated demand entry,
an entry too large to read, a cache folder others may write or own, a read-only one, and
cached demand that named the run folder that made it. Each gives the value the inputs make,
with one warning, never a stale value, a failed run or an unbounded read."""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import os
import re
import shutil
import stat
import threading
import time
import tracemalloc
from pathlib import Path
from types import MappingProxyType

import pytest

from dcpp_sumo import cache as cache_mod
from dcpp_sumo.network import segment_cache, segments, sumo_reader
from dcpp_sumo.network.prepare import has_opposites, prepared_net
from dcpp_sumo.network.segments import load_segment_map
from dcpp_sumo.network.sumo_reader import read_net
from dcpp_sumo.run import demand
from dcpp_sumo.study.scenario_values import RandomTrips
from tests.conftest import NETWORKS

TWO_WAY = NETWORKS / "two_way_single" / "net.net.xml"
TRIPS = RandomTrips(period=4.0, end=120.0, fringe_factor=1.0, min_distance=0.0, begin=0.0)
LIMIT = 256 * 2**20
"""The documented limit of a net record or segment map entry [bytes]."""
SEAL = re.compile(rb"\n<!-- dcpp_sumo-cache .* -->\n\Z")


def entries(folder: Path, pattern: str) -> list[Path]:
    return sorted(p for p in folder.glob(pattern) if not p.name.startswith("."))


def forged(entry: bytes, payload: bytes) -> bytes:
    """``payload`` in place of the entry's, with the entry's seal (if it has one) stating the
    new size and a SHA-256 recomputed over it: what a user who read the file layout but not
    the folder's secret can write."""
    seal = SEAL.search(entry)
    if seal is None:
        return payload
    words = seal.group().split()
    words[5] = str(len(payload)).encode()
    words[6] = hashlib.sha256(payload).hexdigest().encode()
    return payload + b"\n" + b" ".join(words) + b"\n"


def payload_of(entry: bytes) -> bytes:
    seal = SEAL.search(entry)
    return entry if seal is None else entry[: seal.start()]


def warnings(caplog, word: str) -> list[str]:
    return [
        r.getMessage()
        for r in caplog.records
        if r.levelno >= logging.WARNING and word in r.getMessage()
    ]


@pytest.fixture
def net(tmp_path):
    copy = tmp_path / "two_way.net.xml"
    shutil.copyfile(TWO_WAY, copy)
    return copy


def test_an_edited_map_with_its_checksum_recomputed_is_detected(tmp_path, net, caplog):
    """The opposite lanes removed from a cached map (its inner checksum and the seal's
    recomputed) would change every candidate and traffic figure: the edit is detected."""
    cache = tmp_path / "cache"
    built = load_segment_map(net, cache=cache)
    assert built.opposite  # the net pairs opposite lanes
    (path,) = entries(cache, "*.segments")
    key = segment_cache.cache_key(net, [], segments.DEFAULT_OFF_ROAD_WIDTH)
    good = path.read_bytes()
    original = segment_cache.decode_segment_map(payload_of(good), key, str(net))
    edited = dataclasses.replace(original, opposite=MappingProxyType({}))
    path.write_bytes(forged(good, segment_cache.encode_segment_map(edited, key)))
    with caplog.at_level(logging.WARNING):
        again = load_segment_map(net, cache=cache)
    assert dict(again.opposite) == dict(built.opposite)
    assert len(warnings(caplog, "rebuilt")) == 1
    assert path.read_bytes() == good  # the entry made again


@pytest.mark.parametrize("damage", ["opposites removed", "truncated"])
def test_an_edited_or_truncated_prepared_net_is_rebuilt(tmp_path, net, damage, caplog):
    cache = tmp_path / "cache"
    first = prepared_net(net, cache)
    good = first.read_bytes()
    payload = payload_of(good)
    if damage == "truncated":
        first.write_bytes(good[: len(good) // 2])
    else:
        cut = re.sub(rb"\s*<neigh [^>]*/>", b"", payload)
        assert cut != payload
        first.write_bytes(forged(good, cut))
    with caplog.at_level(logging.WARNING):
        again = prepared_net(net, cache)
    assert has_opposites(again)
    assert load_segment_map(again).opposite  # a complete net SUMO and the reader accept
    assert len(warnings(caplog, "rebuilt")) == 1


def make_demand(net: Path, seed: int, folder: Path, cache: Path) -> Path:
    """The demand of a run folder ``folder`` (made first, as a run does)."""
    folder.mkdir(parents=True, exist_ok=True)
    return demand.random_trips(net, TRIPS, seed, folder / "demand.rou.xml", "passenger", cache)


def _vehicles(path: Path) -> int:
    return path.read_text().count("<vehicle ")


def _body(path: Path) -> bytes:
    """The routes of a route file (without SUMO's header comment: it has the time of day)."""
    data = path.read_bytes()
    return data[data.index(b"<routes ") :]


@pytest.mark.parametrize("damage", ["empty routes", "truncated", "garbage"])
def test_a_damaged_demand_entry_is_rebuilt(tmp_path, net, damage, caplog):
    """An empty ``<routes/>`` would be a run without background traffic reported as resolved;
    a truncated file would fail every later run."""
    cache = tmp_path / "cache"
    first = make_demand(net, 7, tmp_path / "a", cache)
    assert _vehicles(first) > 5
    (path,) = entries(cache, "*.rou.xml")
    good = path.read_bytes()
    path.write_bytes(
        {
            "empty routes": forged(good, b"<routes/>\n"),
            "truncated": good[: len(good) // 2],
            "garbage": b"\x00\xff" * 500,
        }[damage]
    )
    with caplog.at_level(logging.WARNING):
        again = make_demand(net, 7, tmp_path / "b", cache)
    assert _body(again) == _body(first)
    assert len(warnings(caplog, "rebuilt")) == 1


def test_an_oversize_entry_is_not_read_whole(tmp_path, net, caplog):
    """An entry above the documented limit is damaged and never read: a 2 GiB entry would
    need 4 GB of memory."""
    cache = tmp_path / "cache"
    record = read_net(net, cache=cache)
    (path,) = entries(cache, "*.net")
    os.truncate(path, LIMIT + 2**20)  # sparse: no disk space used
    tracemalloc.start()
    try:
        with caplog.at_level(logging.WARNING):
            again = read_net(net, cache=cache)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20
    assert list(again.lanes) == list(record.lanes)
    assert len(warnings(caplog, "larger than")) == 1
    assert path.stat().st_size < 2**20  # made again
    assert sumo_reader.MAX_CACHED_BYTES == LIMIT


def test_a_cache_folder_others_may_write_is_refused(tmp_path, net, caplog):
    """As ssh refuses a key in a folder others may write: they could plant any entry."""
    cache = tmp_path / "cache"
    cache.mkdir()
    cache.chmod(0o777)
    with caplog.at_level(logging.WARNING):
        maps = [load_segment_map(net, cache=cache) for _ in range(2)]
        records = [read_net(net, cache=cache) for _ in range(2)]
    assert dict(maps[1].opposite) == dict(load_segment_map(net).opposite)
    assert list(records[1].lanes) == list(read_net(net).lanes)
    assert not list(cache.iterdir())  # nothing read, nothing written
    assert len(warnings(caplog, "writable by other users")) == 1


@pytest.mark.skipif(os.geteuid() != 0, reason="giving a folder to another user needs root")
def test_a_cache_folder_of_another_user_is_refused(tmp_path, net, caplog):
    cache = tmp_path / "cache"
    built = load_segment_map(net, cache=cache)  # a good entry, then the folder changes hands
    (path,) = entries(cache, "*.segments")
    key = segment_cache.cache_key(net, [], segments.DEFAULT_OFF_ROAD_WIDTH)
    original = segment_cache.decode_segment_map(payload_of(path.read_bytes()), key, str(net))
    edited = dataclasses.replace(original, opposite=MappingProxyType({}))
    path.write_bytes(forged(path.read_bytes(), segment_cache.encode_segment_map(edited, key)))
    for p in [cache, *cache.iterdir()]:
        os.chown(p, 65534, 65534)
    before = sorted(p.name for p in cache.iterdir())
    with caplog.at_level(logging.WARNING):
        again = [load_segment_map(net, cache=cache) for _ in range(2)]
    assert dict(again[1].opposite) == dict(built.opposite)
    assert sorted(p.name for p in cache.iterdir()) == before
    assert len(warnings(caplog, "owned by another user")) == 1


def test_a_read_only_cache_folder_means_no_caching_and_one_warning(tmp_path, net, caplog):
    cache = tmp_path / "cache"
    cache.mkdir()
    cache.chmod(0o555)
    try:
        with caplog.at_level(logging.WARNING):
            outs = [make_demand(net, 7, tmp_path / f"r{i}", cache) for i in range(2)]
        assert _vehicles(outs[0]) > 5 and _body(outs[0]) == _body(outs[1])
        assert not list(cache.iterdir())
        with caplog.at_level(logging.WARNING):
            prepared = [prepared_net(net, cache, tmp_path / f"p{i}") for i in range(2)]
        assert all(has_opposites(p) and not p.is_relative_to(cache) for p in prepared)
        assert not list(cache.iterdir())
        assert len(warnings(caplog, "read-only")) == 1
        with caplog.at_level(logging.WARNING):  # one below it: not even made
            assert make_demand(net, 7, tmp_path / "r3", cache / "demand").is_file()
        assert not list(cache.iterdir())
    finally:
        cache.chmod(0o755)


def _header(path: Path) -> str:
    return path.read_bytes()[:65536].decode("utf-8", "replace")


def test_cached_demand_names_no_run_folder(tmp_path, net):
    """Item 17: the demand a run copies from the cache names no (temporary) run folder, on a
    fresh cache, from the cache a second time, and when two runs build it at the same time."""
    cache = tmp_path / "cache"
    built = []

    def run(name: str, seed: int) -> None:
        built.append(make_demand(net, seed, tmp_path / f".case.{name}.tmp" / "baseline", cache))

    run("fresh", 1)
    run("again", 1)
    racing = [threading.Thread(target=run, args=(f"race{i}", 2)) for i in range(2)]
    for t in racing:
        t.start()
    for t in racing:
        t.join()
    assert len(built) == 4
    files = [*built, *(p.with_name("demand.trips.xml") for p in built),
             *entries(cache, "*.xml")]  # fmt: skip
    for path in files:
        head = _header(path)
        assert ".tmp" not in head and str(tmp_path) not in head, path
    assert built[0].read_bytes() == built[1].read_bytes()  # the second one from the cache
    assert _body(built[2]) == _body(built[3])


# --- the cache folder and its entries, through dcpp_sumo.cache.Cache ---------------------

KEY = "ab" * 32


def store(folder: Path, max_bytes: int = 1000) -> cache_mod.Cache:
    return cache_mod.Cache(folder, "test-kind", max_bytes, logging.getLogger("test_cache"))


def test_a_new_cache_folder_is_private_and_entries_round_trip(tmp_path):
    folder = tmp_path / "made" / "cache"
    store(folder).put_bytes("value.bin", KEY, b"payload")
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert stat.S_IMODE((folder / cache_mod.SECRET_NAME).stat().st_mode) == 0o600
    assert store(folder).get_bytes("value.bin", KEY) == b"payload"
    assert store(folder).get_bytes("value.bin", "cd" * 32) is None  # made from other inputs


def test_a_folder_below_one_others_may_write_is_refused(tmp_path, caplog):
    """Others could rename the cache folder away and put their own in its place."""
    open_parent = tmp_path / "shared"
    open_parent.mkdir()
    open_parent.chmod(0o777)  # without the sticky bit
    with caplog.at_level(logging.WARNING):
        assert not store(open_parent / "cache").usable
        assert not store(open_parent / "cache" / "below").usable
    assert len(warnings(caplog, "writable by other users")) == 1  # for both
    assert not list(open_parent.iterdir())  # nothing made in it
    open_parent.chmod(0o1777)  # as /tmp: others cannot rename what is yours
    assert store(open_parent / "cache2").usable


def test_an_entry_copied_from_another_folder_does_not_verify(tmp_path, caplog):
    store(tmp_path / "a").put_bytes("value.bin", KEY, b"payload")
    store(tmp_path / "b").put_bytes("value.bin", KEY, b"other")
    shutil.copyfile(tmp_path / "a" / "value.bin", tmp_path / "b" / "value.bin")
    with caplog.at_level(logging.WARNING):
        assert store(tmp_path / "b").get_bytes("value.bin", KEY) is None
    assert len(warnings(caplog, "does not verify")) == 1


def test_a_value_above_the_limit_is_not_cached(tmp_path, caplog):
    with caplog.at_level(logging.WARNING):
        store(tmp_path, max_bytes=10).put_bytes("value.bin", KEY, b"x" * 11)
    assert not (tmp_path / "value.bin").exists()
    assert len(warnings(caplog, "larger than")) == 1


def test_temporaries_of_killed_writers_are_removed_after_a_day(tmp_path):
    folder = tmp_path / "cache"
    store(folder).put_bytes("value.bin", KEY, b"payload")
    old_file, new_file = folder / ".value.bin.x1.part", folder / ".value.bin.x2.part"
    old_dir = folder / ".build-old"
    old_dir.mkdir()
    (old_dir / "demand.rou.xml").write_text("<routes/>")
    for path in (old_file, new_file):
        path.write_bytes(b"half an entry")
    day_ago = time.time() - cache_mod.STALE_AFTER_S - 60
    for path in (old_file, old_dir):
        os.utime(path, (day_ago, day_ago))
    store(folder).put_bytes("other.bin", KEY, b"payload")
    assert not old_file.exists() and not old_dir.exists()
    assert new_file.exists()  # a writer may be at work on it
