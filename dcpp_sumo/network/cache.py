"""Content-keyed disk caches of what is made from network files: the segment maps
(``segments.load_segment_map``) and the net records scenario validation reads
(``sumo_reader.read_net``).

A value is kept in a file of its own under a key (:func:`content_key`): the hash of the
content of the files it is made from (in order), the parameters and the code that makes it
(:func:`code_digest`), so that it is found again while they are unchanged and never once one
changed. The file (:func:`encode`) is a magic line naming the kind of value, the key, a SHA-256
of the payload and the payload: the value as plain data (tuples, lists, dicts, strings, bytes,
numbers, frozensets), pickled; :func:`decode` unpickles builtin data only, so a cache file can
never name a class or a function. :func:`cached` reads the file, else makes the value and
writes it atomically: a file that cannot be read (truncated, damaged, another key or layout) is
made again, one that cannot be written is only a warning.
"""

from __future__ import annotations

import hashlib
import io
import logging
import pickle
from collections.abc import Callable, Iterable
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

from dcpp_sumo import fileio

T = TypeVar("T")


def code_digest(modules: Iterable[ModuleType], extra: str = "") -> bytes:
    """Hash of the source of ``modules`` (a module without a source file: its name) and
    ``extra`` (what else decides the value: tables, library versions)."""
    h = hashlib.sha256()
    for module in modules:
        try:
            h.update(Path(module.__file__).read_bytes())  # type: ignore[arg-type]
        except (OSError, TypeError):
            h.update(module.__name__.encode())
    h.update(extra.encode())
    return h.digest()


def content_key(paths: Iterable[str | Path], code: bytes, params: str, limit: int) -> str:
    """The key (hex) of a value made by ``code`` with ``params`` from the files ``paths``
    (their content, in order; each of at most ``limit`` bytes). InputError when a file cannot
    be read."""
    h = hashlib.sha256(params.encode())
    h.update(code)
    for path in paths:
        data = fileio.read_input_bytes(path, limit)
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def encode(magic: bytes, key: str, state: Any) -> bytes:
    """The cache file of the plain data ``state`` under ``key``."""
    payload = pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
    digest = hashlib.sha256(payload).hexdigest()
    return magic + f"{key}\n{digest}\n".encode() + payload


class _PlainData(pickle.Unpickler):
    """Unpickles builtin data only: a cache file can never name a class or a function."""

    def find_class(self, module: str, name: str):
        raise pickle.UnpicklingError(f"{module}.{name}: not plain data")


def decode(magic: bytes, data: bytes, key: str) -> Any:
    """The plain data of a cache file made by :func:`encode` with ``magic`` under ``key``.
    ValueError (or pickle.UnpicklingError) when the file is not that: another kind or key, a
    damaged payload."""
    head, _, rest = data.partition(b"\n")
    found_key, _, rest = rest.partition(b"\n")
    digest, _, payload = rest.partition(b"\n")
    if head + b"\n" != magic or found_key.decode() != key:
        raise ValueError("not the cached value of these files")
    if hashlib.sha256(payload).hexdigest() != digest.decode():
        raise ValueError("damaged (checksum)")
    return _PlainData(io.BytesIO(payload)).load()


def cached(path: Path, make: Callable[[], T], to_bytes: Callable[[T], bytes],
           from_bytes: Callable[[bytes], T], what: str, log: logging.Logger) -> T:  # fmt: skip
    """The value in the cache file ``path`` (``from_bytes``); else ``make()``, written there
    (``to_bytes``, atomically). A file that cannot be decoded is made again (a warning naming
    ``what``); one that cannot be written is a warning."""
    if path.is_file():
        try:
            return from_bytes(path.read_bytes())
        except Exception as exc:  # whatever a damaged file does to the decoder: make it again
            log.warning("%s: unreadable cached %s, rebuilt (%s)", path, what, exc)
    value = make()
    try:
        with fileio.atomic_path(path) as tmp:
            tmp.write_bytes(to_bytes(value))
    except OSError as exc:
        log.warning("%s: %s not cached: %s", path, what, exc)
    return value
