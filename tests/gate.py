"""A gate for runs in other processes (``DCPP_SUMO_PAUSE``, docs/runs.md): the runs stop at a
simulated time until the test lets them go, so a test acts on a run at a known point without
sleeping or polling."""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterator
from pathlib import Path

from dcpp_sumo.run.loop import PAUSE_ENV

HANG_GUARD = 900.0
"""[s] Only against a hung test: a run that never reaches the gate fails the test."""


def gate(tmp_path: Path, at: float) -> tuple[Path, dict[str, str]]:
    """A named pipe in ``tmp_path`` and the environment that makes runs wait on it at ``at``
    [s, simulated]."""
    fifo = tmp_path / "gate"
    os.mkfifo(fifo)
    return fifo, {PAUSE_ENV: f"{at:g}:{fifo}"}


@contextlib.contextmanager
def held(fifo: Path) -> Iterator[list[int]]:
    """Enter once a run stands at the gate (its open for reading meets ours for writing); the
    runs there wait until the block ends. Yields the ids of the processes waiting there."""
    box: dict[str, int] = {}
    opener = threading.Thread(target=lambda: box.update(fd=os.open(fifo, os.O_WRONLY)),
                              daemon=True)  # fmt: skip
    opener.start()
    opener.join(HANG_GUARD)
    assert "fd" in box, f"no run reached the gate {fifo}"
    try:
        yield readers(fifo)
    finally:
        os.close(box["fd"])


def open_for_good(fifo: Path) -> None:
    """From now on runs pass the gate without waiting: a plain empty file takes the pipe's
    place (call inside :func:`held`: the runs that opened the pipe meanwhile go on when the
    block ends)."""
    plain = fifo.with_name(fifo.name + ".open")
    plain.write_bytes(b"")
    os.replace(plain, fifo)


def readers(fifo: Path) -> list[int]:
    """The processes (but this one) with ``fifo`` open (from /proc)."""
    target = os.stat(fifo)
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        with contextlib.suppress(OSError):
            for fd in (proc / "fd").iterdir():
                with contextlib.suppress(OSError):
                    if os.path.samestat(os.stat(fd), target):
                        found.append(int(proc.name))
                        break
    return found
