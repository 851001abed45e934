"""SUMO set-up of one run: the net, the demand files, the command line, the vehicle types,
the replay configuration (``sumo.sumocfg``, ``replay.rou.xml``), the control centre and the
fleet of automated vehicles; the caches under ``$DCPP_SUMO_CACHE``."""

from __future__ import annotations

import logging
import math
import os
import subprocess
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from dcpp_sumo.cosim.ego import AV_CLASS
from dcpp_sumo.cosim.fleet import Fleet
from dcpp_sumo.cosim.session import SumoSession, sumo_command
from dcpp_sumo.dcpp.drivable import default_width, lane_obstacle
from dcpp_sumo.errors import DcppError, InputError, ToolError
from dcpp_sumo.fileio import write_text
from dcpp_sumo.network.netconvert import sumo_binary
from dcpp_sumo.network.prepare import prepared_net
from dcpp_sumo.network.segments import SegmentMap
from dcpp_sumo.operators import remote_operator as ro
from dcpp_sumo.operators.control_centre import ControlCentre, Link
from dcpp_sumo.resources import cache_root
from dcpp_sumo.run import demand
from dcpp_sumo.run import folder as runs
from dcpp_sumo.study.fleet import SEAT_NAME
from dcpp_sumo.study.scenario import Scenario
from dcpp_sumo.study.scenario_values import UNTIL_END
from dcpp_sumo.study.strategies import Strategy

log = logging.getLogger(__name__)

AV_TYPE, HUMAN_TYPE = "ego_av", "ego_human"
OBSTACLE_COLOURS = {
    "parked_vehicle": (255, 160, 0, 255),
    "breakdown": (255, 60, 0, 255),
    "construction": (255, 220, 0, 255),
}
"""Obstacle kind (``scenario.OBSTACLE_KINDS``) → colour in sumo-gui; every kind is a standing
vehicle of the obstacle's size on its lane (SUMO's drivers treat it as a stopped vehicle)."""
AV_STANDING_GAP = 12.0
"""The automated ego stops this far [m] behind a standing vehicle: room to manoeuvre."""
SSM_OPTIONS = ["--device.ssm.measures", "TTC DRAC PET", "--device.ssm.thresholds", "3.0 3.0 2.0"]
REPLAY_PREFIX = "replay-"
"""``sumo -c sumo.sumocfg`` writes its outputs with this prefix (the run's own stay intact)."""


def prepared_cache() -> Path:
    """Prepared nets (with opposite lanes) are cached here by content hash."""
    return cache_root() / "prepared"


def demand_cache() -> Path:
    """Generated random trips, by net content, options, seed and class (shared by paired runs)."""
    return cache_root() / "demand"


# --- the run --------------------------------------------------------------------------------


def net_for(scenario: Scenario, folder: Path) -> Path:
    """The net SUMO loads: the scenario's, prepared with opposite lanes when asked (from the
    cache; in the run ``folder``'s ``inputs/`` when the cache cannot hold it)."""
    net = scenario.network.net
    if not scenario.network.prepare:
        return net
    return prepared_net(net, prepared_cache(), folder / runs.INPUTS)


def demand_files(scenario: Scenario, net: Path, folder: Path) -> list[Path]:
    files = list(scenario.demand.route_files)
    if scenario.demand.random_trips is not None:
        out = folder / runs.DEMAND_ROUTES
        seed = scenario.simulation.seed
        demand.random_trips(
            net, scenario.demand.random_trips, seed, out, scenario.odd.vehicle_class,
            cache=demand_cache(),
        )  # fmt: skip
        files.append(out)
    return files


def _edgedata_file(folder: Path) -> Path:
    path = folder / runs.EDGEDATA_ADDITIONAL
    write_text(
        path,
        f'<additional>\n    <edgeData id="edgedata" file="{runs.EDGEDATA}" period="60" '
        'excludeEmpty="true"/>\n</additional>\n',
    )
    return path


