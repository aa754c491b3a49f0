"""How a command ends: its exit codes, the usage error, and the one line an ``OSError`` gets."""

from __future__ import annotations

from user_errors import UserError

EXIT_FAILED = 1
"""Some runs failed (named on stderr); every run's files are kept."""

EXIT_USAGE = 2
"""A user's mistake, found before any run, or a file that cannot be read or written."""

EXIT_INTERRUPTED = 130
"""Interrupted: the finished runs are kept, the runs in flight are lost."""


class UsageError(UserError):
    """A mistake in the command line that argparse cannot see."""


def os_error(error: OSError) -> str:
    """One line for a file system error: the path and the reason, no traceback."""
    where = f"{error.filename}: " if error.filename else ""
    return f"{where}{error.strerror or error}"
