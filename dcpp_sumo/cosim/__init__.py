"""Co-simulation with SUMO: the libsumo session, path tracking, and the assistance loop."""
