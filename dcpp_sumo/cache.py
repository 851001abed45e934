"""Disk caches of what dcpp_sumo makes from input files (docs/guarantees.md, "Disk caches").

A cache is a folder of entries, one file each, of one kind of value (a segment map, a net
record, generated demand, a prepared net; any later kind uses the same class):

- :func:`content_key` is what an entry is built from: the content of its input files, the
  code and tool versions that build it (:func:`code_digest`) and its parameters. The caller
  derives it from the inputs at every read, so an entry is found again while they are
  unchanged and never once one changed.
- An entry is its payload followed by one seal line,
  ``<!-- dcpp_sumo-cache 1 KIND KEY SIZE HMAC -->`` (an XML comment, so an entry of an XML
  file stays a valid XML file that SUMO reads in place). HMAC is an HMAC-SHA256 of kind, key
  and payload under the folder's secret (``.cache-secret``, 32 random bytes readable by its
  owner only): an entry edited by hand, with any checksum recomputed, or copied from another
  folder does not verify.
- :class:`Cache` writes entries atomically (a temporary file in the folder, fsync, rename),
  and reads one only when it is a regular file of at most ``max_bytes`` of payload whose
  seal names this kind and key and verifies; anything else is a damaged entry: one warning,
  and the caller builds the value again (the new entry replaces it).
- A folder that is a symbolic link's target is checked as the real folder. It is refused
  (one warning per folder and process, the caller goes on without the cache) when it, or a
  folder above it, is owned by another user (the root user excepted for the folders above)
  or writable by the group or others without the sticky bit (as ssh refuses such keys); a
  folder without write permission for its owner or on a read-only file system means no
  caching, with one warning.
"""

from __future__ import annotations

import contextlib
import errno
import gc
import hashlib
import hmac
import io
import logging
import os
import pickle
import re
import secrets
import shutil
import stat
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

from dcpp_sumo import fileio

T = TypeVar("T")

SEAL_VERSION = 1
SEAL_MAX = 256
"""No seal line is longer [bytes]: the tail read to find it."""
SECRET_NAME = ".cache-secret"
STALE_AFTER_S = 24 * 3600.0
"""Temporary files and build folders of writers older than this [s] are removed (their
writer was killed)."""
_SEAL = re.compile(
    rb"\n<!-- dcpp_sumo-cache (\d+) (\S+) ([0-9a-f]{64}) (\d+) ([0-9a-f]{64}) -->\n\Z"
)
_CHUNK = 1 << 20
_warned: set[tuple[str, str]] = set()


def code_digest(modules: Iterable[ModuleType], extra: str = "") -> bytes:
    """Hash of the source of ``modules`` (a module without a source file: its name) and
    ``extra`` (what else decides the value: tables, library and tool versions)."""
    h = hashlib.sha256()
    for module in modules:
        try:
            h.update(Path(module.__file__).read_bytes())  # type: ignore[arg-type]
        except (OSError, TypeError):
            h.update(module.__name__.encode())
    h.update(extra.encode())
    return h.digest()


def content_key(paths: Iterable[str | Path], code: bytes, params: str, limit: int) -> str:
    """The key (64 hex digits) of a value made by ``code`` with ``params`` from the files
    ``paths`` (their content, in order; each of at most ``limit`` bytes). InputError when a
    file cannot be read."""
    h = hashlib.sha256(params.encode())
    h.update(code)
    for path in paths:
        data = fileio.read_input_bytes(path, limit)
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def encode(magic: bytes, key: str, state: Any) -> bytes:
    """The plain data ``state`` as bytes: ``magic`` (the kind of value), ``key``, a SHA-256 of
    the pickled data and the data (what a value of :meth:`Cache.cached` is stored as)."""
    payload = pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
    digest = hashlib.sha256(payload).hexdigest()
    return magic + f"{key}\n{digest}\n".encode() + payload


class _PlainData(pickle.Unpickler):
    """Unpickles builtin data only: a cache file can never name a class or a function."""

    def find_class(self, module: str, name: str):
        raise pickle.UnpicklingError(f"{module}.{name}: not plain data")


def decode(magic: bytes, data: bytes, key: str) -> Any:
    """The plain data of bytes made by :func:`encode` with ``magic`` under ``key``. ValueError
    (or pickle.UnpicklingError) when they are not that: another kind or key, damaged data."""
    head, _, rest = data.partition(b"\n")
    found_key, _, rest = rest.partition(b"\n")
    digest, _, payload = rest.partition(b"\n")
    if head + b"\n" != magic or found_key.decode(errors="replace") != key:
        raise ValueError("not the cached value of these files")
    if hashlib.sha256(payload).hexdigest() != digest.decode(errors="replace"):
        raise ValueError("damaged (checksum)")
    collecting = gc.isenabled()
    gc.disable()  # plain data has no cycles: the collector would only rescan what it makes
    try:
        return _PlainData(io.BytesIO(payload)).load()
    finally:
        if collecting:
            gc.enable()


