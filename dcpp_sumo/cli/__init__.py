"""The ``dcpp-sumo`` command line: argv, logging set-up, errors → exit codes; nothing else.

Exit codes: 0 ok, 2 bad input (one line on stderr, no traceback), 1 internal error. The parser
is in :mod:`dcpp_sumo.cli.parser`, the commands in :mod:`dcpp_sumo.cli.network_commands` (the
static map) and :mod:`dcpp_sumo.cli.run_commands` (simulations and their results).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import logging
import os
import sys
from collections.abc import Sequence

from dcpp_sumo.cli.parser import build_parser
from dcpp_sumo.cli.scene import obstacle_spec, split_numbers
from dcpp_sumo.errors import DcppError, InputError

__all__ = ["build_parser", "main", "obstacle_spec", "split_numbers"]

QUICK_EXIT_COMMANDS = frozenset({"run"})
"""Commands after which the console script ends at once (:func:`main`)."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dcpp-sumo`` console script; returns the exit code.

    Called without ``argv`` (the console script, ``python -m dcpp_sumo.cli``), the process
    ends here through :func:`os._exit` after a command that imported OMPL (OMPL's nanobind
    bindings report every OMPL object still alive at interpreter shutdown as a reference leak
    on stderr, and nanobind offers no Python switch to silence that) and after
    :data:`QUICK_EXIT_COMMANDS` (their run processes joined and their folders renamed:
    interpreter shutdown with numpy, shapely, pyproj and the validated net loaded added ~0.08 s
    to a run, issue 12). Every output file is written and closed by then; stdout, stderr and
    the log handlers are flushed first.
    """
    args = build_parser().parse_args(argv)
    code = _run(args)
    if argv is None and ("ompl" in sys.modules or args.command in QUICK_EXIT_COMMANDS):
        _exit_now(code)
    return code


def _exit_now(code: int) -> None:
    """Flush the output streams and the log handlers, then leave without interpreter shutdown."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed pipe or stream
            stream.flush()
    logging.shutdown()
    os._exit(code)


PLACE_ERRORS = (PermissionError, NotADirectoryError, IsADirectoryError)
PLACE_ERRNOS = frozenset({errno.EROFS, errno.ENAMETOOLONG, errno.ENOSPC, errno.EDQUOT, errno.ELOOP})
"""Errors of the place a command writes (or reads): one line and exit 2, not an internal error."""


def _run(args: argparse.Namespace) -> int:
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.captureWarnings(True)  # library warnings (shapely, matplotlib) only with -v
    logging.getLogger("py.warnings").setLevel(logging.WARNING if args.verbose else logging.ERROR)
    try:
        return args.func(args)
    except InputError as exc:
        print(f"dcpp-sumo: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if not isinstance(exc, PLACE_ERRORS) and exc.errno not in PLACE_ERRNOS:
            return _internal(args, exc)
        where = exc.filename if exc.filename is not None else "a file"
        print(f"dcpp-sumo: error: {where}: {(exc.strerror or str(exc)).lower()}", file=sys.stderr)
        return 2
    except DcppError as exc:
        print(f"dcpp-sumo: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("dcpp-sumo: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        return _internal(args, exc)


def _internal(args: argparse.Namespace, exc: Exception) -> int:
    if args.debug:
        raise exc
    print(
        f"dcpp-sumo: internal error: {type(exc).__name__}: {exc} (run with --debug for "
        "the traceback)",
        file=sys.stderr,
    )
    return 1
