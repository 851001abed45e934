"""City-scale scenario sweeps: sweep files and expansion, obstacle placement, backends."""

from dcpp_sumo.sweep import placement, spec

__all__ = ["placement", "spec"]