def ssm_vehicles(scenario: Scenario, plan: Strategy, routes: Sequence[Path],
                 opposites: bool) -> list[str]:  # fmt: skip
    """The vehicles that carry SUMO's SSM device.

    SUMO 1.28's SSM device crashes SUMO (signal 11) when the vehicle carrying it overtakes
    through the oncoming lane and its look-ahead reaches an edge without an opposite lane
    (docs/runs.md, "SUMO crashes"). So on a net with opposite lanes (``opposites``) only the
    automated ego carries it: SUMO never drives it into the oncoming lane itself
    (``lcOpposite`` 0; ``moveToXY`` maps it onto that lane as onto any other). Elsewhere the
    ego and every vehicle whose route uses an obstacle's edge carry it.
    """
    if opposites:
        return [scenario.ego.id] if plan.automated else []
    edges = {o.edge for o in scenario.obstacles}
    return [scenario.ego.id, *demand.vehicles_using(routes, edges)]


def run_command(scenario: Scenario, net: Path, routes: list[Path], folder: Path,
             ssm: Sequence[str]) -> list[str]:  # fmt: skip
    sim = scenario.simulation
    additional = [*scenario.network.additional, _edgedata_file(folder)]
    cmd = sumo_command(net, routes, additional, sim.seed, sim.step_length, sim.end, folder)
    cmd += ["--scale", f"{scenario.demand.scale:g}", "--tripinfo-output.write-unfinished", "true"]
    if ssm:
        cmd += ["--device.ssm.explicit", ",".join(ssm)]
        cmd += ["--device.ssm.file", str(folder / runs.SSM), *SSM_OPTIONS]
    return [*cmd, "--log", str(folder / runs.SUMO_LOG)]


def vehicle_types(scenario: Scenario, segment_map: SegmentMap) -> dict[str, dict[str, Any]]:
    """Vehicle type id → the parameters the run gives it (copied from SUMO's default type)."""
    vt = scenario.ego.vtype
    size = {"length": vt.length, "width": vt.width, "max_speed": vt.max_speed,
            "accel": vt.accel, "decel": vt.decel}  # fmt: skip
    types = {
        HUMAN_TYPE: {**size, "color": (40, 120, 255, 255)},
        AV_TYPE: {**size, "min_gap": AV_STANDING_GAP, "vclass": AV_CLASS,
                  "color": (255, 0, 255, 255)},
    }  # fmt: skip
    for o in scenario.obstacles:
        width = o.width if o.width is not None else default_width(segment_map[o.lane].width)
        types[f"obstacle_{o.id}"] = {"length": o.length, "width": width,
                                     "color": OBSTACLE_COLOURS[o.kind]}  # fmt: skip
    return types


TYPE_ATTRIBUTES = {"length": "length", "width": "width", "max_speed": "maxSpeed",
                   "accel": "accel", "decel": "decel", "min_gap": "minGap", "vclass": "vClass",
                   "color": "color"}  # fmt: skip
"""A :func:`vehicle_types` parameter → its ``<vType>`` attribute."""


def _vtype(type_id: str, params: Mapping[str, Any], **extra: str) -> ET.Element:
    attrs = {"id": type_id}
    for key, value in params.items():
        if isinstance(value, tuple):
            value = ",".join(str(v) for v in value)
        attrs[TYPE_ATTRIBUTES.get(key, key)] = value if isinstance(value, str) else f"{value:g}"
    return ET.Element("vType", {**attrs, **extra})


