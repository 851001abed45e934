"""Preparing a user's net for bypass studies: opposite lanes for SUMO's own overtaking.

SUMO drivers overtake through the oncoming lane only where the net has ``<neigh>``
opposites; most imported nets have none. ``prepare_net`` re-runs netconvert with
``--opposites.guess``; ``prepared_net`` caches the result (:mod:`dcpp_sumo.cache`).
"""

from __future__ import annotations

import gzip
import logging
import shutil
import sys
import tempfile
from pathlib import Path

from dcpp_sumo import cache
from dcpp_sumo.errors import InputError, NetworkFileError, located
from dcpp_sumo.fileio import atomic_path
from dcpp_sumo.network.netconvert import run_netconvert, tool_version
from dcpp_sumo.network.sumo_reader import MAX_XML_BYTES, read_net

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


MAX_CACHED_BYTES = MAX_XML_BYTES
"""A prepared net larger than this [bytes] is not cached (nor read from the cache)."""
CACHE_FORMAT = 1
"""Version of how prepared nets are made and named (part of the key)."""


def cache_key(net: str | Path) -> str:
    """The key a prepared net is cached under: the net's content, :data:`PREPARE_OPTIONS`,
    netconvert (path, size, time) and this module's code. NetworkFileError when unreadable."""
    code = cache.code_digest((sys.modules[__name__],), tool_version("netconvert"))
    params = f"{CACHE_FORMAT} {' '.join(PREPARE_OPTIONS)}"
    try:
        return cache.content_key((net,), code, params, MAX_XML_BYTES)
    except InputError as exc:
        raise NetworkFileError(str(exc)) from exc


def prepared_net(net: str | Path, cache_dir: str | Path, scratch: Path | None = None) -> Path:
    """The prepared version of ``net``: from the cache folder ``cache_dir``, else built there
    (netconvert run in a build folder of the cache with relative names, so the file names no
    other folder). When the cache cannot hold it (refused, read-only, too large: one warning)
    it is built into ``scratch`` (a folder; None: a new temporary folder of the system)."""
    net = Path(net)
    key = cache_key(net)
    store = cache.Cache(cache_dir, "prepared-net", MAX_CACHED_BYTES, log)
    name = cache.entry_name(net.name.split(".")[0], key, ".net.xml")
    hit = store.get_file(name, key)
    if hit is not None:
        return hit
    read_net(net)  # validates and gives a clear error before netconvert does
    if scratch is not None:
        scratch.mkdir(parents=True, exist_ok=True)
    with store.build_dir(scratch) as work:
        source = work / ("source.net.xml.gz" if net.name.endswith(".gz") else "source.net.xml")
        source.symlink_to(net.resolve())
        run_netconvert(["-s", source.name, *PREPARE_OPTIONS, "-o", "prepared.net.xml"], cwd=work)
        entry = store.put_file(name, key, work / "prepared.net.xml")
        if entry is not None:
            log.info("prepared %s -> %s", net, entry)
            return entry
        scratch = Path(tempfile.mkdtemp(prefix="dcpp_sumo-")) if scratch is None else scratch
        out = scratch / f"prepared-{name}"
        shutil.move(work / "prepared.net.xml", out)
    log.info("prepared %s -> %s (not cached)", net, out)
    return out
