"""Paired runs: every strategy of a scenario with the same seed and demand, ``paired.json``."""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from dcpp_sumo.cosim.assistance import Phase
from dcpp_sumo.fileio import atomic_dir, paths_in, write_json
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import process
from dcpp_sumo.study.scenario import Scenario

log = logging.getLogger(__name__)

PAIRED_EGO_KEYS = ("blocked_s", "resolution_s", "arrived", "time_loss_s", "odd_modifications")


def paired_differences(folder: Path, strategies: Sequence[str], baseline: str = "baseline"):
    """``paired.json``: each strategy's figures and their differences to ``baseline``."""
    summaries = {s: runs.read_summary(folder / s) for s in strategies}
    tripinfo = {
        s: runs.read_tripinfo(folder / s / runs.TRIPINFO)
        for s in strategies
        if summaries[s]["status"] != "failed"
    }
    exclude = set().union(*(runs.excluded_ids(folder / s) for s in strategies))
    out: dict[str, Any] = {"baseline": baseline if baseline in tripinfo else None, "strategies": {}}
    for s in strategies:
        summary = summaries[s]
        entry: dict[str, Any] = {"status": summary["status"]}
        if s in tripinfo:
            entry["ego"] = {k: summary["ego"].get(k) for k in PAIRED_EGO_KEYS}
            entry["traffic"] = summary["traffic"]
            if out["baseline"] and s != baseline:
                entry["vs_baseline"] = runs.time_loss_difference(
                    tripinfo[s], tripinfo[baseline], exclude
                )
        else:
            entry["error"] = summary.get("error")
        out["strategies"][s] = entry
    return out


def run_paired(scenario: Scenario, out: Path, command: Sequence[str] = (), workers: int = 1,
               replace: bool = False, progress=None,
               watch: Callable[[str, float, int, Phase | None], None] | None = None,
               ) -> dict[str, Any]:  # fmt: skip
    """Every strategy of the scenario (same seed and demand), one subfolder and process each,
    ``workers`` at a time, and ``paired.json``; ``out`` is written atomically (an existing one
    is an error unless ``replace``). ``progress(strategy, summary)`` after each run. When a
    strategy failed, a complete ``out`` (every strategy ok) is not replaced: the new folder
    is written to ``<out>.failed`` instead."""
    strategies = scenario.simulation.strategies
    process.clear_cancelled()  # a new command: an earlier Ctrl-C is over

    def keep_old(tmp: Path) -> bool:
        return not runs.run_ok(tmp) and runs.run_ok(out)

    inputs = [scenario.source, *paths_in(scenario.resolved())]
    with atomic_dir(out, replace=replace, keep_old_if=keep_old, kind=runs.RUN,
                    inputs=inputs) as tmp:  # fmt: skip

        def one(strategy: str) -> None:
            mine = None if watch is None else functools.partial(watch, strategy)
            summary = process.simulate_in_process(scenario, strategy, tmp / strategy, command, mine)
            if progress is not None:
                progress(strategy, summary)

        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            list(pool.map(one, strategies))  # each thread waits for its run's process
        paired = paired_differences(tmp, strategies)
        write_json(tmp / runs.PAIRED, paired)
    return paired
