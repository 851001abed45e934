"""Preparing a user's net for bypass studies: opposite lanes for SUMO's own overtaking.

SUMO drivers overtake through the oncoming lane only where the net has ``<neigh>``
opposites; most imported nets have none. ``prepare_net`` re-runs netconvert with
``--opposites.guess``; ``prepared_net`` caches the result by content hash.
"""

from __future__ import annotations

import gzip
import hashlib
import logging
from pathlib import Path

from dcpp_sumo.errors import NetworkFileError, located
from dcpp_sumo.fileio import atomic_path
from dcpp_sumo.network.netconvert import run_netconvert
from dcpp_sumo.network.sumo_reader import read_net

log = logging.getLogger(__name__)

PREPARE_OPTIONS = (
    "--opposites.guess",
    "true",
    "--opposites.guess.fix-lengths",
    "true",
    "--no-warnings",
    "true",
)
"""netconvert options applied on top of the net's own (its geometry and ids stay)."""


def prepare_net(net: str | Path, out: str | Path) -> Path:
    """Write ``out``: ``net`` re-built by netconvert with :data:`PREPARE_OPTIONS`.

    Raises
    ------
    NetworkFileError
        ``net`` is not a readable SUMO net.
    ToolError
        netconvert failed.
    """
    net, out = Path(net), Path(out)
    read_net(net)  # validates and gives a clear error before netconvert does
    with atomic_path(out) as tmp:
        tmp_net = tmp.with_name(tmp.name + ".net.xml")
        try:
            run_netconvert(["-s", str(net.resolve()), *PREPARE_OPTIONS, "-o", str(tmp_net)])
            tmp_net.replace(tmp)
        finally:
            tmp_net.unlink(missing_ok=True)
    log.info("prepared %s -> %s", net, out)
    return out


def has_opposites(net: str | Path) -> bool:
    """True when ``net`` pairs opposite lanes (``<neigh>``): SUMO's drivers may overtake
    through the oncoming lane there."""
    opener = gzip.open if Path(net).name.endswith(".gz") else open
    tail = b""
    try:
        with opener(net, "rb") as f:
            while chunk := f.read(1 << 20):
                if b"<neigh " in tail + chunk:
                    return True
                tail = chunk[-8:]
    except OSError as exc:
        raise NetworkFileError(located(net, None, f"cannot read: {exc}")) from exc
    return False


def net_digest(net: str | Path) -> str:
    """Content hash of a net file and the preparation options (first 16 hex digits)."""
    h = hashlib.sha256()
    try:
        h.update(Path(net).read_bytes())
    except OSError as exc:
        raise NetworkFileError(located(net, None, f"cannot read: {exc}")) from exc
    h.update(" ".join(PREPARE_OPTIONS).encode())
    return h.hexdigest()[:16]


def prepared_net(net: str | Path, cache_dir: str | Path) -> Path:
    """The prepared version of ``net`` from ``cache_dir``, building it on first use."""
    cached = Path(cache_dir) / f"{Path(net).name.split('.')[0]}-{net_digest(net)}.net.xml"
    if not cached.exists():
        prepare_net(net, cached)
    return cached
