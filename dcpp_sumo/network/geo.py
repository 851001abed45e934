"""Net XY [m] ↔ lon/lat [deg] through the net's ``<location>`` and pyproj."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pyproj

from dcpp_sumo.errors import InputError
from dcpp_sumo.network.sumo_reader import GeoReference


@dataclass(frozen=True)
class NetProjection:
    """SUMO's convention: net XY = projected XY + ``netOffset``."""

    location: GeoReference

    @cached_property
    def _forward(self) -> pyproj.Transformer:
        return pyproj.Transformer.from_crs(
            pyproj.CRS.from_user_input(self.location.proj), "EPSG:4326", always_xy=True
        )

    @cached_property
    def _inverse(self) -> pyproj.Transformer:
        return pyproj.Transformer.from_crs(
            "EPSG:4326", pyproj.CRS.from_user_input(self.location.proj), always_xy=True
        )

    def to_lonlat(self, xy: np.ndarray) -> np.ndarray:
        """Net XY (N, 2) [m] to lon/lat (N, 2) [deg]."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        ox, oy = self.location.net_offset
        lon, lat = self._forward.transform(xy[:, 0] - ox, xy[:, 1] - oy)
        return np.column_stack([lon, lat])

    def from_lonlat(self, lonlat: np.ndarray) -> np.ndarray:
        """Lon/lat (N, 2) [deg] to net XY (N, 2) [m]."""
        ll = np.atleast_2d(np.asarray(lonlat, dtype=float))
        ox, oy = self.location.net_offset
        x, y = self._inverse.transform(ll[:, 0], ll[:, 1])
        return np.column_stack([np.asarray(x) + ox, np.asarray(y) + oy])


def projection_of(location: GeoReference, source: str = "") -> NetProjection | None:
    """The projection of a net, or None when the net has none (``projParameter="!"``)."""
    if location.proj is None:
        return None
    try:
        pyproj.CRS.from_user_input(location.proj)
    except pyproj.exceptions.CRSError as exc:
        raise InputError(f"{source}: location projParameter: not a PROJ string ({exc})") from exc
    return NetProjection(location)
