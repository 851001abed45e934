"""Writing output files and folders atomically, never replacing a user file silently.

Every writer goes through here so that an interrupted command leaves either the old file
or the complete new one, never a half-written file.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import logging
import os
import re
import shutil
import signal
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dcpp_sumo.errors import InputError, located

log = logging.getLogger(__name__)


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


def check_writable(path: Path, force: bool, inputs: Iterable[Path] = ()) -> None:
    """Refuse to replace an existing file unless ``force``, and never one of ``inputs`` (the
    files the command reads); the parent folder is made only when the file is written."""
    if path.exists() and any(path.resolve() == Path(i).resolve() for i in inputs):
        raise InputError(f"{path}: is an input of this command: --force never replaces it")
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


# --- output folders: locations, markers, the lock and the recoverable swap -------------------

MARKER = ".dcpp-sumo.json"
"""The file in every folder dcpp-sumo writes whole: its kind and, for a folder written in one
piece, every file it held (``--force`` replaces only such a folder, holding nothing else)."""
FAULT_ENV = "DCPP_SUMO_FAULT_AT"
"""Testing hook: a step of the folder swap (:data:`SWAP_STEPS`); the process kills itself
with SIGKILL there, as a crash or a killed machine would stop it."""
SWAP_STEPS = ("before-first-rename", "after-commit", "between-renames", "before-cleanup")
OWN_SUFFIX_BYTES = 14
"""The most a name beside an output folder adds to its name (``.NAME.XXXXXXXX.tmp``)."""
PATH_MAX = 4096
INSIDE_MARGIN = 512
"""Bytes kept for the paths inside an output folder (subfolders, copied inputs)."""
MAX_MARKER_BYTES = 16 * 1024 * 1024
_TMP_TAIL = re.compile(r"\.[a-z0-9_]{8}\.tmp")  # what tempfile.mkdtemp adds to our prefix
_LEFTOVER = re.compile(r"\.(.+)(?:\.new|\.old|\.[a-z0-9_]{8}\.tmp)")


@dataclass(frozen=True)
class Kind:
    """A kind of folder dcpp-sumo writes (a run, a report, a sweep). ``legacy``: sets of
    paths whose presence marks a folder of this kind written before markers existed."""

    name: str
    legacy: tuple[tuple[str, ...], ...] = ()


FOLDER = Kind("folder")


def _shown(path: Path) -> str:
    text = str(path)
    return text if len(text) <= 120 else f"{text[:60]}...{text[-40:]}"


def _name_max(folder: Path) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def check_out_folder(path: Path, option: str, whole: bool = True) -> None:
    """Refuse, before anything runs, an output folder ``path`` that cannot be written: a name
    or path too long, a file or a dangling symbolic link on the way, a read-only or otherwise
    unwritable place; ``whole``: the folder is written whole beside itself and swapped in (a
    run, a report), so it must not be a symbolic link either."""
    path = Path(path)
    if path.name in ("", ".", ".."):
        raise InputError(located(path, option, "name the folder to write (not . or ..)"))
    absolute = Path(os.path.abspath(path))
    if len(os.fsencode(absolute)) > PATH_MAX - INSIDE_MARGIN:
        size, most = len(os.fsencode(absolute)), PATH_MAX - INSIDE_MARGIN
        reason = f"path too long ({size} bytes; at most {most} for an output folder)"
        raise InputError(located(_shown(path), option, reason))
    for p in (path, *path.parents):
        try:
            info = os.lstat(p)
        except (FileNotFoundError, NotADirectoryError):  # a file above: found further up
            continue
        except OSError as exc:
            raise InputError(located(_shown(p), option, _os_reason(exc))) from exc
        if stat.S_ISLNK(info.st_mode):
            if not p.exists():
                raise InputError(located(p, option, f"is a symbolic link to {os.readlink(p)}, "
                                         "which does not exist"))  # fmt: skip
            if p == path and whole:
                raise InputError(located(p, option, "is a symbolic link: give the folder itself"))
        if not p.is_dir():
            raise InputError(located(p, option, "is a file, expected a folder"))
        _check_names(path, p, option)
        _check_writable(p.parent if p == path and whole else p, option)
        return


def _check_names(path: Path, existing: Path, option: str) -> None:
    """The folders to make below ``existing`` fit the file system's name length, and so does
    ``path``'s name with the names beside it (:data:`OWN_SUFFIX_BYTES` longer)."""
    limit = _name_max(existing)
    missing = Path(os.path.abspath(path)).parts[len(Path(os.path.abspath(existing)).parts) :]
    for part in (*missing[:-1], path.name):
        most = limit - OWN_SUFFIX_BYTES if part == path.name else limit
        size = len(os.fsencode(part))
        if size > most:
            beside = f", as the names beside it add {OWN_SUFFIX_BYTES}" if most < limit else ""
            reason = f"name too long ({size} bytes; at most {most}{beside})"
            raise InputError(located(_shown(path), option, reason))


