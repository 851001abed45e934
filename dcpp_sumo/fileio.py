"""Writing output files and folders atomically, never replacing a user file silently.

Every writer goes through here so that an interrupted command leaves either the old file
or the complete new one, never a half-written file.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from dcpp_sumo.errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


MAX_INPUT_BYTES = 64 * 1024 * 1024
"""Input files (scenarios, profiles, sweeps, response-time tables) larger than this are
refused: a file that travels between people is untrusted."""


def read_input_bytes(path: str | Path, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes; InputError naming the file and
    the reason otherwise (a folder, a device such as /dev/zero, a FIFO, missing, too large)."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError as exc:
        raise InputError(f"{path}: file not found") from exc
    except OSError as exc:
        raise InputError(f"{path}: cannot be read ({exc.strerror})") from exc
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise InputError(f"{path}: {kind}, expected a file")
        chunks, size = [], info.st_size
        while size <= limit and (chunk := os.read(fd, 1 << 20)):
            chunks.append(chunk)
            size = sum(map(len, chunks))
    finally:
        os.close(fd)
    if size > limit:
        raise InputError(f"{path}: larger than {limit / (1024 * 1024):g} MiB")
    return b"".join(chunks)


def read_input_text(path: str | Path, limit: int = MAX_INPUT_BYTES) -> str:
    """:func:`read_input_bytes` decoded as UTF-8 (a byte-order mark is dropped)."""
    try:
        return read_input_bytes(path, limit).decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a UTF-8 text file (byte {exc.start})") from exc


def check_writable(path: Path, force: bool) -> None:
    """Refuse to replace an existing file unless ``force`` (the parent folder is made only
    when the file is written)."""
    if path.exists() and not force:
        raise InputError(f"{path}: exists already (use --force to replace it)")
    if path.exists() and path.is_dir():
        raise InputError(f"{path}: is a folder, expected a file path")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"{parent}: is a file, expected a folder")
            break


@contextlib.contextmanager
def _parents(path: Path) -> Iterator[None]:
    """Make the missing parent folders of ``path``; remove those still empty if the block
    fails (a failed command leaves no folders behind)."""
    made = [p for p in reversed(path.parents) if not p.exists()]
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        yield
    except BaseException:
        for folder in reversed(made):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only when empty
        raise


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` when the block succeeds."""
    path = Path(path)
    with _parents(path):
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        tmp_path = Path(tmp)
        try:
            yield tmp_path
            os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600 files
            os.replace(tmp_path, path)
        finally:
            tmp_path.unlink(missing_ok=True)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON atomically."""
    return write_text(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


@contextlib.contextmanager
def atomic_dir(path: str | Path, replace: bool = False,
               keep_old_if=None) -> Iterator[Path]:  # fmt: skip
    """Yield a temporary folder beside ``path``, renamed to ``path`` when the block succeeds.

    An existing ``path`` is an error unless ``replace`` (then it is swapped out only after
    the new folder is complete). While the block runs, ``path`` is locked: a second writer
    of the same ``path`` (another process, at the same time) fails at once with InputError.
    ``keep_old_if(tmp)``: when it is true of the finished new folder (a failed run), an
    existing ``path`` is kept and the new folder is put beside it as ``<path>.failed``.
    """
    path = Path(path)
    with _parents(path), _locked(path):
        if path.exists() and not replace:
            raise InputError(f"{path}: exists already (choose another --out or remove it)")
        _remove_stale(path)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
        try:
            yield tmp
            os.chmod(tmp, 0o777 & ~_umask())
            if path.exists() and keep_old_if is not None and keep_old_if(tmp):
                _swap_in(tmp, path.with_name(f"{path.name}.failed"))
            else:
                _swap_in(tmp, path)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


def _remove_stale(path: Path) -> None:
    """Remove the temporary folders of earlier writers of ``path`` that were killed (only
    called while holding ``path``'s lock: no live writer owns one)."""
    prefix = f".{path.name}."
    for stale in path.parent.iterdir():
        if stale.name.startswith(prefix) and stale.name.endswith(".tmp") and stale.is_dir():
            shutil.rmtree(stale, ignore_errors=True)


def _swap_in(new: Path, path: Path) -> None:
    """Rename ``new`` onto ``path``, the old ``path`` (if any) removed only afterwards."""
    if path.exists():
        old = path.with_name(f".{path.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(path, old)
        os.replace(new, path)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(new, path)


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive lock on ``path`` (the lock file ``.<name>.lock`` beside it, removed at the
    end); InputError at once when another process holds it."""
    lock = path.with_name(f".{path.name}.lock")
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                raise InputError(f"{path}: is being written by another run") from exc
            raise
        try:  # the holder before us may have removed the file after we opened it
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lock)
        os.close(fd)
