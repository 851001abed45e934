"""The one validation layer of the input files (ODD profiles, scenarios, operator tables,
sweeps): TOML reading and the checks of values, each raising an
:class:`~dcpp_sumo.errors.InputError` with the one-line message ``"<file>: <key path>:
<reason>"``.

Every reader validates with these functions and nothing else, so a rule (what a number is,
how large it may be, what a boolean is) holds in every file alike: ``true``/``false`` only for
booleans (never ``bool("false")``), integers and floats for numbers but never booleans,
magnitudes at most :data:`MAX_NUMBER` (an integer beyond a float's range never crashes a
reader), strings where strings are expected. Rules that need the SUMO net (lanes, edges,
routes) stay with the readers; they raise through :func:`fail` too. Why not pydantic:
docs/architecture.md ("One validation layer").

``source`` is the file named in the message; None leaves it out (a table validated on its
own, located by the caller).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

from dcpp_sumo import fileio
from dcpp_sumo.errors import InputError, located

MAX_NUMBER = 1e15
"""Numbers in the input files are at most this large in magnitude (SUMO keeps times as 64-bit
milliseconds; an integer beyond a float's range must not crash a reader)."""


def fail(source: object | None, key: str | None, reason: str) -> InputError:
    """The error of ``key`` in ``source``: ``"<source>: <key>: <reason>"``."""
    if source is None:
        return InputError(f"{key}: {reason}" if key else reason)
    return InputError(located(source, key, reason))


def read_toml(path: Path) -> dict[str, Any]:
    """A TOML file as a dict: a regular file of bounded size (untrusted input), valid TOML."""
    text = fileio.read_input_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(located(path, None, f"not valid TOML ({exc})")) from exc


def table(value: Any, source: object | None, key: str) -> Mapping[str, Any]:
    """``value`` is a table (a TOML table / dict)."""
    if not isinstance(value, Mapping):
        raise fail(source, key or "(top level)", f"expected a table, got {value!r}")
    return value


def check_keys(value: Any, valid: Collection[str], source: object | None, where: str) -> None:
    """``value`` is a table whose keys are all in ``valid`` (the first unknown one is named,
    with the valid ones)."""
    table(value, source, where)
    unknown = sorted(set(value) - set(valid))
    if unknown:
        prefix = f"{where}." if where else ""
        raise fail(
            source, f"{prefix}{unknown[0]}", f"unknown key (valid: {', '.join(sorted(valid))})"
        )


def section(data: Mapping[str, Any], name: str, valid: Collection[str],
            source: object | None) -> Mapping[str, Any]:  # fmt: skip
    """The table ``data[name]`` (empty when absent), its keys checked."""
    value = data.get(name, {})
    check_keys(value, valid, source, name)
    return value


def required(value: Mapping[str, Any], name: str, source: object | None, where: str,
             hint: str) -> Any:  # fmt: skip
    """``value[name]``; missing: ``"<where>.<name>: missing (<hint>)"``."""
    if name not in value:
        raise fail(source, f"{where}.{name}" if where else name, f"missing ({hint})")
    return value[name]


def number(value: Any, source: object | None, key: str, *, positive: bool = False,
           signed: bool = False, at_most: float | None = None) -> float:  # fmt: skip
    """A finite number as float: ``>= 0`` (``positive``: ``> 0``; ``signed``: any sign),
    at most :data:`MAX_NUMBER` in magnitude (and ``at_most`` when given)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise fail(source, key, f"expected a number, got {value!r}")
    if isinstance(value, int) and abs(value) > MAX_NUMBER:
        raise fail(source, key, f"too large (at most {MAX_NUMBER:g})")
    if not math.isfinite(value):
        raise fail(source, key, f"expected a number, got {value!r}")
    if abs(value) > MAX_NUMBER:
        raise fail(source, key, f"too large (at most {MAX_NUMBER:g}), got {value:g}")
    if positive and value <= 0:
        raise fail(source, key, f"must be > 0, got {value:g}")
    if not positive and not signed and value < 0:
        raise fail(source, key, f"must be >= 0, got {value:g}")
    if at_most is not None and value > at_most:
        raise fail(source, key, f"must be <= {at_most:g}, got {value:g}")
    return float(value)


def integer(value: Any, source: object | None, key: str, *, minimum: int = 0,
            maximum: int | None = None) -> int:  # fmt: skip
    """An integer (not a boolean, not a float) within ``minimum..maximum``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise fail(source, key, f"expected an integer >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise fail(source, key, f"too large: must be <= {maximum}, got {value}")
    return value


def boolean(value: Any, source: object | None, key: str) -> bool:
    """``true`` or ``false`` (TOML booleans only: not 0/1, not "false")."""
    if not isinstance(value, bool):
        raise fail(source, key, f"expected true or false, got {value!r}")
    return value


def string(value: Any, source: object | None, key: str, *, empty: bool = False) -> str:
    """A string (non-empty unless ``empty``)."""
    if not isinstance(value, str) or (not empty and not value):
        kind = "a string" if empty else "a non-empty string"
        raise fail(source, key, f"expected {kind}, got {value!r}")
    return value


def array(value: Any, source: object | None, key: str) -> list[Any]:
    """A list (a TOML array)."""
    if not isinstance(value, list | tuple):
        raise fail(source, key, f"expected a list, got {value!r}")
    return list(value)


def names(value: Any, source: object | None, key: str, valid: Collection[str] | None = None,
          what: str = "name") -> tuple[str, ...]:  # fmt: skip
    """A list of distinct strings (each in ``valid`` when given)."""
    items = array(value, source, key)
    for i, name in enumerate(items):
        if valid is not None and (not isinstance(name, str) or name not in valid):
            listed = ", ".join(valid)
            raise fail(source, f"{key}[{i}]", f"unknown {what} {name!r} (valid: {listed})")
        if not isinstance(name, str) or not name:
            raise fail(source, f"{key}[{i}]", f"expected a {what}, got {name!r}")
        if name in items[:i]:
            raise fail(source, f"{key}[{i}]", f"{name!r} listed twice")
    return tuple(items)


def choice(value: Any, valid: Collection[str], source: object | None, key: str,
           what: str = "value") -> str:  # fmt: skip
    """One of ``valid`` (the message lists them)."""
    if not isinstance(value, str) or value not in valid:
        raise fail(source, key, f"unknown {what} {value!r} (valid: {', '.join(valid)})")
    return value
