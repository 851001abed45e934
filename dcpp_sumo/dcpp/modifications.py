"""The ODD modifications along a real path (pure: shapely and numpy): the metres of each O+
area its footprint uses, its crossings of solid lines, its metres in the oncoming lane, the
time on each at its speed cap, and whether it keeps the profile's lateral clearance there."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np
import shapely
from shapely.geometry import LineString, box

from dcpp_sumo.dcpp import oncoming, routing
from dcpp_sumo.dcpp.drivable import DrivableArea
from dcpp_sumo.dcpp.odd import AREA_PARAMETERS, OddProfile
from dcpp_sumo.dcpp.routing import Route

TOUCH_AREA = 0.01
"""A footprint overlapping an area by more than this [m²] uses it."""


def odd_modifications(
    area: DrivableArea, route: Route, poses: np.ndarray, prints: np.ndarray, ds: np.ndarray
) -> tuple[tuple[routing.OddModification, ...], dict[str, np.ndarray]]:
    """The O+ parameters the footprint (``prints``, one per pose) really uses, sorted by name:
    metres on each area, crossings of lines; and parameter → the poses on it (areas and the
    oncoming lane). ``ds``: the length [m] of the step from each pose to the next."""
    m = area.segment_map
    window = box(*shapely.total_bounds(prints))
    near = [s for s in m.query(window) if area.usable(s.id)]
    own = [m[s] for s in route.segments]
    own_union = shapely.union_all([s.polygon for s in own])
    out, on = [], {}
    names = [p for p in AREA_PARAMETERS if area.profile.allows(p)]
    names += sorted({p for s in near for p in area.params[s.id] if p.startswith("zone:")})
    for name in names:
        # where the route's own segments overlap another area, the space counts as theirs
        mine = [s.polygon for s in own if name in area.params.get(s.id, ())]
        others = [s.polygon for s in near if name in area.params[s.id]]
        if not others:
            continue
        region = shapely.union_all(
            [*mine, shapely.difference(shapely.union_all(others), own_union)]
        )
        if region.is_empty:
            continue
        touched = _touched(prints, region)
        if touched.any():
            out.append(routing.OddModification(name, round(float(ds[touched].sum()), 2), 0))
            on[name] = touched
    centre = LineString(poses[:, :2])
    solid = [s.left for s in near if s.id in m.left and not m.left[s.id].can_change]
    crossings = sum(
        len(getattr(centre.intersection(line), "geoms", [None]))
        for line in solid
        if centre.intersects(line)
    )
    if crossings:
        out.append(routing.OddModification("solid_line", 0.0, crossings))
    metres, entries, against = oncoming.oncoming_metres(m, poses, near)
    if entries:
        out.append(routing.OddModification("opposite_lane", round(metres, 2), entries))
        on["opposite_lane"] = against
    mods = tuple(sorted((_timed(area.profile, mod) for mod in out), key=lambda x: x.parameter))
    return mods, on


def too_close(profile: OddProfile, on: Mapping[str, np.ndarray],
              distance: np.ndarray | None) -> str:  # fmt: skip
    """Why a path does not keep an O+ parameter's ``lateral_clearance`` [m] from the road users
    (pedestrians on a sidewalk, cyclists on a bike lane, standing vehicles: not the obstacles
    it bypasses) on the poses where it uses it (``on``: parameter → poses; ``distance``: per
    pose, to the nearest road user [m]; None: nobody around); "" when it keeps them all."""
    if distance is None:
        return ""
    for name, poses in on.items():
        param = profile.parameters.get(name)
        need = param.lateral_clearance if param is not None else None
        near = float(distance[poses].min()) if poses.any() else None
        if need and near is not None and near < need:
            return f"{name}: {near:.2f} m from a road user, needs {need:g} m"
    return ""


def _touched(prints: np.ndarray, region) -> np.ndarray:
    """Per footprint: it overlaps ``region`` by more than :data:`TOUCH_AREA` [m²]. Only the
    footprints on the region's edge need the overlap's area."""
    shapely.prepare(region)
    touched = shapely.intersects(prints, region)
    edge = np.flatnonzero(touched & ~shapely.contains_properly(region, prints))
    if len(edge):
        touched[edge] = shapely.area(shapely.intersection(prints[edge], region)) > TOUCH_AREA
    return touched


def _timed(profile: OddProfile, mod: routing.OddModification) -> routing.OddModification:
    """Add the time [s] spent on the parameter (or zone) at its speed cap."""
    cap = profile.speed_cap(mod.parameter)
    if cap is None or mod.length_m <= 0:
        return mod
    return replace(mod, duration_s=round(mod.length_m / cap, 2))
