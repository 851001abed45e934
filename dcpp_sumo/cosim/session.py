"""One SUMO simulation through libsumo: the only module that imports libsumo.

libsumo holds global state (one simulation per process), so a :class:`SumoSession` is used as a
context manager and never twice at once. Positions follow SUMO's conventions where they cross
this boundary (front bumper, angle in degrees clockwise from north) and the project's inside it
(geometric centre, yaw in radians counter-clockwise from +x); see libsumo-control-notes.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from shapely.geometry import Polygon

from dcpp_sumo.cosim.lane_users import LaneReader, LaneUser
from dcpp_sumo.cosim.nearby import PointGrid
from dcpp_sumo.cosim.placements import Placements
from dcpp_sumo.cosim.vehicle_state import VehicleState
from dcpp_sumo.cosim.watches import Around, Watches
from dcpp_sumo.errors import DcppError
from dcpp_sumo.ids import lane_edge, lane_index

log = logging.getLogger(__name__)

KEEP_ROUTE_FREE = 6
"""moveToXY keepRoute bits 2 + 4: exact position, mapped onto any lane (sidewalk, bus, parking)."""


class SimulationError(DcppError, RuntimeError):
    """libsumo failed (the run ends with status "failed")."""


_LIBSUMO: Any = None


def _ts():
    """libsumo, imported at the first call (the simulation loop asks for it several times a
    step: a global, not an import statement, each time)."""
    global _LIBSUMO
    if _LIBSUMO is None:
        import libsumo

        _LIBSUMO = libsumo
    return _LIBSUMO


def sumo_command(net: Path, route_files: Sequence[Path], additional: Sequence[Path], seed: int,
                 step_length: float, end: float, outputs: Path) -> list[str]:  # fmt: skip
    """The SUMO command line of a run: headless, deterministic, collisions checked and written."""
    args = [
        "sumo", "-n", str(net), "--seed", str(seed), "--threads", "1",
        "--step-length", f"{step_length:g}", "--end", f"{end:g}",
        "--time-to-teleport", "-1", "--collision.action", "warn",
        "--collision.check-junctions", "true", "--collision.mingap-factor", "0",
        "--no-step-log", "true", "--duration-log.disable", "true",
        "--tripinfo-output", str(outputs / "tripinfo.xml"),
        "--statistic-output", str(outputs / "statistics.xml"),
        "--collision-output", str(outputs / "collisions.xml"),
        "--device.ssm.probability", "0",
    ]  # fmt: skip
    if route_files:
        args += ["-r", ",".join(str(p) for p in route_files)]
    if additional:
        args += ["-a", ",".join(str(p) for p in additional)]
    return args


def _step_variables(tc) -> tuple[int, int, int]:
    """The simulation variables read once a step through a subscription."""
    return (tc.VAR_DEPARTED_VEHICLES_IDS, tc.VAR_ARRIVED_VEHICLES_IDS,
            tc.VAR_EMERGENCYSTOPPING_VEHICLES_IDS)  # fmt: skip


def _state_variables(tc) -> tuple[int, ...]:
    """The vehicle variables of a :class:`VehicleState`, in its field order (lane on)."""
    return (tc.VAR_LANE_ID, tc.VAR_LANEPOSITION, tc.VAR_SPEED, tc.VAR_POSITION, tc.VAR_ANGLE,
            tc.VAR_LENGTH, tc.VAR_WIDTH)  # fmt: skip


class SumoSession:
    """A running simulation; methods wrap the few libsumo calls the co-simulation needs.

    What the loop asks every step comes from libsumo subscriptions, filled by SUMO at the end
    of each step and read once (no call per value): the vehicles that departed, arrived or
    braked hard in the step, and the state of the vehicles :meth:`follow` names.
    """

    def __init__(self, command: list[str]) -> None:
        self.command = command
        self._open = False
        self._step: dict[int, Any] = {}
        self._departed = self._arrived = self._braked = -1  # their variables in ``_step``
        self._followed: set[str] = set()
        self._positions: PointGrid | None = None  # this step's
        self._states: dict[str, VehicleState] = {}  # this step's, of the neighbours asked for
        self._lanes = LaneReader()  # this step's lists of the lanes' vehicles and their values
        self._placements = Placements()  # this step's moveToXY, sent just before the step
        self._placed_now = False  # a moveToXY sent since the last step (:meth:`place_on`)
        self._watches = Watches()  # SUMO's context subscriptions around vehicles

    def __enter__(self) -> SumoSession:
        try:
            ts = _ts()
            ts.start(self.command)
            variables = _step_variables(ts.constants)
            ts.simulation.subscribe(list(variables))
            self._departed, self._arrived, self._braked = variables
            self._step = ts.simulation.getSubscriptionResults()
        except Exception as exc:  # libsumo raises its own TraCIException / FatalTraCIError
            raise SimulationError(f"SUMO did not start: {exc}") from exc
        self._open = True
        return self

    def __exit__(self, *exc) -> None:
        if self._open:
            self._placements.drop()  # never sent: nothing of this run stays in libsumo
            if self._placed_now:  # a step empties libsumo's table of placed vehicles
                with contextlib.suppress(Exception):
                    _ts().simulation.step()
            _ts().close()
            self._open = False

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return _ts().simulation.getTime()

    def step(self) -> None:
        """Advance one step; SimulationError on a libsumo failure."""
        ts = _ts()
        simulation = ts.simulation
        try:
            self._placements.send(ts.vehicle)
            simulation.step()
            self._placed_now = False
        except Exception as exc:
            raise SimulationError(f"t={self.time:.1f}: {exc}") from exc
        self._step = simulation.getSubscriptionResults()
        self._positions, self._states = None, {}
        self._watches.new_step()
        self._lanes.clear()

    def remaining(self) -> int:
        """Vehicles still to come or running."""
        return _ts().simulation.getMinExpectedNumber()

    def running(self) -> int:
        """Vehicles in the network now."""
        return _ts().vehicle.getIDCount()

    def add_vehicle(self, vid: str, edges: Sequence[str], depart: float, vtype: str,
                    depart_pos: str = "base", depart_lane: str = "best") -> None:  # fmt: skip
        """Insert a vehicle on its own route."""
        ts = _ts()
        ts.route.add(f"route_{vid}", list(edges))
        ts.vehicle.add(vid, f"route_{vid}", typeID=vtype, depart=f"{depart:g}",
                       departPos=depart_pos, departLane=depart_lane)  # fmt: skip

    def add_type(self, type_id: str, base: str = "DEFAULT_VEHTYPE", **params: float | str) -> None:
        """A vehicle type copied from ``base`` with the given parameters."""
        ts = _ts()
        ts.vehicletype.copy(base, type_id)
        setters = {
            "length": ts.vehicletype.setLength, "width": ts.vehicletype.setWidth,
            "max_speed": ts.vehicletype.setMaxSpeed, "accel": ts.vehicletype.setAccel,
            "decel": ts.vehicletype.setDecel, "vclass": ts.vehicletype.setVehicleClass,
            "color": ts.vehicletype.setColor, "min_gap": ts.vehicletype.setMinGap,
        }  # fmt: skip
        for key, value in params.items():
            if key in setters:
                setters[key](type_id, value)
            else:
                ts.vehicletype.setParameter(type_id, key, str(value))

    def park(self, vid: str, lane: str, pos: float, duration: float) -> None:
        """Stop ``vid`` on ``lane`` with its front at ``pos`` [m] for ``duration`` [s]."""
        ts = _ts()
        edge, index = lane_edge(lane), lane_index(lane)
        ts.vehicle.setStop(vid, edge, pos=pos, laneIndex=index, duration=duration)

    def resume(self, vid: str) -> None:
        """End ``vid``'s stop: it drives on. A stop it has not reached (held up on its way
        to it, behind a vehicle standing there) is dropped instead: libsumo's ``resume``
        refuses a stop not reached."""
        v = _ts().vehicle
        if v.isStopped(vid):
            v.resume(vid)
        else:
            v.replaceStop(vid, 0, "")  # an empty edge removes the stop

    def present(self, vid: str) -> bool:
        """True while ``vid`` is in the network (a followed vehicle: as of the last step)."""
        if vid in self._followed:
            return bool(_ts().vehicle.getSubscriptionResults(vid))
        return vid in _ts().vehicle.getIDList()

    def follow(self, vid: str) -> None:
        """Subscribe to the state of ``vid``, in the network now: :meth:`present` and
        :meth:`observed` read it without a call per value (until it leaves the network)."""
        ts = _ts()
        ts.vehicle.subscribe(vid, list(_state_variables(ts.constants)))
        self._followed.add(vid)

    def unfollow(self, vid: str) -> None:
        """End :meth:`follow` of ``vid``, in the network now (its state of this step stays
        readable until the next step)."""
        _ts().vehicle.unsubscribe(vid)
        self._followed.discard(vid)

    def observed(self, vid: str) -> VehicleState | None:
        """The state of a followed vehicle as of the last step (what :meth:`state` returns
        unless a command since changed it at once); None when it has left the network."""
        ts = _ts()
        values = ts.vehicle.getSubscriptionResults(vid)
        if not values:
            return None
        lane, pos, speed, (x, y), angle, length, width = (
            values[k] for k in _state_variables(ts.constants)
        )
        return VehicleState(vid, lane, pos, speed, x, y, angle, length, width)

    def state(self, vid: str) -> VehicleState:
        """The vehicle's lane, position, speed, front position and size."""
        v = _ts().vehicle
        x, y = v.getPosition(vid)
        return VehicleState(vid, v.getLaneID(vid), v.getLanePosition(vid), v.getSpeed(vid), x, y,
                            v.getAngle(vid), v.getLength(vid), v.getWidth(vid))  # fmt: skip

    def neighbours(self, around: tuple[float, float], radius: float, exclude: Iterable[str] = (),
                   of: str | None = None) -> list[VehicleState]:  # fmt: skip
        """Vehicles whose front is within ``radius`` [m] of ``around``, as of the last step, in
        the order of SUMO's ids (:meth:`lane_users` reads only some lanes' vehicles).

        ``of``: the vehicle at ``around``. While SUMO collects the road users around it
        (:meth:`watch_around`) far enough, only those are looked at; else the positions of
        every vehicle are read, once a step. Each vehicle's state is read once a step, however
        many vehicles ask (libsumo's getters give the last step's values until the next step:
        commands such as ``moveToXY`` or ``setSpeed`` show after it)."""
        skip = set(exclude)
        out = []
        for vid in self._near(around, radius, of):
            if vid in skip:
                continue
            st = self._states.get(vid)
            if st is None:
                st = self._states[vid] = self.state(vid)
            out.append(st)
        return out

    def _near(self, around: tuple[float, float], radius: float, of: str | None) -> list[str]:
        """The ids within ``radius`` [m] of ``around`` (the same test either way): from the
        watch of ``of`` when it reaches ``radius`` around ``around``, else from every vehicle's
        position (both in the order of SUMO's ids: its vehicles sorted by id)."""
        reach = self._watches.radius(of) if of is not None else 0.0
        ax, ay = around
        if reach > 0.0:
            own, vehicles = self._watches.vehicles(_ts(), of)
            if own is not None and math.hypot(own[0] - ax, own[1] - ay) + radius < reach - 1e-6:
                return [vid for vid, x, y in vehicles if math.hypot(x - ax, y - ay) <= radius]
        if self._positions is None:
            v = _ts().vehicle
            self._positions = PointGrid([(vid, v.getPosition(vid)) for vid in v.getIDList()])
        positions = self._positions.positions
        return [positions[k][0] for k in self._positions.within(around, radius)]

    def lane_users(self, around: tuple[float, float], radius: float, lanes: Iterable[str],
                   exclude: Iterable[str] = ()) -> Iterator[LaneUser]:  # fmt: skip
        """The vehicles :meth:`neighbours` gives on ``lanes`` (as :class:`.LaneUser`), lane by
        lane in their order, read from SUMO's lists of those lanes' vehicles only, as far as
        the caller iterates, each vehicle once a step (:class:`.LaneReader`)."""
        return self._lanes.users(_ts(), around, radius, lanes, exclude)

    def persons(self, around: tuple[float, float], radius: float) -> list[Polygon]:
        """Footprints (0.5 m squares) of persons within ``radius`` [m]."""
        p = _ts().person
        out = []
        for pid in p.getIDList():
            x, y = p.getPosition(pid)
            if math.hypot(x - around[0], y - around[1]) <= radius:
                out.append(Polygon([(x - 0.25, y - 0.25), (x + 0.25, y - 0.25),
                                    (x + 0.25, y + 0.25), (x - 0.25, y + 0.25)]))  # fmt: skip
        return out

    def leader(self, vid: str, distance: float) -> str | None:
        """The vehicle directly ahead within ``distance`` [m] (SUMO's leader), or None.

        SUMO may return a leader further away than asked for; the gap is checked here.
        """
        found = _ts().vehicle.getLeader(vid, distance)
        return found[0] if found and found[0] and found[1] <= distance else None

    def set_lane_change_param(self, vid: str, key: str, value: float | str) -> None:
        """A lane-change model attribute of one vehicle (``lcOpposite``, ...).

        Only per vehicle: set on a vehicle type through libsumo they have no effect.
        """
        _ts().vehicle.setParameter(vid, f"laneChangeModel.{key}", str(value))

    def set_speed(self, vid: str, speed: float) -> None:
        """Fix the speed [m/s]; -1 gives control back to the car-following model. For a vehicle
        placed in this step it is sent after the placement, just before the step."""
        if not self._placements.speed(vid, speed):
            _ts().vehicle.setSpeed(vid, speed)

    def move_centre(self, vid: str, x: float, y: float, yaw: float, length: float) -> None:
        """Place the vehicle's centre at (x, y) with ``yaw`` [rad] (keepRoute 6: any lane) in
        the next step (sent just before it: :mod:`.placements`)."""
        fx, fy = x + length / 2.0 * math.cos(yaw), y + length / 2.0 * math.sin(yaw)
        angle = (90.0 - math.degrees(yaw)) % 360.0
        self._placements.move(vid, "", -1, fx, fy, angle, KEEP_ROUTE_FREE)

    def set_route(self, vid: str, edges: Sequence[str]) -> None:
        """Replace the route (needed after moveToXY mapped the vehicle onto another edge);
        SimulationError when SUMO refuses it (the route does not start where the vehicle is)."""
        try:
            _ts().vehicle.setRoute(vid, list(edges))
        except Exception as exc:
            raise SimulationError(f"{vid}: route {list(edges)} refused: {exc}") from exc

    def change_target(self, vid: str, edge: str) -> None:
        """Let SUMO route ``vid`` from where it is to ``edge``."""
        try:
            _ts().vehicle.changeTarget(vid, edge)
        except Exception as exc:
            raise SimulationError(f"{vid}: no route from here to {edge}: {exc}") from exc

    def restrict_class(self, vclass: str, like: str, lanes: Iterable[str]) -> int:
        """Give ``vclass`` the lane and lane-change permissions of ``like`` on ``lanes`` and
        close every other lane to it. Returns the number of lanes changed."""
        lane_api = _ts().lane
        open_lanes = set(lanes)
        changed = 0
        for lane in lane_api.getIDList():
            allowed = set(lane_api.getAllowed(lane))
            want = set(allowed)
            if lane in open_lanes and like in allowed:
                want.add(vclass)
            else:
                want.discard(vclass)
            if want != allowed:
                lane_api.setAllowed(lane, sorted(want))
                changed += 1
            for direction in (1, -1):
                perms = set(lane_api.getChangePermissions(lane, direction))
                goal = perms | {vclass} if like in perms else perms - {vclass}
                if goal != perms:
                    lane_api.setChangePermissions(lane, sorted(goal), direction)
        return changed

    def route(self, vid: str) -> list[str]:
        return list(_ts().vehicle.getRoute(vid))

    def find_route(self, from_edge: str, to_edge: str, vtype: str) -> list[str]:
        """SUMO's fastest route between two edges for ``vtype`` (empty when there is none)."""
        return list(_ts().simulation.findRoute(from_edge, to_edge, vType=vtype).edges)

    def reroute_avoiding(self, vid: str, edges: Iterable[str]) -> list[str]:
        """Reroute ``vid`` by travel time with ``edges`` made (almost) impassable for it."""
        v = _ts().vehicle
        for edge in edges:
            v.setAdaptedTraveltime(vid, edge, 1e7)
        v.rerouteTraveltime(vid, currentTravelTimes=False)
        return list(v.getRoute(vid))

    def departed(self) -> list[str]:
        """Vehicles that entered the network in the last step."""
        return list(self._step.get(self._departed, ()))

    def on_edge(self, edge: str) -> list[str]:
        """Vehicles on ``edge`` now."""
        return list(_ts().edge.getLastStepVehicleIDs(edge))

    def lane_vehicles(self, lane: str) -> list[str]:
        """Vehicles on ``lane`` now."""
        return list(_ts().lane.getLastStepVehicleIDs(lane))

    def vehicle_class(self, vid: str) -> str:
        """SUMO's vehicle class of ``vid``."""
        return _ts().vehicle.getVehicleClass(vid)

    def size_and_dynamics(self, vid: str) -> dict[str, float]:
        """``length``, ``width`` [m], ``accel``, ``decel`` [m/s²] and ``max_speed`` [m/s] of
        ``vid``'s vehicle type."""
        v = _ts().vehicle
        return {"length": v.getLength(vid), "width": v.getWidth(vid), "accel": v.getAccel(vid),
                "decel": v.getDecel(vid), "max_speed": v.getMaxSpeed(vid)}  # fmt: skip

    def set_min_gap(self, vid: str, gap: float) -> float:
        """``vid``'s minimum gap [m] to the vehicle ahead; returns the previous one."""
        v = _ts().vehicle
        before = v.getMinGap(vid)
        v.setMinGap(vid, gap)
        return before

    def automate(self, vid: str, vclass: str, color=None) -> bool:
        """Make a running vehicle an automated one: vehicle class ``vclass`` (SUMO gives it a
        private copy of its type), no overtaking through the oncoming lane of its own
        (``lcOpposite`` 0). False (and nothing changed) when its route is not valid for
        ``vclass``."""
        v = _ts().vehicle
        before = v.getVehicleClass(vid)
        v.setVehicleClass(vid, vclass)
        if not v.isRouteValid(vid):
            v.setVehicleClass(vid, before)
            return False
        if color is not None:
            v.setColor(vid, color)
        self.set_lane_change_param(vid, "lcOpposite", 0)
        return True

    def halting(self, lane: str) -> int:
        """Vehicles standing (below 0.1 m/s) on ``lane`` now."""
        return _ts().lane.getLastStepHaltingNumber(lane)

    def arrived(self) -> list[str]:
        """Vehicles that arrived in the last step."""
        return list(self._step.get(self._arrived, ()))

    def collisions(self) -> int:
        """Collisions in the last step."""
        return _ts().simulation.getCollidingVehiclesNumber()

    def emergency_brakes(self) -> list[str]:
        """Vehicles that braked harder than their decel this step (SUMO's emergency stops)."""
        return list(self._step.get(self._braked, ()))

    # --- used by the automated ego's recovery and hand-back (cosim/ego.py) -------------------

    def route_ahead(self, vid: str) -> list[str]:
        """The edges of ``vid``'s route from the one it is on (or about to enter) on."""
        v = _ts().vehicle
        return list(v.getRoute(vid))[max(v.getRouteIndex(vid), 0) :]

    def type_of(self, vid: str) -> str:
        """The vehicle type id of ``vid``."""
        return _ts().vehicle.getTypeID(vid)

    def place_on(self, vid: str, edge: str, lane_index: int, x: float, y: float, yaw: float,
                 length: float, keep_route: int = 2) -> None:  # fmt: skip
        """Place the vehicle's centre at (x, y) with ``yaw`` [rad], mapped onto ``edge``'s lane
        ``lane_index`` where it is among the candidates (keepRoute 2: exact position, lane
        permissions respected). The mapping replaces the route by that edge: set the route in
        the next step. Sent at once (whether SUMO can map it is the answer); a session closed
        before the next step steps once more (:mod:`.placements`)."""
        fx, fy = x + length / 2.0 * math.cos(yaw), y + length / 2.0 * math.sin(yaw)
        angle = (90.0 - math.degrees(yaw)) % 360.0
        try:
            _ts().vehicle.moveToXY(vid, edge, lane_index, fx, fy, angle, keep_route)
        except Exception as exc:
            raise SimulationError(f"{vid}: cannot be placed on {edge}: {exc}") from exc
        self._placed_now = True

    def add_moving(self, vid: str, edges: Sequence[str], depart: float, vtype: str,
                   lane_index: int, pos: float, speed: float) -> None:  # fmt: skip
        """Insert a vehicle on its own route at ``pos`` [m] of its first edge's lane
        ``lane_index``, already at ``speed`` [m/s] (a car coming out of a side street)."""
        ts = _ts()
        ts.route.add(f"route_{vid}", list(edges))
        ts.vehicle.add(vid, f"route_{vid}", typeID=vtype, depart=f"{depart:g}",
                       departPos=f"{pos:g}", departLane=str(lane_index),
                       departSpeed=f"{speed:g}")  # fmt: skip

    def reinsert(self, vid: str) -> bool:
        """Sort ``vid`` in among its lane's vehicles again: after moveToXY carried it past a
        vehicle on the same lane, SUMO keeps that one as its leader (at a negative gap), stops
        it and drives it backwards. Moving it to a lane of another edge of its route and
        straight back (``moveTo`` twice, within the step) makes SUMO insert it in order; its
        speed is kept. False when there is no such lane (a junction lane, a one-edge route).
        Unlike the other commands, ``moveTo`` shows in the getters at once: what this step
        read of ``vid`` is read again."""
        self._states.pop(vid, None)
        self._lanes.changed(vid)
        v = _ts().vehicle
        lane, pos = v.getLaneID(vid), v.getLanePosition(vid)
        edge = lane_edge(lane)
        if not lane or edge.startswith(":"):
            return False
        others = [e for e in v.getRoute(vid) if e != edge and not e.startswith(":")]
        for other in others:
            try:
                v.moveTo(vid, f"{other}_0", 0.0)
            except Exception:  # libsumo's own exception types
                continue
            try:
                v.moveTo(vid, lane, pos)
            except Exception as exc:
                raise SimulationError(f"{vid}: cannot be put back onto {lane}: {exc}") from exc
            return True
        return False

    def set_lane_change_mode(self, vid: str, mode: int) -> int:
        """SUMO's lane-change mode of ``vid`` (0: it changes lanes only when told); returns
        the previous mode."""
        v = _ts().vehicle
        before = v.getLaneChangeMode(vid)
        v.setLaneChangeMode(vid, mode)
        return before

    def set_speed_mode(self, vid: str, mode: int) -> int:
        """SUMO's speed mode of ``vid`` (bits: 1 safe speed, 2 max acceleration, 4 max
        deceleration, ...; 0: ``setSpeed`` is taken as it is); returns the previous mode."""
        v = _ts().vehicle
        before = v.getSpeedMode(vid)
        v.setSpeedMode(vid, mode)
        return before

    # --- used by the runner's geometric safety check (runner.py, cosim/clearance.py) ---------

    def watch_around(self, vid: str, radius: float) -> None:
        """SUMO collects the road users within ``radius`` [m] of ``vid`` each step
        (:class:`.Watches`): :meth:`around` reads them, :meth:`neighbours` of ``vid`` looks
        only at them."""
        self._watches.start(_ts(), vid, radius)

    def unwatch_around(self, vid: str) -> None:
        """End :meth:`watch_around` (nothing when ``vid`` has left the network)."""
        self._watches.stop(_ts(), vid)

    def watch_lane(self, lane: str, radius: float) -> None:
        """A context subscription on ``lane``: position, angle, speed, length and width of
        every vehicle within ``radius`` [m] of the lane's shape, collected by SUMO each step
        (:meth:`around_lane` reads them)."""
        ts = _ts()
        tc = ts.constants
        variables = [tc.VAR_POSITION, tc.VAR_ANGLE, tc.VAR_SPEED, tc.VAR_LENGTH, tc.VAR_WIDTH]
        ts.lane.subscribeContext(lane, tc.CMD_GET_VEHICLE_VARIABLE, radius, variables)

    def unwatch_lane(self, lane: str, radius: float) -> None:
        """End :meth:`watch_lane`."""
        ts = _ts()
        ts.lane.unsubscribeContext(lane, ts.constants.CMD_GET_VEHICLE_VARIABLE, radius)

    def around_lane(self, lane: str) -> list[tuple[str, float, float, float, float, float, float]]:
        """The vehicles of :meth:`watch_lane` as of the last step: ``(id, x, y, angle, speed,
        length, width)`` with ``x, y`` [m] the front bumper, ``angle`` [deg, SUMO's]."""
        ts = _ts()
        tc = ts.constants
        rows = []
        for vid, v in ts.lane.getContextSubscriptionResults(lane).items():
            (x, y) = v[tc.VAR_POSITION]
            rows.append((vid, x, y, v[tc.VAR_ANGLE], v[tc.VAR_SPEED], v[tc.VAR_LENGTH],
                         v[tc.VAR_WIDTH]))  # fmt: skip
        return rows

    def around(self, vid: str, radius: float | None = None) -> Around:
        """The road users :meth:`watch_around` collected around ``vid`` in the last step
        (:meth:`.Watches.around`)."""
        return self._watches.around(_ts(), vid, radius)

    # --- used by the operator console's live view (dcpp_sumo.console) ------------------------

    def snapshot(self) -> tuple[list[tuple[str, float, float, float]], list[tuple]]:
        """Every vehicle's and person's ``(id, x, y, angle)`` as of the last step: ``x, y``
        [m] the front bumper (a person's centre), ``angle`` [deg, SUMO's: clockwise from
        north]. Two calls per road user: for a live view a few times a second, not every step."""
        ts = _ts()
        v, p = ts.vehicle, ts.person
        cars = [(vid, *v.getPosition(vid), v.getAngle(vid)) for vid in v.getIDList()]
        people = [(pid, *p.getPosition(pid), p.getAngle(pid)) for pid in p.getIDList()]
        return cars, people

    def shape_of(self, vid: str) -> tuple[float, float, str]:
        """A vehicle's length, width [m] and SUMO vehicle class."""
        v = _ts().vehicle
        return v.getLength(vid), v.getWidth(vid), v.getVehicleClass(vid)
