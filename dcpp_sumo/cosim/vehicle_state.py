"""A vehicle as SUMO reported it in the last step (:class:`VehicleState`), in SUMO's conventions
(front bumper, degrees clockwise from north) with the project's (centre, yaw) derived."""

from __future__ import annotations

import math
from dataclasses import dataclass

from shapely.geometry import Polygon


@dataclass(frozen=True)
class VehicleState:
    """A vehicle as SUMO reports it; ``x, y`` front bumper [m], ``angle`` SUMO degrees."""

    id: str
    lane: str
    pos: float  # [m] along the lane (front bumper)
    speed: float  # [m/s]
    x: float
    y: float
    angle: float
    length: float
    width: float

    @property
    def yaw(self) -> float:
        """Heading [rad, CCW from +x]."""
        return math.radians(90.0 - self.angle)

    @property
    def centre(self) -> tuple[float, float]:
        """Geometric centre [m]."""
        return (self.x - self.length / 2.0 * math.cos(self.yaw),
                self.y - self.length / 2.0 * math.sin(self.yaw))  # fmt: skip

    def footprint(self) -> Polygon:
        """The rectangle the vehicle covers [m]."""
        cx, cy = self.centre
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hl, hw = self.length / 2.0, self.width / 2.0
        corners = [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
        return Polygon([(cx + c * a - s * b, cy + s * a + c * b) for a, b in corners])
