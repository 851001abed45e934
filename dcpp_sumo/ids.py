"""Ids the tool gives SUMO vehicles, and SUMO's lane ids (a leaf: the run folder's readers,
the co-simulation and the scenario files share them without importing each other)."""

DEFAULT_EGO_ID = "ego"
"""The ego's SUMO id when the scenario's ``ego.id`` is not given."""


def lane_edge(lane: str) -> str:
    """The edge id of SUMO lane id ``lane`` (``"E0_1"`` → ``"E0"``; ``""`` → ``""``)."""
    return lane.rsplit("_", 1)[0]


def lane_index(lane: str) -> int:
    """The index on its edge of SUMO lane id ``lane`` (``"E0_1"`` → 1)."""
    return int(lane.rsplit("_", 1)[1])
