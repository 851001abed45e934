"""One console run (:func:`run_console`): the scenario simulated in this process's main thread
(libsumo) with the web server in its own, written into an ordinary run folder.

The folder is written under a temporary name and renamed when complete, as every run's is
(``docs/runs.md``), so ``report`` and the replay work on it unchanged. Ctrl-C (once) or the
last page closing ends the simulation at the next step and writes the folder; a second Ctrl-C
gives up without a folder.
"""

from __future__ import annotations

import contextlib
import faulthandler
import logging
import os
import signal
import sys
import tempfile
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
from dcpp_sumo.resources import segment_cache
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run.hooks import RunContext, RunHooks
from dcpp_sumo.run.runner import run_strategy
from dcpp_sumo.run.setup import control_centre, net_for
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
def interrupts(hub: Hub, say: Callable[[str], None]) -> Iterator[None]:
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


def for_people(scenario: Scenario, seats: Sequence[str]) -> Scenario:
    """``scenario`` as the console runs it: unchanged when its control centre has seats
    already; else its operator is a person at each of ``seats`` (``[operator] policy =
    "human"``, ``[operators] seats``; the simulated operator's settings dropped)."""
    if control_centre(scenario).seats:
        return scenario
    document = scenario.resolved()
    document["operator"] = {**document["operator"], "policy": "human"}
    document["operator"].pop("preference_order", None)
    document["operators"] = {**(document.get("operators") or {}), "seats": list(seats),
                             "count": 0}  # fmt: skip
    return parse_scenario(document, str(scenario.source))


def seats_of(scenario: Scenario) -> tuple[str, ...]:
    """The human seats of the scenario's control centre; InputError when it has none."""
    seats = tuple(control_centre(scenario).seats)
    if not seats:
        raise InputError(f"{scenario.source}: operator: the console needs human seats "
                         '([operator] policy = "human" or [operators] seats)')  # fmt: skip
    return seats


class ConsoleHost:
    """The hub and the web server of a console run, or of a study's sittings one after
    another (one address for the participant): :meth:`sitting` runs one scenario."""

    def __init__(self, seats: Sequence[str], serving: Serving | None = None, ego: str = "ego",
                 say: Callable[[str], None] | None = None) -> None:  # fmt: skip
        serving = serving or Serving()
        self.terminal = _terminal()
        self._crashes_shown = not faulthandler.is_enabled()  # (else somebody shows them)
        if self._crashes_shown:  # a crash of SUMO shows its stack on the terminal
            faulthandler.enable(file=self.terminal)
        self.say = say or (lambda line: print(line, file=self.terminal, flush=True))
        self.hub = Hub(tuple(seats))
        self.server = ConsoleServer(self.hub, serving.host, serving.port, serving.token,
                                    page={"ego": ego}).start()  # fmt: skip

    @property
    def url(self) -> str:
        return self.server.url

    def close(self, end: str | None = None) -> None:
        """Send the pages ``end`` (an ``end`` message) and stop the server."""
        if end is not None:
            self.hub.end(end)
            time.sleep(FLUSH_S)
        self.server.stop()
        if self._crashes_shown:
            faulthandler.disable()
        self.terminal.close()

    def sitting(self, scenario: Scenario, out: Path, strategy: str, options: Options,
                command: Sequence[str] = (), prepare: Callable[[Path], Any] | None = None,
                ) -> tuple[dict[str, Any], str]:  # fmt: skip
        """Run ``scenario`` into the run folder ``out`` (``prepare(folder)`` first: files of
        the caller's in the temporary folder); (the summary, why it ended early or "")."""
        if tuple(seats_of(scenario)) != self.hub.seats:
            raise InputError(f"{scenario.source}: operators.seats: the console serves the "
                             f"seats {', '.join(self.hub.seats)}")  # fmt: skip
        if out.exists():
            raise InputError(f"{out}: exists already (choose another --out or remove it)")
        with tempfile.TemporaryDirectory() as scratch:  # a prepared net the cache cannot hold
            segment_map = load_segment_map(
                net_for(scenario, Path(scratch)), scenario.network.additional, cache=segment_cache()
            )
        self.hub.restart([
            protocol.encode("hello", protocol=protocol.PROTOCOL, run=f"{out.name}-{time.time_ns()}",
                            scenario=scenario.name,
                            strategy=strategy, speed=options.speed,
                            fast_forward=options.fast_forward, seats=list(self.hub.seats),
                            ego=scenario.ego.id, step_length=scenario.simulation.step_length),
            scene_message(segment_map, scenario.odd),
        ])  # fmt: skip
        views: list[LiveView] = []
        roles = {o.id: "obstacle" for o in scenario.obstacles}

        def start(ctx: RunContext) -> None:
            views.append(LiveView(self.hub, options, ctx.session, ctx.centre, ctx.loop,
                                  scenario.ego.id, ctx.fleet, roles))  # fmt: skip

        hooks = RunHooks(self.hub.seats[0], start, lambda ctx, now: views[0].step(now))
        with interrupts(self.hub, self.say), atomic_dir(out) as tmp, _run_outputs(tmp):
            if prepare is not None:
                prepare(tmp)
            summary = run_strategy(scenario, strategy, tmp, command, hooks=hooks)
            runs.relative_headers(tmp)
        return summary, views[0].stopped_by if views else ""


def run_console(scenario: Scenario, out: Path, strategy: str = "dcpp",
                options: Options | None = None, serving: Serving | None = None,
                command: Sequence[str] = (), say: Callable[[str], None] | None = None,
                on_url: Callable[[str], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Run ``scenario`` with ``strategy`` for the people at its seats; write the run folder
    ``out`` (an existing one is an error). ``say`` prints a line on the terminal, ``on_url``
    gets the page's address once it is served. Returns the run's summary."""
    options = options or Options()
    seats = seats_of(scenario)
    if out.exists():
        raise InputError(f"{out}: exists already (choose another --out or remove it)")
    host = ConsoleHost(seats, serving, scenario.ego.id, say)
    host.say(f"console: {scenario.name} ({strategy}), seats: {', '.join(seats)}")
    host.say(f"console: open {host.url}")
    if on_url is not None:
        on_url(host.url)
    started = time.monotonic()
    try:
        summary, why = host.sitting(scenario, out, strategy, options, command)
    except BaseException as exc:
        host.close(protocol.encode("end", status="failed", message=str(exc) or type(exc).__name__))
        raise
    host.say(f"console: {summary['status']} after {time.monotonic() - started:.0f} s"
             + (f" ({why})" if why else "") + f"; wrote {out}/")  # fmt: skip
    host.close(protocol.encode(
        "end", status=summary["status"], folder=str(out),
        message=f"The run folder is {out}." + (f" Ended early: {why}." if why else ""),
    ))  # fmt: skip
    return summary
