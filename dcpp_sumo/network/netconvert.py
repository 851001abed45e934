"""Finding and running SUMO's binaries and tools (netconvert, randomTrips) from ``eclipse-sumo``."""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
from pathlib import Path

from dcpp_sumo.errors import ToolError

log = logging.getLogger(__name__)


def _sumo_homes() -> list[Path]:
    """SUMO installations: the ``eclipse-sumo`` package first, then ``$SUMO_HOME``."""
    homes: list[Path] = []
    try:
        import sumo  # the eclipse-sumo package

        homes.append(Path(sumo.SUMO_HOME))
    except ImportError:
        pass
    if os.environ.get("SUMO_HOME"):
        homes.append(Path(os.environ["SUMO_HOME"]))
    return homes


def sumo_binary(name: str) -> Path:
    """Path of a SUMO binary (``netconvert``, ``sumo``, ...): a SUMO installation's ``bin``
    (``eclipse-sumo``, then ``$SUMO_HOME``), then ``PATH``."""
    candidates = [home / "bin" / name for home in _sumo_homes()]
    found = shutil.which(name)
    if found:
        candidates.append(Path(found))
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return path
    raise ToolError(f"{name}: not found (install the eclipse-sumo package or set SUMO_HOME)")


def sumo_tool(name: str) -> Path:
    """Path of a script in SUMO's ``tools`` folder (``randomTrips.py``, ...)."""
    for home in _sumo_homes():
        path = home / "tools" / name
        if path.is_file():
            return path
    raise ToolError(f"{name}: not found in SUMO's tools (install eclipse-sumo or set SUMO_HOME)")


def run_tool(
    args: list[str], what: str, cwd: Path | None = None, env: dict[str, str] | None = None
) -> str:
    """Run a SUMO binary or tool command line; return stderr. ToolError with the tail on failure."""
    log.debug("running %s", " ".join(args))
    proc = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise ToolError(f"{what} failed (exit {proc.returncode}): {' | '.join(tail)}")
    return proc.stderr


def run_netconvert(args: list[str], cwd: Path | None = None) -> str:
    """Run netconvert with ``args``; return its stderr (warnings). Raise ToolError on failure."""
    return run_tool([str(sumo_binary("netconvert")), *args], "netconvert", cwd)


def tool_version(*names: str) -> str:
    """What identifies the SUMO binaries and tools ``names`` for the disk caches (what they
    make is part of a cache key): each one's path, size and modification time."""
    parts = []
    for name in names:
        path = sumo_tool(name) if name.endswith(".py") else sumo_binary(name)
        info = path.stat()
        parts.append(f"{path} {info.st_size} {info.st_mtime_ns}")
    return "; ".join(parts)
