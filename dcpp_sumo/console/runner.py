"""One console run (:func:`run_console`): the scenario simulated in this process's main thread
(libsumo) with the web server in its own, written into an ordinary run folder.

The folder is written under a temporary name and renamed when complete, as every run's is
(``docs/runs.md``), so ``report`` and the replay work on it unchanged. Ctrl-C (once) or the
last page closing ends the simulation at the next step and writes the folder; a second Ctrl-C
gives up without a folder.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from dcpp_sumo.console import protocol
from dcpp_sumo.console.hub import Hub
from dcpp_sumo.console.live import LiveView, Options
from dcpp_sumo.console.scene import scene_message
from dcpp_sumo.console.server import ConsoleServer
from dcpp_sumo.errors import InputError
from dcpp_sumo.fileio import atomic_dir
from dcpp_sumo.network.segments import load_segment_map
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run.hooks import RunContext, RunHooks
from dcpp_sumo.run.runner import run_strategy
from dcpp_sumo.run.setup import control_centre, net_for, segment_cache
from dcpp_sumo.study.scenario import Scenario, parse_scenario

log = logging.getLogger(__name__)

FLUSH_S = 1.0
"""[s, wall clock] The pages get this long to receive the ``end`` message before the server
stops."""


@dataclass(frozen=True)
class Serving:
    """Where the pages are served: ``host``, ``port`` (0: a free one), ``token`` (None: a new
    random one)."""

    host: str = "127.0.0.1"
    port: int = 0
    token: str | None = None


@contextlib.contextmanager
def _interrupts(hub: Hub, say: Callable[[str], None]) -> Iterator[None]:
    """Ctrl-C ends the run at the next step (the folder is written); a second one raises
    KeyboardInterrupt."""

    def handler(signum, frame) -> None:
        if hub.stopping.is_set():
            raise KeyboardInterrupt
        hub.stopping.set()
        say("console: stopping at the next step (Ctrl-C again to give up without a folder)")

    before = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


@contextlib.contextmanager
def _run_outputs(folder: Path) -> Iterator[None]:
    """While the run simulates: SUMO's messages (the process's stdout and stderr) go to
    ``sumo.log``, the run's log to ``run.log``, as in a run's own process."""
    root = logging.getLogger()
    handler = logging.FileHandler(folder / runs.RUN_LOG, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    level = root.level
    root.addHandler(handler)
    root.setLevel(min(level, logging.INFO) if level else logging.INFO)
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    saved = [os.dup(1), os.dup(2)]
    sink = os.open(folder / runs.SUMO_LOG, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o666)
    try:
        os.dup2(sink, 1)
        os.dup2(sink, 2)
        yield
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):
                stream.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, sink):
            os.close(fd)
        root.removeHandler(handler)
        handler.close()
        root.setLevel(level)


def _terminal() -> TextIO:
    """A stream to the terminal that stays there while the run's output goes to its logs."""
    return os.fdopen(os.dup(sys.stdout.fileno()), "w", buffering=1, encoding="utf-8")


def for_people(scenario: Scenario, seat: str) -> Scenario:
    """``scenario`` as the console runs it: unchanged when its control centre has seats
    already; else its operator is a person at one seat named ``seat`` (``[operator] policy =
    "human"``, ``[operators] seats = [seat]``), its simulated operators' settings dropped."""
    if control_centre(scenario).seats:
        return scenario
    document = scenario.resolved()
    document["operator"] = {"policy": "human", "latency": scenario.operator.latency}
    table = dict(document.get("operators") or {})
    table.update(seats=[seat], count=0)
    document["operators"] = table
    return parse_scenario(document, str(scenario.source))


def run_console(scenario: Scenario, out: Path, strategy: str = "dcpp",
                options: Options | None = None, serving: Serving | None = None,
                command: Sequence[str] = (), say: Callable[[str], None] | None = None,
                on_url: Callable[[str], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Run ``scenario`` with ``strategy`` for the people at its seats; write the run folder
    ``out`` (an existing one is an error). ``say`` prints a line on the terminal, ``on_url``
    gets the page's address once it is served. Returns the run's summary."""
    options, serving = options or Options(), serving or Serving()
    terminal = _terminal()
    say = say or (lambda line: print(line, file=terminal, flush=True))
    centre = control_centre(scenario)
    seats = tuple(getattr(centre, "seats", ()))
    if not seats:
        raise InputError(f"{scenario.source}: operator: the console needs human seats "
                         '([operator] policy = "human" or [operators] seats)')  # fmt: skip
    if out.exists():
        raise InputError(f"{out}: exists already (choose another --out or remove it)")
    segment_map = load_segment_map(net_for(scenario), scenario.network.additional,
                                   cache=segment_cache())  # fmt: skip
    hub = Hub(seats)
    hub.greeting = [
        protocol.encode("hello", protocol=protocol.PROTOCOL, scenario=scenario.name,
                        strategy=strategy, speed=options.speed,
                        fast_forward=options.fast_forward, seats=list(seats),
                        ego=scenario.ego.id, step_length=scenario.simulation.step_length),
        scene_message(segment_map, scenario.odd),
    ]  # fmt: skip
    server = ConsoleServer(hub, serving.host, serving.port, serving.token,
                           page={"ego": scenario.ego.id}).start()  # fmt: skip
    say(f"console: {scenario.name} ({strategy}), seats: {', '.join(seats)}")
    say(f"console: open {server.url}")
    if on_url is not None:
        on_url(server.url)
    views: list[LiveView] = []
    roles = {o.id: "obstacle" for o in scenario.obstacles}

    def start(ctx: RunContext) -> None:
        views.append(LiveView(hub, options, ctx.session, ctx.centre, ctx.loop, scenario.ego.id,
                              ctx.fleet, roles))  # fmt: skip

    hooks = RunHooks(seats[0], start, lambda ctx, now: views[0].step(now))
    started = time.monotonic()
    try:
        with _interrupts(hub, say), atomic_dir(out) as tmp, _run_outputs(tmp):
            summary = run_strategy(scenario, strategy, tmp, command, hooks=hooks)
            runs.relative_headers(tmp)
    except BaseException as exc:
        hub.end(protocol.encode("end", status="failed", message=str(exc) or type(exc).__name__))
        time.sleep(FLUSH_S / 2)
        server.stop()
        terminal.close()
        raise
    why = views[0].stopped_by if views else ""
    hub.end(protocol.encode(
        "end", status=summary["status"], folder=str(out),
        message=f"The run folder is {out}." + (f" Ended early: {why}." if why else ""),
    ))  # fmt: skip
    time.sleep(FLUSH_S)
    server.stop()
    say(f"console: {summary['status']} after {time.monotonic() - started:.0f} s"
        + (f" ({why})" if why else "") + f"; wrote {out}/")  # fmt: skip
    terminal.close()
    return summary