def entry_name(stem: str, key: str, suffix: str) -> str:
    """A plain entry name ``STEM-KEY20SUFFIX`` from a file's ``stem`` (characters other than
    letters, digits and ``_.+-`` become ``_``; at most 80 of them) and the key's first 20
    digits."""
    plain = re.sub(r"[^A-Za-z0-9_.+-]", "_", stem)[:80].lstrip(".+-") or "entry"
    return f"{plain}-{key[:20]}{suffix}"


class _Damaged(Exception):
    """An entry that is not a verified entry of this kind and key (the reason)."""


class Cache:
    """The entries of one ``kind`` (a word: ``segment-map``) in ``folder``, each holding at
    most ``max_bytes`` of payload; warnings go to ``log``. The folder is checked (and made,
    private to its owner, when missing) at the first use; an unusable folder makes every
    ``get`` a miss and every ``put`` a no-op (one warning)."""

    def __init__(self, folder: str | Path, kind: str, max_bytes: int, log: logging.Logger):
        if not re.fullmatch(r"[A-Za-z0-9_.-]{1,32}", kind):
            raise ValueError(f"{kind!r}: a kind is one word of at most 32 characters")
        self.folder, self.kind, self.max_bytes, self.log = Path(folder), kind, max_bytes, log
        self._secret: bytes | None = None
        self._checked = False

    # --- the folder ---------------------------------------------------------------------

    @property
    def usable(self) -> bool:
        """True when entries are read and written (the folder passed the checks)."""
        if not self._checked:
            self._checked = True
            try:
                self._secret = self._open()
            except OSError as exc:  # one warning for a folder above several caches too
                where, reason = exc.filename or self.folder, exc.strerror or str(exc)
                self._warn_once((str(where), reason), f"{where}: not cached: {reason}")
        return self._secret is not None

    def _open(self) -> bytes:
        """Check the folder and those above it (making it when missing, only below folders
        that pass); its secret (made when missing)."""
        uid = os.geteuid()
        if not os.path.lexists(self.folder):  # nothing is made in a refused or read-only one
            base = next(p for p in self.folder.parents if p.exists()).resolve()
            _check_above(base, uid)
            _check_writable(base)
        try:
            self.folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        except FileExistsError as exc:  # a file where the folder would be
            raise OSError(errno.ENOTDIR, "not a folder", str(self.folder)) from exc
        real = self.folder.resolve()
        _check_above(real.parent, uid)  # (a symbolic link may lead elsewhere)
        info = os.stat(real)
        if not stat.S_ISDIR(info.st_mode):
            raise OSError(errno.ENOTDIR, "not a folder", str(real))
        if info.st_uid != uid:
            raise OSError(errno.EPERM, "refused: owned by another user", str(real))
        if info.st_mode & 0o022:
            raise OSError(errno.EPERM, "refused: writable by other users (chmod go-w)", str(real))
        _check_writable(real)
        return self._read_secret()

    def _read_secret(self) -> bytes:
        """The folder's secret: 32 bytes in a regular file owned by us, mode 0600 (made
        atomically when missing: a link of a complete temporary file, the first one wins)."""
        path = self.folder / SECRET_NAME
        if not os.path.lexists(path):
            with self._temporary(SECRET_NAME) as tmp:
                tmp.write_bytes(secrets.token_bytes(32))
                _fsync(tmp)
                with contextlib.suppress(FileExistsError):
                    os.link(tmp, path)
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        try:
            info = os.fstat(fd)
            ok = stat.S_ISREG(info.st_mode) and info.st_uid == os.geteuid()
            if not ok or info.st_mode & 0o077 or info.st_size != 32:
                raise OSError(errno.EPERM, "refused: not a private 32-byte file", str(path))
            return os.read(fd, 32)
        finally:
            os.close(fd)

    def _warn_once(self, what: tuple[str, str], message: str) -> None:
        if what not in _warned:
            _warned.add(what)
            self.log.warning("%s", message)

    def _mac(self, key: str, size: int) -> hmac.HMAC:
        """The HMAC of an entry of ``size`` bytes under ``key``, before its payload."""
        return hmac.new(self._secret or b"", self._seal_head(key, size), "sha256")

    def _path(self, name: str) -> Path:
        if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*", name):
            raise ValueError(f"{name!r}: not a plain entry name")
        return self.folder / name

    # --- reading ------------------------------------------------------------------------

    def _verified(self, name: str, key: str, sink: Callable[[bytes], None] | None) -> Path | None:
        """The entry ``name`` when it verifies as this kind under ``key`` (its payload passed to
        ``sink`` on the way, in chunks); None when missing or damaged (a warning)."""
        if not self.usable:
            return None
        path = self._path(name)
        try:
            fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        except FileNotFoundError:
            return None
        except OSError as exc:
            return self._damaged(path, exc.strerror or str(exc))
        try:
            size, sealed = self._check_seal(fd, key)
            mac = self._mac(key, size)
            os.lseek(fd, 0, os.SEEK_SET)
            left = size
            while left > 0 and (chunk := os.read(fd, min(_CHUNK, left))):
                mac.update(chunk)
                if sink is not None:
                    sink(chunk)
                left -= len(chunk)
            if left or not hmac.compare_digest(mac.hexdigest().encode(), sealed):
                raise _Damaged("does not verify (edited, or made under another secret)")
        except _Damaged as exc:
            return self._damaged(path, str(exc))
        except OSError as exc:
            return self._damaged(path, exc.strerror or str(exc))
        finally:
            os.close(fd)
        return path

    def _check_seal(self, fd: int, key: str) -> tuple[int, bytes]:
        """The payload size and the HMAC (hex) the seal at the end of the open entry ``fd``
        states; _Damaged when there is no seal of this kind and key."""
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_uid != os.geteuid():
            raise _Damaged("not a regular file of the cache's owner")
        if info.st_size > self.max_bytes + SEAL_MAX:
            raise _Damaged(f"larger than the limit of {self.max_bytes / 2**20:g} MiB, not read")
        tail_at = max(0, info.st_size - SEAL_MAX)
        os.lseek(fd, tail_at, os.SEEK_SET)
        tail = os.read(fd, SEAL_MAX)
        found = _SEAL.search(tail)
        if found is None:
            raise _Damaged("no seal (truncated, or not written by dcpp_sumo)")
        version, kind, found_key, size, mac = found.groups()
        if int(version) != SEAL_VERSION or kind.decode() != self.kind:
            raise _Damaged("another kind or version of entry")
        if found_key.decode() != key:
            raise _Damaged("made from other inputs")
        if int(size) != tail_at + found.start():
            raise _Damaged("truncated or extended")
        return int(size), mac

    def _damaged(self, path: Path, reason: str) -> None:
        self.log.warning("%s: damaged cached %s (%s), rebuilt", path, self.kind, reason)
        return None

    def get_bytes(self, name: str, key: str) -> bytes | None:
        """The payload of the verified entry ``name`` under ``key``; None: build the value."""
        chunks: list[bytes] = []
        return b"".join(chunks) if self._verified(name, key, chunks.append) else None

    def get_file(self, name: str, key: str) -> Path | None:
        """The verified entry ``name`` under ``key`` as a file (an XML file with its seal
        comment at the end) to be read in place; None: build it."""
        return self._verified(name, key, None)

    def copy(self, name: str, key: str, out: Path) -> bool:
        """Copy the payload of the entry ``name`` under ``key`` to ``out`` (atomically) when
        it verifies, in one pass; False (``out`` untouched): build it."""
        if not self.usable or not os.path.lexists(self._path(name)):
            return False
        try:
            with fileio.atomic_path(out) as tmp, open(tmp, "wb") as f:
                if self._verified(name, key, f.write) is None:
                    raise _Miss
        except _Miss:
            return False
        return True

    # --- writing ------------------------------------------------------------------------

    def _seal_head(self, key: str, size: int) -> bytes:
        return f"{SEAL_VERSION} {self.kind} {key} {size}\n".encode()

    def _seal(self, key: str, size: int, mac: hmac.HMAC) -> bytes:
        return f"\n<!-- dcpp_sumo-cache {SEAL_VERSION} {self.kind} {key} {size} ".encode() + (
            mac.hexdigest().encode() + b" -->\n"
        )

    @contextlib.contextmanager
    def _temporary(self, name: str) -> Iterator[Path]:
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".part", dir=self.folder)
        os.close(fd)
        try:
            yield Path(tmp)
        finally:
            Path(tmp).unlink(missing_ok=True)

    def _write_failed(self, name: str, exc: OSError) -> None:
        self._warn_once(
            (str(self.folder), "write"),
            f"{self.folder / name}: {self.kind} not cached: {exc.strerror or exc}",
        )

    def _too_large(self, name: str) -> None:
        limit = f"{self.max_bytes / 2**20:g} MiB"
        message = f"{self.folder / name}: {self.kind} not cached: larger than {limit}"
        self._warn_once((str(self.folder), "size"), message)

    def put_bytes(self, name: str, key: str, payload: bytes) -> None:
        """Store ``payload`` as the entry ``name`` under ``key`` (atomically; a failure or a
        payload above ``max_bytes`` is one warning)."""
        if not self.usable:
            return
        if len(payload) > self.max_bytes:
            self._too_large(name)
            return
        self._remove_stale()
        mac = self._mac(key, len(payload))
        mac.update(payload)
        try:
            with self._temporary(name) as tmp:
                tmp.write_bytes(payload + self._seal(key, len(payload), mac))
                self._replace(tmp, name)
        except OSError as exc:
            self._write_failed(name, exc)

    def put_file(self, name: str, key: str, source: Path) -> Path | None:
        """Move ``source`` (a file in :meth:`build_dir`) into the entry ``name`` under ``key``,
        sealed (atomically); the entry, or None when it is not cached (one warning; ``source``
        is left as it is)."""
        if not self.usable:
            return None
        size = source.stat().st_size
        if size > self.max_bytes:
            self._too_large(name)
            return None
        mac = self._mac(key, size)
        try:
            with open(source, "r+b") as f:
                while chunk := f.read(_CHUNK):
                    mac.update(chunk)
                f.write(self._seal(key, size, mac))
            self._replace(source, name)
        except OSError as exc:
            self._write_failed(name, exc)
            return None
        return self.folder / name

    def _replace(self, tmp: Path, name: str) -> None:
        _fsync(tmp)
        os.replace(tmp, self._path(name))
        fd = os.open(self.folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    @contextlib.contextmanager
    def build_dir(self, fallback: Path | None) -> Iterator[Path]:
        """A new private folder to build an entry's files in (tools write only relative names
        there, so an entry names no other folder): inside the cache, or inside ``fallback``
        when the cache is unusable (None: the system's temporary folder). Removed afterwards
        with whatever is left in it."""
        where = self.folder if self.usable else fallback
        if self.usable:
            self._remove_stale()
        with tempfile.TemporaryDirectory(prefix=".build-", dir=where) as work:
            yield Path(work)

    def _remove_stale(self) -> None:
        """Remove temporary files and build folders older than :data:`STALE_AFTER_S`."""
        limit = time.time() - STALE_AFTER_S
        with contextlib.suppress(OSError), os.scandir(self.folder) as found:
            for entry in found:
                stale = entry.name.startswith(".") and entry.name.endswith(".part")
                stale = stale or entry.name.startswith(".build-")
                with contextlib.suppress(OSError):
                    if stale and entry.stat(follow_symlinks=False).st_mtime < limit:
                        if entry.is_dir(follow_symlinks=False):
                            shutil.rmtree(entry.path, ignore_errors=True)
                        else:
                            os.unlink(entry.path)

    # --- read, else make ----------------------------------------------------------------

    def cached(self, name: str, key: str, make: Callable[[], T], to_bytes: Callable[[T], bytes],
               from_bytes: Callable[[bytes], T]) -> T:  # fmt: skip
        """The value of the entry ``name`` under ``key`` (``from_bytes``); else ``make()``,
        stored there (``to_bytes``). An entry that verifies but cannot be decoded is damaged
        too (one warning, made again)."""
        data = self.get_bytes(name, key)
        if data is not None:
            try:
                return from_bytes(data)
            except Exception as exc:  # whatever damaged data does to the decoder: make it again
                self._damaged(self._path(name), f"cannot be decoded: {exc}")
        value = make()
        self.put_bytes(name, key, to_bytes(value))
        return value


def _check_above(folder: Path, uid: int) -> None:
    """OSError when ``folder`` (a real path) or one above it is owned by neither ``uid`` nor
    root, or writable by other users without the sticky bit: they could put another folder
    in the cache's place."""
    for up in (folder, *folder.parents):
        info = os.stat(up)
        if info.st_uid not in (uid, 0):
            raise OSError(errno.EPERM, "refused: a folder of the cache's path is owned by "
                          "another user", str(up))  # fmt: skip
        if info.st_mode & 0o022 and not info.st_mode & stat.S_ISVTX:
            raise OSError(errno.EPERM, "refused: a folder of the cache's path is writable by "
                          "other users", str(up))  # fmt: skip


def _check_writable(folder: Path) -> None:
    """OSError (read-only) when ``folder`` has no write permission for its owner (what its
    owner asked for, even when root could write) or is on a read-only file system."""
    if not os.stat(folder).st_mode & stat.S_IWUSR or os.statvfs(folder).f_flag & os.ST_RDONLY:
        raise OSError(errno.EROFS, "read-only", str(folder))


class _Miss(Exception):
    """Raised inside :meth:`Cache.copy` to drop the partial copy."""


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
