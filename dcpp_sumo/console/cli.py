"""``dcpp-sumo console``: the command's options checked and handed to :func:`.runner.run_console`
(one scenario) or :func:`.study.run_study` (``--study``). The main CLI imports this module only
when the command runs (the web stack is an optional extra)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

from dcpp_sumo.console.live import Options
from dcpp_sumo.console.runner import Serving, for_people, run_console
from dcpp_sumo.errors import InputError
from dcpp_sumo.study import strategies


def _options(args: argparse.Namespace) -> tuple[Options, Serving]:
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise InputError(f"--speed: expected a number > 0, got {args.speed:g}")
    if not 0 <= args.port <= 65535:
        raise InputError(f"--port: expected 0 … 65535, got {args.port}")
    if args.strategy not in strategies.names():
        raise InputError(f"--strategy: unknown strategy {args.strategy!r} "
                         f"(valid: {', '.join(strategies.names())})")  # fmt: skip
    return Options(args.speed, not args.no_fast_forward), Serving(args.host, args.port)


def main(args: argparse.Namespace, command: Sequence[str]) -> int:
    """Run the command; the exit code."""
    options, serving = _options(args)
    if args.study is not None or args.participant is not None:
        if args.study is None or args.participant is None or args.scenario is not None:
            raise InputError("--study and --participant go together, without a scenario")
        from dcpp_sumo.console.study import run_study

        return run_study(args.study, args.participant, args.out, options, serving,
                         args.strategy, command)  # fmt: skip
    if args.out is None:
        raise InputError("--out: the run folder to write is required (runs/NAME)")
    from dcpp_sumo import resources
    from dcpp_sumo.demo import DEMO_SCENARIO
    from dcpp_sumo.study.scenario import load_scenario

    path: Path = args.scenario or resources.scenario(DEMO_SCENARIO)
    scenario = for_people(load_scenario(path), [args.seat])
    summary = run_console(scenario, args.out, args.strategy, options, serving, command)
    return 3 if summary.get("status") == "failed" else 0
