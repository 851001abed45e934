"""The DCPP core: ODD profiles, the drivable area, Phase I (routes), Phase II (paths),
FindPathCandidates."""
