"""Ids the tool gives SUMO vehicles (a leaf: the run folder's readers, the co-simulation and
the scenario files share them without importing each other)."""

DEFAULT_EGO_ID = "ego"
"""The ego's SUMO id when the scenario's ``ego.id`` is not given."""
