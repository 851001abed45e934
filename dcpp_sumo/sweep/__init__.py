"""City-scale scenario sweeps: sweep files and expansion, backends (obstacle placement is
:mod:`dcpp_sumo.study.placement`)."""

from dcpp_sumo.sweep import spec

__all__ = ["spec"]