def replay_routes(scenario: Scenario, plan: Strategy, types: Mapping[str, Mapping[str, Any]],
                  route: Sequence[str]) -> str:  # fmt: skip
    """``replay.rou.xml``: what the run adds through libsumo, as plain SUMO input: the ego's
    and the obstacles' types, the obstacles (inserted where and when the run inserts them,
    with their stops) and the ego on its route. The automated ego gets the ODD profile's
    vehicle class (the permissions of its own class are set through libsumo) and keeps
    ``lcOpposite="0"``; nobody drives it (it waits where the run's ego would be assisted)."""
    root = ET.Element("routes")
    root.append(ET.Comment(" written by dcpp_sumo for sumo.sumocfg (docs/runs.md) "))
    vtype = AV_TYPE if plan.automated else HUMAN_TYPE
    ego_type = dict(types[vtype])
    extra = {}
    if plan.automated:
        ego_type["vclass"] = scenario.odd.vehicle_class
        extra["lcOpposite"] = "0"
    root.append(_vtype(vtype, ego_type, **extra))
    vehicles = []
    ego = ET.Element("vehicle", {"id": scenario.ego.id, "type": vtype,
                                 "depart": f"{scenario.ego.depart:g}",
                                 "departLane": str(scenario.ego.depart_lane)})  # fmt: skip
    ET.SubElement(ego, "route", {"edges": " ".join(route)})
    vehicles.append((scenario.ego.depart, ego))
    for o in scenario.obstacles if plan.obstacles else ():
        root.append(_vtype(f"obstacle_{o.id}", types[f"obstacle_{o.id}"]))
        duration = scenario.simulation.end + 1.0 if o.duration == UNTIL_END else o.duration
        car = ET.Element("vehicle", {"id": o.id, "type": f"obstacle_{o.id}",
                                     "depart": f"{o.begin:g}",
                                     "departPos": f"{max(o.pos - 0.5, o.length):g}",
                                     "departLane": str(o.lane_index)})  # fmt: skip
        ET.SubElement(car, "route", {"edges": o.edge})
        ET.SubElement(car, "stop", {"lane": o.lane, "endPos": f"{o.pos:g}",
                                    "duration": f"{duration:g}"})  # fmt: skip
        vehicles.append((o.begin, car))
    for _, element in sorted(vehicles, key=lambda v: v[0]):  # SUMO wants them by departure
        root.append(element)
    ET.indent(root, space="    ")
    return ET.tostring(root, encoding="unicode") + "\n"


STRING_PATHS = ("device.ssm.file",)
"""Options that name files but that SUMO's ``--save-configuration.relative`` leaves alone."""


def write_replay_config(cmd: Sequence[str], folder: Path) -> Path | None:
    """``sumo.sumocfg``: SUMO's own configuration of the run's command line ``cmd`` (SUMO
    writes it: ``--save-configuration``, paths relative to the folder) with ``replay.rou.xml``
    added to the route files and the outputs prefixed ``replay-``. None (and a warning) when
    SUMO cannot write it: the run goes on without."""
    return ReplayConfig(cmd, folder).finish()


class ReplayConfig:
    """:func:`write_replay_config` in two halves: SUMO starts writing the file at once, in a
    process of its own (a run starts its simulation meanwhile: SUMO does not read the files
    it names), and :meth:`finish` waits for it and completes it. :meth:`cancel` (a run that
    failed before) removes what it wrote."""

    def __init__(self, cmd: Sequence[str], folder: Path) -> None:
        args = list(cmd[1:])
        extra = str((folder / runs.REPLAY_ROUTES).resolve())
        if "-r" in args:
            args[args.index("-r") + 1] += f",{extra}"
        else:
            args += ["-r", extra]
        self.out = (folder / runs.SUMO_CONFIG).resolve()
        args += ["--output-prefix", REPLAY_PREFIX, "--save-configuration", str(self.out),
                 "--save-configuration.relative", "true"]  # fmt: skip
        self.done = False
        self.error: Exception | None = None
        self.proc: subprocess.Popen | None = None
        try:
            command = [str(sumo_binary("sumo")), *args]
            self.proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                         text=True)  # fmt: skip
        except (DcppError, OSError) as exc:
            self.error = exc

    def finish(self) -> Path | None:
        """The finished ``sumo.sumocfg``; None (and a warning) when SUMO could not write it."""
        self.done = True
        try:
            if self.error is not None:
                raise self.error
            assert self.proc is not None
            stdout, stderr = self.proc.communicate()
            if self.proc.returncode != 0:
                tail = " | ".join((stderr or stdout).strip().splitlines()[-3:])
                raise ToolError(f"sumo --save-configuration failed (exit "
                                f"{self.proc.returncode}): {tail}")  # fmt: skip
            tree = ET.parse(self.out)
            for element in tree.getroot().iter():
                if element.tag in STRING_PATHS and element.get("value"):  # SUMO left them so
                    path = Path(element.get("value")).resolve()
                    element.set("value", os.path.relpath(path, self.out.parent))
            tree.write(self.out, encoding="UTF-8", xml_declaration=True)
        except (DcppError, OSError, ET.ParseError) as exc:
            log.warning("no %s: %s", runs.SUMO_CONFIG, exc)
            return None
        return self.out

    def cancel(self) -> None:
        """Unless finished: wait for SUMO and remove the file (the run never got to it)."""
        if self.done:
            return
        self.done = True
        if self.proc is not None:
            self.proc.communicate()
        self.out.unlink(missing_ok=True)


