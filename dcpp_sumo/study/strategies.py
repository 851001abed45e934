"""The strategies: the one registry that scenario validation, the runner, the report and the CLI
help read. Adding a strategy is one entry of :data:`STRATEGIES`.

A leaf: it imports only the loop's :class:`~dcpp_sumo.dcpp.assistance_settings.Mode` (itself
a leaf), so ``study`` reads it without importing the runner or the co-simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

from dcpp_sumo.dcpp.assistance_settings import Mode


@dataclass(frozen=True)
class Strategy:
    """What a strategy changes (obstacles placed, the ego automated, the loop's mode), what it
    means, and how the report shows it."""

    description: str
    obstacles: bool
    automated: bool
    mode: Mode
    colour: str
    independent_of: tuple[str, ...] = ()
    """The scenario sections its runs do not depend on: a sweep runs it once for values that
    differ there only (the ODD profile's vehicle class stays part of every run's identity)."""
    default: bool = True
    """In ``simulation.strategies`` when the scenario gives none."""


NO_OPERATOR = ("odd", "operator", "assistance", "operators", "link")
"""The sections only a strategy that asks remote operators reads."""
STRATEGIES: dict[str, Strategy] = {
    "baseline": Strategy(
        "no obstacle: the traffic the others are compared with",
        obstacles=False, automated=True, mode=Mode.OBSERVE, colour="#7f7f7f",
        independent_of=(*NO_OPERATOR, "obstacle_process"),
    ),
    "human": Strategy(
        "the ego drives like the other SUMO drivers (bypasses as SUMO lets them)",
        obstacles=True, automated=False, mode=Mode.OBSERVE, colour="#1f77b4",
        independent_of=NO_OPERATOR,
    ),
    "wait": Strategy(
        "the automated ego waits in its nominal ODD until the obstacle is gone",
        obstacles=True, automated=True, mode=Mode.OBSERVE, colour="#d62728",
        independent_of=NO_OPERATOR,
    ),
    "nominal_reroute": Strategy(
        "the automated ego reroutes around the blocked edge within its nominal ODD",
        obstacles=True, automated=True, mode=Mode.REROUTE, colour="#9467bd", default=False,
        independent_of=("odd", "operator", "operators", "link"),
    ),
    "dcpp": Strategy(
        "the automated ego asks the remote operator; DCPP plans the bypass candidates",
        obstacles=True, automated=True, mode=Mode.ASSIST, colour="#2ca02c",
    ),
}  # fmt: skip
"""Strategy name → its plan and meaning; the order is the report's (tables, figures)."""
OTHER_COLOUR = "#bcbd22"
"""The colour of a strategy the report does not know (a run folder of another version)."""


def names() -> tuple[str, ...]:
    """Every strategy, in display order."""
    return tuple(STRATEGIES)


def defaults() -> tuple[str, ...]:
    """``simulation.strategies`` when the scenario gives none (``nominal_reroute`` is opt-in)."""
    return tuple(name for name, s in STRATEGIES.items() if s.default)


def colour(name: str) -> str:
    """The report's colour of strategy ``name``."""
    s = STRATEGIES.get(name)
    return s.colour if s is not None else OTHER_COLOUR


def plan(name: str) -> Strategy:
    """The registered strategy ``name`` (KeyError: unknown)."""
    return STRATEGIES[name]
