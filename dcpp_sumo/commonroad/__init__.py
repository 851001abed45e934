"""CommonRoad scenarios of our scenes: export, import, checks (needs the `commonroad` extra)."""
