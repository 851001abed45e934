"""The exception hierarchy of dcpp_sumo.

Every error a user can cause subclasses :class:`DcppError` and a builtin, so that
callers may catch either. Messages name the file, the key and the reason.
"""

from __future__ import annotations


class DcppError(Exception):
    """Base of every dcpp_sumo error."""


class InputError(DcppError, ValueError):
    """Bad user input: a file, a key or a value that cannot be used."""


class NetworkFileError(InputError):
    """A SUMO network or additional file that is missing, malformed or inconsistent."""


class ToolError(DcppError, RuntimeError):
    """An external SUMO tool (netconvert, ...) could not be run or failed."""


class Unfeasible(DcppError):
    """A well-posed request that has no solution (like ``networkx.NetworkXUnfeasible``)."""


class NoCandidates(Unfeasible):
    """Zero candidates found: no path through the extended ODD (the paper's error)."""


class StaleAnswer(DcppError, ValueError):
    """An answer the control centre refuses (an unknown or stale request id, a request of
    another seat, a duplicate, a rank that does not exist, an unknown action); ``reason``
    says which in words. The centre is unchanged."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def located(path: object, key: str | None, reason: str) -> str:
    """Format ``"<path>: <key>: <reason>"`` for error messages (key optional)."""
    return f"{path}: {key}: {reason}" if key else f"{path}: {reason}"