def add_types(session: SumoSession, types: Mapping[str, Mapping[str, Any]]) -> None:
    for type_id, params in types.items():
        session.add_type(type_id, **params)


def _insert_obstacle(session: SumoSession, o, end: float, depart: float) -> None:
    """Obstacle ``o`` as a vehicle inserted at its stop at ``depart`` [s]; it stands until the
    run resumes it (:class:`ObstacleTimetable`), past the run's ``end`` [s] at most."""
    session.add_vehicle(o.id, [o.edge], depart=depart, vtype=f"obstacle_{o.id}",
                        depart_pos=f"{max(o.pos - 0.5, o.length):g}",
                        depart_lane=str(o.lane_index))  # fmt: skip
    session.park(o.id, o.lane, o.pos, end + 1.0)


def place_obstacles(session: SumoSession, scenario: Scenario, obstacles: Sequence) -> None:
    """Each of ``obstacles`` a vehicle inserted at its stop at its ``begin`` (the ones there
    from the start; the later ones appear through :class:`ObstacleTimetable`)."""
    for o in obstacles:
        _insert_obstacle(session, o, scenario.simulation.end, o.begin)


PLACE_MARGIN = 1.0
"""[m] Room an obstacle needs around its footprint, free of every road user, to appear there
or to pull out when its time is over."""
MOVING_REACH = 10.0
"""[m] ... and free of moving vehicles this far around (one coming its way could not stop for
it, or it would pull out in front of one)."""
MOVING_SPEED = 0.5
"""[m/s] A road user at least this fast is moving."""
NEIGHBOUR_REACH = 10.0
"""[m] Beyond the half-diagonal of a footprint: vehicles whose front is farther cannot reach
into it (a vehicle's length is below this)."""


def place_free(session: SumoSession, footprint, exclude: Sequence[str] = ()) -> bool:
    """No road user (vehicles but ``exclude``, persons) within :data:`PLACE_MARGIN` of
    ``footprint`` and no moving vehicle within :data:`MOVING_REACH` of it, as of the last
    step."""
    c = footprint.centroid
    x0, y0, x1, y1 = footprint.bounds
    reach = 0.5 * ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5 + MOVING_REACH + NEIGHBOUR_REACH
    own = 0.5 * ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5  # its centre to its corners [m]
    for v in session.neighbours((c.x, c.y), reach, exclude):
        vx, vy = v.centre
        apart = math.hypot(vx - c.x, vy - c.y) - own - 0.5 * math.hypot(v.length, v.width)
        if apart > (MOVING_REACH if v.speed >= MOVING_SPEED else PLACE_MARGIN):
            continue  # (a lower bound of the gap between the bodies)
        gap = footprint.distance(v.footprint())
        if gap <= PLACE_MARGIN or (gap <= MOVING_REACH and v.speed >= MOVING_SPEED):
            return False
    near = PLACE_MARGIN + NEIGHBOUR_REACH
    return not any(footprint.distance(p) <= PLACE_MARGIN for p in session.persons((c.x, c.y), near))


