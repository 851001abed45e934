"""The cache of net records (``read_net(..., cache=DIR)``, what scenario validation reads): a
record from the cache is the record read from the file, and whatever changes or damages the
net or the cache file gives a record read again, never a stale one or a crash."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest

from dcpp_sumo.errors import NetworkFileError
from dcpp_sumo.network import sumo_reader
from dcpp_sumo.network.sumo_reader import NetRecord, read_net
from tests.conftest import shared_network


def _same(x, y) -> bool:
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return (
            isinstance(x, np.ndarray)
            and isinstance(y, np.ndarray)
            and x.dtype == y.dtype
            and x.shape == y.shape
            and np.array_equal(x, y)
        )
    if dataclasses.is_dataclass(x):
        return type(x) is type(y) and all(
            _same(getattr(x, f.name), getattr(y, f.name)) for f in dataclasses.fields(x)
        )
    if isinstance(x, dict):
        return (
            isinstance(y, dict) and list(x) == list(y) and all(_same(v, y[k]) for k, v in x.items())
        )
    if isinstance(x, tuple):
        return type(y) is tuple and len(x) == len(y) and all(map(_same, x, y))
    return type(x) is type(y) and x == y


def assert_same_net(a: NetRecord, b: NetRecord) -> None:
    for f in dataclasses.fields(NetRecord):
        assert _same(getattr(a, f.name), getattr(b, f.name)), f.name


def cache_files(folder):
    return sorted(folder.glob("*.net"))


@pytest.fixture
def net(tmp_path, tiny_net):
    copy = tmp_path / "tiny.net.xml"
    copy.write_bytes(tiny_net.read_bytes())
    return copy


def test_a_cached_record_is_the_read_record(tmp_path, net):
    cache = tmp_path / "cache"
    read = read_net(net)
    first = read_net(net, cache=cache)  # read and stored
    assert len(cache_files(cache)) == 1
    again = read_net(net, cache=cache)  # from the file
    assert_same_net(read, first)
    assert_same_net(read, again)
    lane = next(iter(again.lanes.values()))
    assert lane.shape.flags.writeable  # arrays as the reader makes them


def test_the_path_is_the_net_asked_for_and_changes_rebuild(tmp_path, net):
    cache = tmp_path / "cache"
    read_net(net, cache=cache)
    copy = tmp_path / "elsewhere.net.xml"
    copy.write_bytes(net.read_bytes())
    assert read_net(copy, cache=cache).path == str(copy)
    net.write_text(net.read_text().replace('speed="13.89"', 'speed="8.33"'))
    assert_same_net(read_net(net), read_net(net, cache=cache))
    assert len(cache_files(cache)) == 3  # the file is named after the net: tiny twice


def test_changed_code_rebuilds(tmp_path, net, monkeypatch):
    cache = tmp_path / "cache"
    read_net(net, cache=cache)
    monkeypatch.setattr(sumo_reader, "code_digest", lambda: b"another version of the reader")
    read_net(net, cache=cache)
    assert len(cache_files(cache)) == 2


@pytest.mark.parametrize("damage", ["empty", "truncated", "flipped byte", "garbage"])
def test_a_damaged_cache_file_is_rebuilt(tmp_path, net, damage, caplog):
    cache = tmp_path / "cache"
    read = read_net(net, cache=cache)
    (path,) = cache_files(cache)
    good = path.read_bytes()
    middle = len(good) - 40
    path.write_bytes(
        {
            "empty": b"",
            "truncated": good[: len(good) // 2],
            "flipped byte": good[:middle] + bytes([good[middle] ^ 0xFF]) + good[middle + 1 :],
            "garbage": b"\x00\xff" * 1000,
        }[damage]
    )
    with caplog.at_level(logging.WARNING, logger="dcpp_sumo.network.sumo_reader"):
        assert_same_net(read, read_net(net, cache=cache))
    assert "rebuilt" in caplog.text
    assert path.read_bytes() == good


def test_bad_nets_raise_as_without_a_cache(tmp_path, net):
    cache = tmp_path / "cache"
    with pytest.raises(NetworkFileError, match="not found"):
        read_net(tmp_path / "missing.net.xml", cache=cache)
    net.write_text("<net><edge id='E'")
    with pytest.raises(NetworkFileError, match="malformed"):
        read_net(net, cache=cache)
    assert not cache_files(cache)


def test_a_real_city_net_round_trips(tmp_path):
    path = shared_network("Doerpfeldstr/net.net.xml.gz")
    read = read_net(path)
    read_net(path, cache=tmp_path)
    assert_same_net(read, read_net(path, cache=tmp_path))