def _check_writable(folder: Path, option: str) -> None:
    if os.statvfs(folder).f_flag & os.ST_RDONLY:
        raise InputError(located(folder, option, "read-only file system: cannot write there"))
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(located(folder, option, "permission denied: cannot write there"))


def _os_reason(exc: OSError) -> str:
    return (exc.strerror or str(exc)).lower()


def paths_in(document: Any) -> list[Path]:
    """Every absolute path named by a string of ``document`` (nested dicts and lists): the
    input files of a resolved scenario."""
    if isinstance(document, dict):
        return [p for value in document.values() for p in paths_in(value)]
    if isinstance(document, list | tuple):
        return [p for value in document for p in paths_in(value)]
    if isinstance(document, str) and os.path.isabs(document) and "\n" not in document:
        return [Path(document)]
    return []


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The marker of ``folder`` (a JSON object), or None when it has none readable."""
    try:
        data = json.loads(read_input_bytes(Path(folder) / MARKER, MAX_MARKER_BYTES))
    except (InputError, ValueError, RecursionError):
        return None
    return data if isinstance(data, dict) and isinstance(data.get("kind"), str) else None


def write_marker(folder: Path, kind: Kind, whole: bool = True) -> None:
    """Mark ``folder`` as written by dcpp-sumo as a ``kind``; ``whole``: list its files (a
    folder written in one piece; a sweep folder grows and lists none)."""
    data: dict[str, Any] = {"schema": 1, "kind": kind.name}
    if whole:
        data["files"] = _listing(Path(folder))
    write_json(Path(folder) / MARKER, data)


def kind_of(folder: Path, expected: Kind) -> str | None:
    """The kind ``folder`` was written as: its marker's, else ``expected.name`` when it holds
    a legacy set of ``expected``, else None (not a folder dcpp-sumo wrote)."""
    marker = read_marker(folder)
    if marker is not None:
        return marker["kind"]
    legacy = any(all(os.path.lexists(Path(folder) / p) for p in paths) for paths in expected.legacy)
    return expected.name if legacy else None


def _listing(folder: Path) -> list[str]:
    """The files (and links) under ``folder``, relative, without following links."""
    out = []
    for top, dirs, files in os.walk(folder):
        rel = Path(top).relative_to(folder)
        out += [(rel / f).as_posix() for f in files]
        out += [(rel / d).as_posix() for d in dirs if os.path.islink(os.path.join(top, d))]
    return sorted(p for p in out if p != MARKER)


def check_replaceable(path: Path, kind: Kind, inputs: Iterable[Path] = ()) -> None:
    """InputError unless ``--force`` may replace the existing folder ``path`` with a new
    ``kind``: it holds neither the current folder nor one of ``inputs``, dcpp-sumo wrote it
    as a ``kind`` and it holds no file dcpp-sumo did not write there."""
    target = Path(path).resolve()
    for given in (Path.cwd(), *inputs):
        held = Path(given).resolve()
        if held == target or target in held.parents:
            what = ("is the current folder or holds it" if given == Path.cwd()
                    else f"holds an input of this command ({given})")  # fmt: skip
            raise InputError(located(path, "--out", f"{what}: --force never replaces it"))
    found = kind_of(path, kind)
    if found is None:
        raise InputError(located(path, "--out", f"not written by dcpp-sumo as a {kind.name} "
                                 f"folder (no {MARKER}): --force replaces only such a folder; "
                                 "choose another --out"))  # fmt: skip
    if found != kind.name:
        reason = f"holds a {found} written by dcpp-sumo, not a {kind.name}"
        raise InputError(located(path, "--out", f"{reason}: --force replaces only a {kind.name}"))
    listed = (read_marker(path) or {}).get("files")
    if isinstance(listed, list):
        extra = sorted(set(_listing(path)) - set(map(str, listed)))
        if extra:
            more = f" and {len(extra) - 3} more" if len(extra) > 3 else ""
            reason = f"holds files dcpp-sumo did not write ({', '.join(extra[:3])}{more})"
            raise InputError(located(path, "--out", f"{reason}: move them out first"))


@contextlib.contextmanager
def atomic_dir(path: str | Path, replace: bool = False,
               keep_old_if: Callable[[Path], bool] | None = None, kind: Kind = FOLDER,
               inputs: Iterable[Path] = ()) -> Iterator[Path]:  # fmt: skip
    """Yield a temporary folder beside ``path``, marked as a ``kind`` and renamed to ``path``
    when the block succeeds.

    An existing ``path`` is an error unless ``replace`` and :func:`check_replaceable` allows it
    (``inputs``: the files the command reads); it is swapped out only after the new folder is
    complete, recoverably (:func:`recover`). While the block runs, ``path`` is locked: a second
    writer of the same ``path`` fails at once with InputError. ``keep_old_if(tmp)``: when it is
    true of the finished new folder (a failed run), an existing ``path`` is kept and the new
    folder is put beside it as ``<path>.failed``.
    """
    path = Path(path)
    if path.is_symlink():
        raise InputError(located(path, None, "is a symbolic link: give the folder itself"))
    failed = path.with_name(f"{path.name}.failed") if keep_old_if is not None else None
    with _parents(path), _locked(path):
        _settle(path)
        if failed is not None:
            _settle(failed)
        if os.path.lexists(path):
            if not replace:
                raise InputError(f"{path}: exists already (choose another --out or remove it)")
            check_replaceable(path, kind, inputs)
            if failed is not None and os.path.lexists(failed):
                check_replaceable(failed, kind, inputs)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
        try:
            yield tmp
            write_marker(tmp, kind)
            os.chmod(tmp, 0o777 & ~_umask())
            if failed is not None and os.path.lexists(path) and keep_old_if(tmp):
                _swap_in(tmp, failed)
            else:
                _swap_in(tmp, path)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


def _fault(step: str) -> None:
    if os.environ.get(FAULT_ENV) == step:
        os.kill(os.getpid(), signal.SIGKILL)


def _beside(path: Path) -> tuple[Path, Path]:
    """The names of the swap: the committed new folder and the old one moved aside."""
    return path.with_name(f".{path.name}.new"), path.with_name(f".{path.name}.old")


def _swap_in(new: Path, path: Path) -> None:
    """Rename the complete folder ``new`` onto ``path``. An existing ``path`` is replaced in
    three renames: ``new`` to ``.NAME.new`` (from then on the swap is committed: the next
    writer, or :func:`recover`, completes it), ``path`` to ``.NAME.old``, ``.NAME.new`` to
    ``path``; the old folder is removed last."""
    committed, old = _beside(path)
    _fault("before-first-rename")
    if not os.path.lexists(path):
        os.replace(new, path)
        return
    os.replace(new, committed)
    _fault("after-commit")
    os.replace(path, old)
    _fault("between-renames")
    os.replace(committed, path)
    _fault("before-cleanup")
    shutil.rmtree(old)


def _real_dir(path: Path) -> bool:
    return not path.is_symlink() and path.is_dir()


def _settle(path: Path) -> None:
    """Finish what a killed writer of ``path`` left (only called holding ``path``'s lock): a
    committed swap is completed, an old folder without a new one is put back, the temporary
    folders of ``path`` (its own names only: ``.NAME.XXXXXXXX.tmp``) are removed."""
    committed, old = _beside(path)
    for own in (committed, old):
        if os.path.lexists(own) and not _real_dir(own):
            raise InputError(located(own, None, "is in the way (not a folder dcpp-sumo left "
                                     "there): remove it"))  # fmt: skip
    if os.path.lexists(committed):
        if os.path.lexists(path):
            if os.path.lexists(old):
                raise InputError(located(path, None, f"an interrupted replacement left "
                                         f"{committed.name} and {old.name} beside it: keep what "
                                         "you need, remove the others"))  # fmt: skip
            os.replace(path, old)
        os.replace(committed, path)
        log.warning("%s: completed its interrupted replacement", path)
    if os.path.lexists(old):
        if os.path.lexists(path):
            shutil.rmtree(old)
        else:
            os.replace(old, path)
            log.warning("%s: put back (its replacement was interrupted)", path)
    for stale in _own_temporaries(path):
        shutil.rmtree(stale, ignore_errors=True)


def _own_temporaries(path: Path) -> list[Path]:
    prefix = f".{path.name}"
    try:
        entries = list(path.parent.iterdir())
    except FileNotFoundError:
        return []
    return [e for e in entries if e.name.startswith(prefix) and _real_dir(e)
            and _TMP_TAIL.fullmatch(e.name[len(prefix):])]  # fmt: skip


class _Busy(InputError):
    """Another process holds the lock of an output folder."""


def recover(path: str | Path) -> None:
    """Complete or undo what a killed writer of the folder ``path`` left (as the next writer
    does first): for a command that only reads ``path``. Nothing happens when nothing was left
    or another process is writing ``path``."""
    path = Path(path)
    if path.name in ("", ".", ".."):
        return
    committed, old = _beside(path)
    if not (os.path.lexists(committed) or os.path.lexists(old) or _own_temporaries(path)):
        return
    try:
        with _locked(path):
            _settle(path)
    except _Busy:
        return
    except (InputError, OSError) as exc:  # a read-only place: read what is there
        log.warning("%s: an interrupted write is left as it is: %s", path, exc)


def recover_within(folder: str | Path) -> None:
    """:func:`recover` of every folder inside ``folder`` that a killed writer left unfinished
    (the runs of a sweep)."""
    try:
        entries = [e.name for e in Path(folder).iterdir()]
    except FileNotFoundError:
        return
    for name in sorted({m.group(1) for e in entries if (m := _LEFTOVER.fullmatch(e))}):
        recover(Path(folder) / name)


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive lock on ``path`` (the lock file ``.<name>.lock`` beside it, never through
    a symbolic link, removed at the end); InputError at once when another process holds it."""
    lock = path.with_name(f".{path.name}.lock")
    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    while True:
        try:
            fd = os.open(lock, flags, 0o666)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise InputError(located(lock, None, "is a symbolic link (not followed): "
                                         "remove it")) from exc  # fmt: skip
            raise InputError(located(lock, None, _os_reason(exc))) from exc
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise InputError(located(lock, None, "is not a regular file: remove it"))
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                raise _Busy(f"{path}: is being written by another run") from exc
            raise
        try:  # the holder before us may have removed the file after we opened it
            same = os.path.samestat(os.fstat(fd), os.stat(lock, follow_symlinks=False))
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
