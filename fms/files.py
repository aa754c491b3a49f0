"""Writing files so that a reader never sees half of one.

The runner's run files and the report's pages are both written with :func:`write_atomic`;
it sits here, on the floor both stand on, so that ``reports`` never imports the command
line's package (``fms_bench``) and the runner never imports ``reports``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["write_atomic"]

# The process's umask, read once (os.umask can only be read by setting it), so that a file
# written through a temporary gets the permissions a plain open() would give it.
_UMASK = os.umask(0)
os.umask(_UMASK)


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so a reader never sees a half-written file.

    The text goes to a temporary file in the same folder, which then replaces ``path``; the
    folder is created if missing.

    Args:
        path: the file to write.
        text: its whole contents, written as UTF-8 with newlines as given.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
