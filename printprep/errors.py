"""One exception tree for printprep; each class carries the CLI exit code it maps to.

Library code raises these and never prints or exits; ``printprep.cli`` turns them
into one line on stderr and ``typer.Exit(exit_code)``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["PrintprepError", "InputError", "NotPrintable", "BackendError", "Cancelled", "first_line", "EXIT_CODES"]

# The exit codes, as the README's "When it refuses" table and `printprep --help` state them (tested).
EXIT_CODES = {
    0: "printable (or the command did what was asked)",
    2: "the command line is wrong",
    3: "not printable, or does not fit",
    4: "bad input: unreadable, truncated, a header that lies, too large for memory",
    5: "a geometry library failed or crashed",
}


class PrintprepError(Exception):
    """Root of every error printprep raises on purpose."""

    exit_code = 1


class InputError(PrintprepError):
    """An unreadable file, a cloud that cannot be meshed, a bad option value or profile."""

    exit_code = 4


class NotPrintable(PrintprepError):
    """The part is not printable (or does not fit); carries the findings that failed."""

    exit_code = 3

    def __init__(self, message: str, *, details: Any = None) -> None:
        super().__init__(message)
        self.details = details


class BackendError(PrintprepError):
    """A geometry library (PyMeshLab, Manifold, Qhull) failed or crashed."""

    exit_code = 5


class Cancelled(PrintprepError):
    """The user interrupted the work (Ctrl-C or SIGTERM)."""

    exit_code = 130


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (at most 160 characters), or its type's name."""
    text = str(exc).strip().splitlines()
    return text[0][:160] if text and text[0] else type(exc).__name__
