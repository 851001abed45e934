"""The default automated vehicle, one definition (a leaf): its size [m], turning radius [m]
and top speed [m/s], and SUMO's passenger-car acceleration and deceleration [m/s²], which
the ego's vehicle type keeps and gap acceptance assumes for the others."""

LENGTH = 4.6
"""The ego's length [m] (the scenario's ``ego.vehicle.length``, ``plan --vehicle-length``)."""
WIDTH = 1.9
"""The ego's width [m]."""
MIN_TURNING_RADIUS = 5.0
"""The ego's minimum turning radius [m]."""
MAX_SPEED = 13.9
"""The ego's top speed [m/s] (50 km/h)."""
ACCEL = 2.6
"""SUMO's passenger-car acceleration [m/s²]."""
DECEL = 4.5
"""SUMO's passenger-car (comfortable) deceleration [m/s²]."""
OBSTACLE_LENGTH = 5.0
"""The default length [m] of an obstacle (a parked car: SUMO's passenger-car length)."""
