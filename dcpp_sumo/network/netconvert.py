"""Running SUMO's netconvert from the ``eclipse-sumo`` package."""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
from pathlib import Path

from dcpp_sumo.errors import ToolError

log = logging.getLogger(__name__)


def sumo_binary(name: str) -> Path:
    """Path of a SUMO binary (``netconvert``, ``sumo``, ...).

    Looks in the ``eclipse-sumo`` package first, then ``$SUMO_HOME/bin``, then ``PATH``.
    """
    candidates: list[Path] = []
    try:
        import sumo  # the eclipse-sumo package

        candidates.append(Path(sumo.SUMO_HOME) / "bin" / name)
    except ImportError:
        pass
    if os.environ.get("SUMO_HOME"):
        candidates.append(Path(os.environ["SUMO_HOME"]) / "bin" / name)
    found = shutil.which(name)
    if found:
        candidates.append(Path(found))
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return path
    raise ToolError(f"{name}: not found (install the eclipse-sumo package or set SUMO_HOME)")


def run_netconvert(args: list[str], cwd: Path | None = None) -> str:
    """Run netconvert with ``args``; return its stderr (warnings). Raise ToolError on failure."""
    cmd = [str(sumo_binary("netconvert")), *args]
    log.debug("running %s", " ".join(cmd))
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise ToolError(f"netconvert failed (exit {proc.returncode}): {' | '.join(tail)}")
    return proc.stderr
