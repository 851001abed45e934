"""A run in its own process: :func:`simulate_document`, :func:`run_isolated`, cancelling
(:func:`cancel_all`, :func:`clear_cancelled`), crash messages, :func:`start_method`."""

from __future__ import annotations

import contextlib
import faulthandler
import logging
import multiprocessing
import os
import shutil
import signal
import sys
import threading
import time
import traceback
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from dcpp_sumo.cosim.assistance import Phase
from dcpp_sumo.errors import DcppError
from dcpp_sumo.fileio import atomic_dir, paths_in
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run.loop import PHASES
from dcpp_sumo.run.runner import run_strategy
from dcpp_sumo.study.scenario import Scenario, parse_scenario

log = logging.getLogger(__name__)

FAILED_KEEP = frozenset({runs.MANIFEST, runs.RUN_LOG, runs.SUMO_LOG, *runs.REPLAY_INPUTS})
"""What stays in the folder of a failed run (besides its summary): the manifest, the logs and
what ``sumo -c sumo.sumocfg`` needs to replay it; no half-written outputs."""
LOG_TAIL = 20
LOG_BYTES = 256 * 1024
"""How much of the end of a log a failed run's error is looked for in."""


WATCH_PERIOD = 0.5
"""How often [s, wall clock] the parent reads a running run's progress."""
Watch = Callable[[float, int, "Phase | None"], None]
"""``watch(simulated_s, vehicles_running, ego_phase)``: a running run's progress."""


class RunCancelled(DcppError):
    """The run's process was stopped on purpose (a second Ctrl-C): nothing is recorded."""


_LIVE: set[Any] = set()
_LIVE_LOCK = threading.Lock()
CANCELLED = threading.Event()
"""Set by :func:`cancel_all`: runs that end now are cancelled, not failed."""


def cancel_all() -> None:
    """Stop every run process of this interpreter (their folders are not written)."""
    CANCELLED.set()
    with _LIVE_LOCK:
        for proc in list(_LIVE):
            proc.kill()


def clear_cancelled() -> None:
    """Forget an earlier :func:`cancel_all`: called where a new command or sweep starts (else
    after one Ctrl-C every later run of this interpreter would be cancelled)."""
    CANCELLED.clear()


FORK_UNSAFE_MODULES = ("libsumo", "ompl")
"""A process that has loaded one of these never forks a run: the child would share their
global state (a simulation; OMPL's seeded random generator)."""


