"""Running a study: SUMO set-up, the simulation loop, summaries, process isolation, the run
folder."""
