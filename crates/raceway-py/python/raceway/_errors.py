"""The exceptions of :mod:`raceway` (raised by its compiled half too)."""

from __future__ import annotations

from typing import List, Optional, Tuple


class RacewayError(Exception):
    """A raceway entry point failed; the message is the one the ``raceway``
    command line prints after ``error:`` for the same failure."""


class SweepError(RacewayError, ValueError):
    """A sweep or calibration file (or dict, or table of cases) is invalid:
    nothing was run.

    ``str(e)`` is the command line's text: ``invalid sweep file F (n
    problems); nothing was run`` and one ``F:line:col: message`` line per
    problem.
    """

    #: The file, as named in the messages.
    file: str = ""
    #: ``"sweep"`` or ``"calibration"``.
    kind: str = "sweep"
    #: Each problem as (line, column, message); line and column are None
    #: when the problem has no place.
    problems: List[Tuple[Optional[int], Optional[int], str]] = []


class FolderInUseError(RacewayError):
    """Another raceway process holds the results folder's lock."""

    #: The folder.
    dir: str = ""
    #: The holder's process id, when its lock file says it.
    pid: Optional[int] = None
    #: When the holder took the lock (RFC 3339), when known.
    started: Optional[str] = None


class DamagedError(RacewayError):
    """A file of a finished folder is missing, damaged, of another sweep or
    changed since it was written."""

    #: The file.
    path: str = ""


class RefusedError(RacewayError):
    """The folder is in a state the command does not touch (a finished run
    of another sweep, an unfinished run to read, a design that is not one, ...)."""

    #: The folder.
    dir: str = ""
    #: Why, as the library's ``Refusal`` variant name
    #: (``"FinishedRunDiffers"``, ``"UnfinishedRun"``, ``"NotADesign"``, ...).
    reason: str = ""


class NotOwnedError(RacewayError):
    """A folder or file raceway may not write into or over."""

    #: The folder or file.
    path: str = ""


class InvalidArgumentError(RacewayError, ValueError):
    """An invalid argument (a tolerance, a column or key name, ...)."""

    #: The argument as the command line names it (``"--column"``, ...).
    argument: str = ""


__all__ = [
    "RacewayError",
    "SweepError",
    "FolderInUseError",
    "DamagedError",
    "RefusedError",
    "NotOwnedError",
    "InvalidArgumentError",
]
