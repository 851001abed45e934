"""Hooks for a caller that drives a run itself (the operator console): who sits in the
control centre, and a call before the first step and after every step.

::

    def start(ctx: RunContext) -> None:    # once, before the first step
        centre = ctx.centre                # the run's ControlCentre (None: no centre)
    def step(ctx: RunContext, now: float) -> bool:  # after every step, now [s, simulated]
        for offer in ctx.centre.offers("alice", now): ...
        ctx.centre.answer("alice", offer.request, "approve", 2, shown, clicked, now)
        return stop                        # True ends the run after this step

    run_strategy(scenario, "dcpp", folder, hooks=RunHooks("alice", start, step))

Both are called in the thread that runs libsumo (the run's own), one at a time, between two
simulation steps: nothing of the run is touched concurrently, so a server in another thread
hands its messages over (a queue) and the step callback applies them; pacing to the wall
clock is the step callback's too (it may sleep). An exception in a callback fails the run
like any other. A run ended by ``on_step`` writes its folder as one that reached its end
(``summary.json``'s ``timing.simulated_s`` says when). For a folder that is complete or absent,
run into ``fileio.atomic_dir(out)`` (as ``run.process.run_isolated`` does).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dcpp_sumo.cosim.assistance import AssistanceLoop
    from dcpp_sumo.cosim.ego import AutomatedEgo
    from dcpp_sumo.cosim.fleet import Fleet
    from dcpp_sumo.cosim.session import SumoSession
    from dcpp_sumo.network.segments import SegmentMap
    from dcpp_sumo.operators.control_centre import ControlCentre
    from dcpp_sumo.study.scenario import Scenario


@dataclass(frozen=True)
class RunContext:
    """The parts of a run a hook reads: the scenario, the SUMO session, the segment map, the
    ego's Algorithm 1 loop and vehicle, the other automated vehicles (None: none) and the
    control centre (None: the ego has an operator of its own)."""

    scenario: Scenario
    session: SumoSession
    segment_map: SegmentMap
    loop: AssistanceLoop
    ego: AutomatedEgo
    fleet: Fleet | None
    centre: ControlCentre | None


@dataclass(frozen=True)
class RunHooks:
    """``seat``: the seat's name when ``[operator] policy = "human"`` names no seats;
    ``on_start(ctx)`` once before the first step, ``on_step(ctx, now)`` after every step
    (True: end the run there)."""

    seat: str = "operator"
    on_start: Callable[[RunContext], Any] | None = None
    on_step: Callable[[RunContext, float], bool] | None = None
