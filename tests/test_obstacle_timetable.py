"""When obstacles appear and pull out (run.setup.ObstacleTimetable), against a scripted
session: a parked car appears only where nobody is and leaves only when nobody is beside it."""

from __future__ import annotations

from dataclasses import dataclass, field

from dcpp_sumo.cosim.session import VehicleState
from dcpp_sumo.network.segments import load_segment_map
from dcpp_sumo.run.setup import ObstacleTimetable
from dcpp_sumo.study.scenario_values import ObstacleSpec
from tests.conftest import NETWORKS

NET = NETWORKS / "grid_town" / "net.net.xml"


@dataclass
class Session:
    """Vehicles where the test puts them; records insertions and resumes."""

    vehicles: dict[str, VehicleState] = field(default_factory=dict)
    inserted: list[tuple[str, float]] = field(default_factory=list)
    resumed: list[str] = field(default_factory=list)

    def neighbours(self, at, radius, exclude=()):
        return [v for k, v in self.vehicles.items() if k not in exclude]

    def persons(self, at, radius):
        return []

    def observed(self, vid):
        return self.vehicles.get(vid)

    def add_vehicle(self, vid, edges, depart, vtype, depart_pos="base", depart_lane="best"):
        self.inserted.append((vid, depart))

    def park(self, vid, lane, pos, duration):
        pass

    def resume(self, vid):
        self.resumed.append(vid)


def test_obstacles_appear_and_pull_out_only_with_room():
    segment_map = load_segment_map(NET)
    seg = segment_map["A2B2_1"]
    front = seg.centerline.interpolate(60.0)
    o = ObstacleSpec("p", "A2B2_1", 60.0, 4.6, 1.9, 10.0, 30.0, "parked_vehicle", process=0)
    # a car driving over the place at 10 s (front 2 m past the obstacle's front)
    session = Session({"car": VehicleState("car", "A2B2_1", 62.0, 8.0, front.x + 2.0, front.y,
                                           90.0, 5.0, 1.8)})  # fmt: skip
    table = ObstacleTimetable(session, segment_map, [o], {"p": 30.0}, end=900.0)
    table.step(10.0)
    assert session.inserted == [] and table.pending  # not under the car
    # nor 6 m ahead of a car coming its way (it could not stop for it)
    session.vehicles["car"] = VehicleState("car", "A2B2_1", 49.0, 8.0, front.x - 11.0, front.y,
                                           90.0, 5.0, 1.8)  # fmt: skip
    table.step(10.1)
    assert session.inserted == []
    session.vehicles["car"] = VehicleState("car", "A2B2_1", 49.0, 0.0, front.x - 11.0, front.y,
                                           90.0, 5.0, 1.8)  # fmt: skip
    table.step(10.5)  # standing there, it is no danger
    assert session.inserted == [("p", 10.5)] and not table.pending
    table.placed("p", 10.6)  # the loop saw it enter
    # the obstacle stands; at 40.6 s its time is over but a car passes beside it, 0.5 m away
    stands = VehicleState("p", "A2B2_1", 60.0, 0.0, front.x, front.y, 90.0, 4.6, 1.9)
    beside = VehicleState("av", "B2A2_1", 0.0, 3.0, front.x, front.y + 2.4, 90.0, 5.0, 1.8)
    session.vehicles.update(p=stands, av=beside)
    assert table.step(40.0) == [] and session.resumed == []  # not yet its time
    assert table.step(40.6) == [] and session.resumed == []  # its time, but no room
    session.vehicles.pop("av")
    assert table.step(41.0) == ["p"] and session.resumed == ["p"]
    assert table.step(41.5) == []  # once
