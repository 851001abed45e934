"""dcpp_sumo: Dynamic Collaborative Path Planning for remote assistance, co-simulated in SUMO.

Modules are exposed, not a flat bag of names: ``dcpp_sumo.network.segments.load_segment_map``.
"""

from dcpp_sumo import errors

__all__ = ["errors"]
__version__ = "0.1.0"
