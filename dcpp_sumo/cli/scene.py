"""The static scene a network or planning command names: its segment map, the files it reads,
locations (``LANE[:POS]``) and obstacle boxes (``LANE:POS[:LENGTH[:WIDTH]]``) on its lanes."""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Sequence
from pathlib import Path

from dcpp_sumo.errors import InputError


def load_map(args: argparse.Namespace):
    """The segment map of ``--net``, ``--additional`` and ``--off-road-width`` [m] (through
    the segment-map cache)."""
    from dcpp_sumo.network.segments import load_segment_map
    from dcpp_sumo.resources import segment_cache

    if not 0 <= args.off_road_width < math.inf:  # also rejects nan
        raise InputError(f"--off-road-width: must be a number >= 0, got {args.off_road_width:g}")
    return load_segment_map(
        args.net, args.additional, off_road_width=args.off_road_width, cache=segment_cache()
    )


def prepare_profile(segment_map, profile) -> None:
    """What ``segment_map`` and ``profile`` make of Phase I, before the clock: from the disk
    cache (``dcpp.profile_cache``) or built and stored there."""
    from dcpp_sumo.dcpp import profile_cache
    from dcpp_sumo.resources import profile_cache as folder

    profile_cache.prepare(segment_map, profile, folder())


def inputs(args: argparse.Namespace) -> list[Path]:
    """The files a network or planning command reads (``--force`` never replaces them)."""
    given = [getattr(args, "net", None), getattr(args, "odd", None)]
    return [p for p in (*given, *getattr(args, "additional", [])) if p is not None]


_NUMBER = re.compile(r"^-?\d+(\.\d*)?$")  # float() would take "12_0", a lane id


def split_numbers(text: str, most: int) -> tuple[str, list[float]]:
    """Split up to ``most`` trailing ``:NUMBER`` parts off ``text`` (lane ids may hold ':')."""
    parts = text.split(":")
    numbers: list[float] = []
    while len(parts) > 1 and len(numbers) < most and _NUMBER.match(parts[-1]):
        numbers.insert(0, float(parts.pop()))
    return ":".join(parts), numbers


def obstacle_box(text: str, with_width: bool = True) -> tuple[str, float, float, float | None]:
    """``LANE:POS[:LENGTH[:WIDTH]]`` → (lane, front position [m], length [m], width [m]).

    Length 5 m when omitted; width None (the lane's width less 0.4 m, at most 2 m). Without
    ``with_width`` only ``LANE:POS[:LENGTH]`` is accepted.
    """
    form = "LANE:POS[:LENGTH[:WIDTH]]" if with_width else "LANE:POS[:LENGTH]"
    lane, numbers = split_numbers(text, 3 if with_width else 2)
    if not numbers or not lane:
        raise InputError(f"--obstacle {text!r}: expected {form}")
    length = numbers[1] if len(numbers) >= 2 else 5.0
    width = numbers[2] if len(numbers) == 3 else None
    if length <= 0 or (width is not None and width <= 0):
        raise InputError(f"--obstacle {text!r}: length and width must be > 0 m")
    return lane, numbers[0], length, width


def obstacle_spec(text: str) -> tuple[str, float, float]:
    """``LANE:POS[:LENGTH]`` → (lane, front position [m], length [m], default 5)."""
    lane, pos, length, _ = obstacle_box(text, with_width=False)
    return lane, pos, length


def lane_obstacles(segment_map, specs: Sequence[str], with_width: bool) -> list:
    """The obstacles of ``--obstacle`` specs on the lanes of ``segment_map``."""
    from dcpp_sumo.dcpp import drivable

    obstacles = []
    for spec in specs:
        lane, pos, length, width = obstacle_box(spec, with_width)
        obstacles.append(drivable.lane_obstacle(segment_map, lane, pos, length, width))
    return obstacles


def target_past_obstacle(segment_map, spec: str, distance: float):
    """``distance`` [m] past the front of obstacle ``spec``, straight ahead from its lane."""
    from dcpp_sumo.dcpp import routing

    lane, pos, _, _ = obstacle_box(spec)
    ahead = routing.straight_ahead(segment_map, lane, pos + distance + 1.0)
    return routing.target_past(segment_map, ahead, lane, pos, distance)


def resolve(segment_map, text: str, option: str, default_pos: float | None):
    """``LANE[:POS]`` of ``option`` → a Location; POS [m] ``default_pos`` when omitted (None:
    the lane's end)."""
    from dcpp_sumo.dcpp.routing import Location

    lane, numbers = split_numbers(text, 1)
    pos = numbers[0] if numbers else None
    if lane not in segment_map.segments:
        raise InputError(f"{option} {text!r}: {lane!r} is not a segment of {segment_map.source}")
    length = segment_map[lane].length
    pos = (length if default_pos is None else default_pos) if pos is None else pos
    if not 0.0 <= pos <= length + 1e-6:
        raise InputError(f"{option} {text!r}: position {pos:g} m outside 0..{length:g} m")
    return Location(lane, pos)


def positive(option: str, value: float) -> float:
    """``value`` of ``option``, checked to be a finite number > 0."""
    if not 0.0 < value < math.inf:  # also rejects nan
        raise InputError(f"{option}: must be a number > 0, got {value:g}")
    return value
