"""Where the bundled data are: networks, ODD profiles, scenarios and sweeps.

This module is the only one that knows. Two layouts hold the same four folders side by side,
so the relative paths inside the files (a scenario's ``net = "../networks/..."``, a sweep's
``scenario = "../scenarios/..."``) hold in both:

- an installed wheel (``pip install .``): package data in ``dcpp_sumo/data/networks``,
  ``dcpp_sumo/data/odd_profiles``, ``dcpp_sumo/data/scenarios`` and ``dcpp_sumo/data/sweeps``,
  found through :mod:`importlib.resources` (``pyproject.toml`` maps the repository's top-level
  folders there);
- a clone or an editable install (``pip install -e .``): the repository's top-level
  ``networks/``, ``odd_profiles/``, ``scenarios/`` and ``sweeps/``.

The package data come first. The package must be installed as plain files (not zipped): SUMO
reads the networks by file name.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from dcpp_sumo.errors import DcppError, InputError

KINDS = ("networks", "odd_profiles", "scenarios", "sweeps")
"""The bundled folders."""
_SUFFIX = {"odd_profiles": ".toml", "scenarios": ".toml", "sweeps": ".toml"}


def source_checkout() -> Path | None:
    """The repository root when ``dcpp_sumo`` is imported from a clone (editable install or
    the source tree), else None: the folder above the package, if it holds ``pyproject.toml``
    and the bundled folders."""
    root = Path(__file__).resolve().parents[1]
    if (root / "pyproject.toml").is_file() and all((root / k).is_dir() for k in KINDS):
        return root
    return None


def _packaged() -> Path | None:
    data = resources.files("dcpp_sumo") / "data"
    if not isinstance(data, Path):  # a zip import: SUMO cannot open files inside it
        return None
    return data if all((data / k).is_dir() for k in KINDS) else None


def data_root() -> Path:
    """The folder that holds ``networks/``, ``odd_profiles/``, ``scenarios/`` and ``sweeps/``.

    Raises
    ------
    DcppError
        Neither the package data nor a source checkout is there (a broken installation).
    """
    root = _packaged() or source_checkout()
    if root is None:
        raise DcppError(
            f"bundled data not found: neither {Path(__file__).parent / 'data'} nor a source "
            "checkout holds networks/, odd_profiles/, scenarios/ and sweeps/ (reinstall "
            "dcpp-sumo from a wheel, or install a clone with pip install -e .)"
        )
    return root


def folder(kind: str) -> Path:
    """The bundled folder ``kind`` (one of :data:`KINDS`)."""
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r} (valid: {', '.join(KINDS)})")
    return data_root() / kind


def names(kind: str) -> list[str]:
    """The bundled networks (folder names) or profiles, scenarios, sweeps (file stems)."""
    base = folder(kind)
    if kind == "networks":
        return sorted(p.name for p in base.iterdir() if (p / "net.net.xml").is_file())
    return sorted(p.stem for p in base.glob(f"*{_SUFFIX[kind]}"))


def _find(kind: str, name: str) -> Path:
    known = names(kind)
    if name not in known:
        what = {"odd_profiles": "ODD profile"}.get(kind, kind[:-1])
        raise InputError(f"{name}: no bundled {what} of that name (bundled: {', '.join(known)})")
    return folder(kind) / (name if kind == "networks" else name + _SUFFIX[kind])


def network(name: str) -> Path:
    """The folder of bundled network ``name`` (``net.net.xml``, ``<name>.add.xml``, sources)."""
    return _find("networks", name)


def profile(name: str) -> Path:
    """The bundled ODD profile ``name`` (``odd_profiles/<name>.toml``)."""
    return _find("odd_profiles", name)


def scenario(name: str) -> Path:
    """The bundled scenario ``name`` (``scenarios/<name>.toml``)."""
    return _find("scenarios", name)


def sweep(name: str) -> Path:
    """The bundled sweep ``name`` (``sweeps/<name>.toml``)."""
    return _find("sweeps", name)


def cache_root() -> Path:
    """Where the caches are (prepared nets, generated demand, segment maps, net records):
    ``$DCPP_SUMO_CACHE`` (read when used, so setting it after import takes effect), else
    ``~/.cache/dcpp_sumo``."""
    return Path(os.environ.get("DCPP_SUMO_CACHE", Path.home() / ".cache" / "dcpp_sumo"))


def segment_cache() -> Path:
    """Segment maps, by the content of the net and additional files and the code that builds
    them (``segments.load_segment_map``)."""
    return cache_root() / "segments"


def profile_cache() -> Path:
    """What a segment map and an ODD profile make (the drivable area without obstacles, Phase
    I's cost graph), by the map's key, the profile's values and the code
    (``dcpp.profile_cache``)."""
    return cache_root() / "graphs"


def net_cache() -> Path:
    """The records of the nets scenario validation has read (``sumo_reader.read_net``), by
    net content and reader code."""
    return cache_root() / "nets"