def start_method() -> str:
    """How a run's process starts: ``fork`` where that is safe (POSIX, only this process's main
    thread runs, and neither libsumo nor OMPL is loaded here: ``dcpp-sumo run`` of one
    strategy), so that the run begins with the modules and the net this process has loaded
    already instead of importing and reading them again; else ``spawn``, a fresh interpreter
    (the worker threads of paired runs and sweeps, a process that simulated or planned)."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return "spawn"
    if threading.active_count() > 1 or any(m in sys.modules for m in FORK_UNSAFE_MODULES):
        return "spawn"
    return "fork"


def _die_with_parent() -> None:
    """Linux: the kernel kills this process when its parent dies (a sweep killed by SIGKILL
    leaves no orphan simulations behind)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _child(document: dict, source: str, strategy: str, folder: str, command: list[str],
           parent: int, clock: Any = None) -> None:  # fmt: skip
    """Entry point of a run's own process: log to run.log, simulate, write the folder (which
    the parent made). Ends at once when the parent is gone already (killed while this process
    started). A fatal signal writes the Python stack to run.log (faulthandler); ``clock`` is
    the shared value the simulated time goes to. A run that succeeded ends the process at once
    once its files are written and the logs flushed (:func:`_exit_now`): tearing down the
    interpreter with everything a run loads takes a tenth of a second or more."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _die_with_parent()
    out = Path(folder)
    if os.getppid() != parent or not out.is_dir():
        os._exit(4)
    console = os.open(out / runs.SUMO_LOG, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o666)
    os.dup2(console, 1)  # SUMO's messages (and anything else printed) go to sumo.log
    os.dup2(console, 2)
    handler = logging.FileHandler(out / runs.RUN_LOG, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    for inherited in list(root.handlers):  # a forked run: the parent's console handlers
        root.removeHandler(inherited)
    logging.captureWarnings(False)  # warnings go to stderr (sumo.log), as in a fresh process
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    crash_log = open(out / runs.RUN_LOG, "a", encoding="utf-8")  # noqa: SIM115 (until exit)
    faulthandler.enable(file=crash_log)
    try:
        run_strategy(parse_scenario(document, source), strategy, out, command, clock)
    except BaseException as exc:
        log.error("%s%s\n%s", FAILURE, _reason_of(exc), traceback.format_exc())
        handler.flush()
        sys.exit(3)
    _exit_now(crash_log)


def _exit_now(crash_log) -> None:
    """End the run's process with exit code 0 without interpreter shutdown: every file of the
    run is written and closed; the log handlers, the standard streams and ``crash_log`` (the
    file faulthandler writes to) are flushed and closed first."""
    faulthandler.disable()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr, crash_log):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    crash_log.close()
    os._exit(0)


def _failed(folder: Path, document: Mapping, strategy: str, error: str) -> dict[str, Any]:
    """Record a failed run: keep the manifest, the logs and the replay configuration (with
    copies of the inputs it names from outside the folder: the folder replays anywhere), drop
    partial outputs, write a summary."""
    for path in folder.iterdir() if folder.exists() else ():
        if path.name not in FAILED_KEEP:
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink()
    folder.mkdir(parents=True, exist_ok=True)
    if (folder / runs.SUMO_CONFIG).is_file():
        try:
            runs.bundle_inputs(folder)
        except (OSError, DcppError, ET.ParseError) as exc:
            log.warning("%s: inputs not copied into the failed run's folder: %s", folder, exc)
    tail: list[str] = []
    for name in (runs.RUN_LOG, runs.SUMO_LOG):
        if (folder / name).is_file():
            lines = (folder / name).read_text(encoding="utf-8", errors="replace").splitlines()
            tail += [f"{name}: {line}" for line in lines[-LOG_TAIL:]]
    summary = {
        "schema": 1,
        "status": "failed",
        "strategy": strategy,
        "seed": document["simulation"]["seed"],
        "scenario": document.get("name", ""),
        "error": error,
        "log_tail": tail,
    }
    runs.write_summary(folder, summary)
    return summary


CRASH_MARKERS = ("terminate called", "what():", "Error:", "Fatal Python error")
"""Lines of sumo.log that say why a process died (C++ exceptions, SUMO's errors, faulthandler)."""


def _crash_line(folder: Path) -> str | None:
    """The last line of sumo.log or run.log that tells why the process died, if any."""
    for name in (runs.SUMO_LOG, runs.RUN_LOG):
        path = folder / name
        if not path.is_file():
            continue
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()[-200:]
        found = [ln.strip() for ln in lines if any(m in ln for m in CRASH_MARKERS)]
        if found:
            return found[-1]
    return None


def crash_message(folder: Path, signum: int, simulated: float | None) -> str:
    """One line on a run whose process died of signal ``signum``: the signal, the simulated
    time [s] of the last completed step (``simulated``; None or < 0: before the first step),
    what SUMO or faulthandler left in the logs, and how to replay."""
    try:
        name = f"{signum} ({signal.Signals(signum).name})"
    except ValueError:
        name = str(signum)
    when = (
        "before the first simulation step"
        if simulated is None or simulated < 0
        else f"after simulated time {simulated:.1f} s (the last step completed)"
    )
    message = f"the run's process was killed by signal {name} {when}: SUMO (or OMPL) crashed"
    cause = _crash_line(folder)
    if cause:
        message += f"; {cause}"
    if (folder / runs.SUMO_CONFIG).is_file():
        message += f"; replay: sumo -c {runs.SUMO_CONFIG} in the run's folder"
    return message


FAILURE = "run failed: "
"""What the line of run.log that gives a failed run's reason starts with (after the time)."""
SUMO_ERROR = "Error: "


def _reason_of(exc: BaseException) -> str:
    """Why a run failed, in one line: the exception's message (SUMO's span lines: the what,
    the file, the place) with its lines joined, else the exception's name."""
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _error_of(folder: Path, exitcode: int, simulated: float | None = None) -> str:
    """Why a run's process failed, in one line: the reason it wrote to run.log and, when SUMO
    wrote an error message it does not hold, SUMO's first one; or how the process ended."""
    if exitcode < 0:
        return crash_message(folder, -exitcode, simulated)
    reason = None
    lines = _lines(folder / runs.RUN_LOG)
    for line in reversed(lines):
        if FAILURE in line:
            reason = line.split(FAILURE, 1)[1].strip()
            break
    sumo = next((ln.strip() for ln in _lines(folder / runs.SUMO_LOG)
                 if ln.startswith(SUMO_ERROR)), None)  # fmt: skip
    if sumo is not None and (reason is None or sumo[len(SUMO_ERROR) :] not in reason):
        reason = f"{reason}; SUMO: {sumo}" if reason else f"SUMO: {sumo}"
    if reason:
        return reason
    lines = [ln.strip() for ln in lines if ln.strip()]
    return lines[-1] if lines else f"the run's process exited with code {exitcode}"


def _lines(path: Path) -> list[str]:
    """The last lines of a log file (none when it is missing)."""
    if not path.is_file():
        return []
    with open(path, "rb") as f:
        f.seek(max(0, f.seek(0, os.SEEK_END) - LOG_BYTES))
        return f.read().decode("utf-8", errors="replace").splitlines()


def simulate_document(document: Mapping, source: str, strategy: str, folder: Path,
                      command: Sequence[str] = (),
                      watch: Watch | None = None) -> dict[str, Any]:  # fmt: skip
    """Run the scenario ``document`` (a resolved scenario, paths absolute; ``source`` names it)
    in a process of its own (started as :func:`start_method` says) writing into ``folder``; a
    failure of any kind is recorded there as ``status: "failed"``. Returns the summary.
    ``watch(simulated_s, vehicles_running, ego_phase)`` every :data:`WATCH_PERIOD` s while it
    runs. RunCancelled after :func:`cancel_all`."""
    ctx = multiprocessing.get_context(start_method())
    folder.mkdir(parents=True, exist_ok=True)
    clock = ctx.Array("d", [-1.0, 0.0, -1.0], lock=False)  # time [s], running, phase
    proc = ctx.Process(
        target=_child,
        args=(dict(document), source, strategy, str(folder), list(command), os.getpid(), clock),
    )
    with _LIVE_LOCK:
        if CANCELLED.is_set():
            raise RunCancelled(f"{strategy}: cancelled before it started")
        started = time.perf_counter()
        proc.start()
        _LIVE.add(proc)
    try:
        while proc.is_alive():
            proc.join(WATCH_PERIOD)
            if watch is not None and clock[0] >= 0:
                watch(clock[0], int(clock[1]), PHASES[int(clock[2])] if clock[2] >= 0 else None)
    finally:
        with _LIVE_LOCK:
            _LIVE.discard(proc)
    if proc.exitcode == 0 and runs.is_complete(folder):
        summary = runs.read_summary(folder)
        summary["timing"]["process_s"] = round(time.perf_counter() - started, 3)
        runs.relative_headers(folder)  # SUMO recorded the temporary folder's name
        runs.write_summary(folder, summary)  # still in the temporary folder
        return summary
    if CANCELLED.is_set():
        raise RunCancelled(f"{strategy}: cancelled")
    error = _error_of(folder, proc.exitcode or 0, clock[0])
    return _failed(folder, document, strategy, error)


def simulate_in_process(scenario: Scenario, strategy: str, folder: Path,
                        command: Sequence[str] = (),
                        watch: Watch | None = None) -> dict[str, Any]:  # fmt: skip
    """:func:`simulate_document` of a loaded scenario."""
    return simulate_document(scenario.resolved(), str(scenario.source), strategy, folder,
                             command, watch)  # fmt: skip


def run_isolated(scenario: Scenario, strategy: str, out: Path, command: Sequence[str] = (),
                 replace: bool = False, watch: Watch | None = None) -> dict[str, Any]:  # fmt: skip
    """One run in its own process, written to ``out`` atomically (temp folder, then rename);
    an existing ``out`` is an error unless ``replace``. A failed run never replaces a
    complete one: it is written to ``<out>.failed`` and ``out`` stays as it was. ``watch``:
    see :func:`simulate_document`."""

    def keep_old(tmp: Path) -> bool:
        return not runs.run_ok(tmp) and runs.run_ok(out)

    inputs = [scenario.source, *paths_in(scenario.resolved())]
    with atomic_dir(out, replace=replace, keep_old_if=keep_old, kind=runs.RUN,
                    inputs=inputs) as tmp:  # fmt: skip
        return simulate_in_process(scenario, strategy, tmp, command, watch)
