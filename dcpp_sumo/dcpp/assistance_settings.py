"""Algorithm 1's settings, a leaf (it imports nothing of dcpp_sumo): the loop's :class:`Mode`
and its times and limits (:class:`AssistanceConfig`, the scenario's ``[assistance]`` table).

The scenario (``study``) validates and stores them, the strategy registry (``study.strategies``)
names a mode per strategy, and the state machine (``cosim.assistance``) runs by them; here,
on the DCPP side, all three read them without ``study`` importing the co-simulation.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class Mode(StrEnum):
    ASSIST = "assist"
    OBSERVE = "observe"
    REROUTE = "reroute"


@dataclass(frozen=True)
class AssistanceConfig:
    """Times [s] and limits of the loop (the scenario's ``[assistance]`` table)."""

    blocked_time: float = 5.0
    max_rejections: int = 3
    retry_after: float = 30.0
    hold_timeout: float = 20.0
    deadlock_after: float = 10.0
    hold_traffic: bool = True