class ObstacleTimetable:
    """When the obstacles appear and leave, as a parked car does: each stands its
    ``duration`` from when it appeared, then pulls out once it has room (:func:`place_free`:
    SUMO would drive it off into a vehicle passing it under remote control, which its lane
    logic does not see). Those that come later than the start
    (``appearing``: of ``[[obstacle_process]]`` tables, or listed with a ``begin`` > 0) are
    inserted while the run goes on: at their ``begin``, or at the first step after it when
    their place is free.

    The loop tells it :meth:`placed` (the obstacle entered the network) and calls :meth:`step`
    every step, which returns the obstacles that pulled out then.
    """

    def __init__(self, session: SumoSession, segment_map: SegmentMap, appearing: Sequence,
                 durations: Mapping[str, float], end: float) -> None:  # fmt: skip
        self.session, self.end = session, end
        self.waiting = sorted(appearing, key=lambda o: o.begin)
        self._area = {
            o.id: lane_obstacle(segment_map, o.lane, o.pos, o.length, o.width).polygon
            for o in appearing
        }
        self.durations = dict(durations)
        self.release: dict[str, float] = {}  # standing obstacle → when its time is over [s]

    @property
    def pending(self) -> bool:
        """Obstacles still to appear."""
        return bool(self.waiting)

    def placed(self, oid: str, now: float) -> None:
        """Obstacle ``oid`` entered the network at ``now`` [s]."""
        if self.durations.get(oid, UNTIL_END) != UNTIL_END:
            self.release[oid] = now + self.durations[oid]

    def forget(self, oid: str) -> None:
        """Obstacle ``oid`` left the network before its time was over."""
        self.release.pop(oid, None)

    def step(self, now: float) -> list[str]:
        """Insert the obstacles due by ``now`` [s] whose place is free; resume the ones whose
        time is over and who have room; returns those."""
        if self.waiting and self.waiting[0].begin <= now + 1e-9:
            for o in [o for o in self.waiting if o.begin <= now + 1e-9]:
                if place_free(self.session, self._area[o.id]):
                    _insert_obstacle(self.session, o, self.end, now)
                    self.waiting.remove(o)
        left = []
        for oid, at in list(self.release.items()):
            if now < at - 1e-9:
                continue
            st = self.session.observed(oid)
            if st is None or place_free(self.session, st.footprint(), (oid,)):
                if st is not None:
                    self.session.resume(oid)
                del self.release[oid]
                left.append(oid)
        return left


def ego_route(session: SumoSession, scenario: Scenario, vtype: str) -> list[str]:
    ego = scenario.ego
    if ego.route is not None:
        return list(ego.route)
    route = session.find_route(ego.from_edge, ego.to_edge, vtype)
    if not route:
        raise DcppError(f"ego: SUMO finds no route from {ego.from_edge} to {ego.to_edge}")
    return route


CENTRE_LINK_SEED_OFFSET = 6007
"""The link's outages draw from ``seed + this`` (apart from the demand's and the centre's)."""


DEFAULT_SEAT = "operator"
"""The seat of a scenario whose ``[operator]`` is a person and that names no seats."""


def control_centre(scenario: Scenario, seat: str = DEFAULT_SEAT) -> ControlCentre:
    """The run's control centre: ``[operators]`` count, seats, timeout and discipline,
    ``[operator]``'s policy and response time, seeded like the ego's own operator; the
    ``[link]`` (outages drawn over the run), else a link with ``[operator]``'s fixed latency.
    ``[operator] policy = "human"`` without ``[operators] seats``: one seat named ``seat``."""
    setup, op, sim = scenario.fleet, scenario.operator, scenario.simulation
    if "link" in setup.given:
        link = setup.link.build(sim.end, sim.seed + CENTRE_LINK_SEED_OFFSET)
    else:
        link = Link(ro.Fixed(op.latency) if op.latency > 0 else None)
    params = {"preference_order": op.preference_order} if op.preference_order else {}
    ops = setup.operators
    if op.policy == ro.HUMAN and not ops.seats and not SEAT_NAME.fullmatch(seat):
        raise InputError(f"seat: {seat!r}: 1 to 40 letters, digits, '_', '.' or '-'")
    seats = ops.seats or ((seat,) if op.policy == ro.HUMAN else ())
    return ControlCentre(ops.count, op.policy, op.response_time, sim.seed, ops.discipline, link,
                         params, seats=seats, timeout=ops.human_timeout_s,
                         on_timeout=ops.on_timeout, timeout_policy=ops.timeout_policy)  # fmt: skip


def fleet_for(session: SumoSession, scenario: Scenario, segment_map: SegmentMap, plan: Strategy,
           centre: ControlCentre | None) -> Fleet | None:  # fmt: skip
    """The automated vehicles besides the ego (None: no ``[fleet] automated_share``, or a
    strategy without automated vehicles)."""
    share = scenario.fleet.fleet.automated_share
    if not plan.automated or share <= 0.0:
        return None
    return Fleet(
        session, segment_map, scenario.odd, scenario.assistance, plan.mode, share,
        scenario.simulation.seed, scenario.simulation.step_length,
        scenario.ego.vtype.min_turning_radius, centre, AV_STANDING_GAP,
        link=centre.link if centre is not None else None,
    )  # fmt: skip
