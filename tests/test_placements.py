"""The placements of a step, held until the step (pure logic; the crash they prevent is tested
against real SUMO in tests/test_cosim_session.py)."""

from __future__ import annotations

from dcpp_sumo.cosim.placements import Placements


class Recorder:
    """libsumo's vehicle domain as far as placements use it: records the calls."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def moveToXY(self, *args):
        self.calls.append(("moveToXY", *args))

    def setSpeed(self, *args):
        self.calls.append(("setSpeed", *args))


def test_a_placement_and_its_speed_are_sent_in_order_at_the_step_only():
    held, vehicle = Placements(), Recorder()
    held.move("ego", "", -1, 1.0, 2.0, 90.0, 6)
    assert held.speed("ego", 3.0)  # after the placement: held with it
    assert not held.speed("car", 5.0)  # not placed: the caller sends it at once
    assert vehicle.calls == []
    held.send(vehicle)
    placed = ("moveToXY", "ego", "", -1, 1.0, 2.0, 90.0, 6)
    assert vehicle.calls == [placed, ("setSpeed", "ego", 3.0)]
    held.send(vehicle)  # the next step: nothing left
    assert len(vehicle.calls) == 2
    assert not held.speed("ego", 1.0)  # placed in the last step, not in this one


def test_dropped_placements_are_never_sent():
    held, vehicle = Placements(), Recorder()
    held.move("ego", "", -1, 1.0, 2.0, 90.0, 6)
    held.drop()
    held.send(vehicle)
    assert vehicle.calls == []
    assert not held.speed("ego", 1.0)
