"""Policy files: learned tables as numpy ``.npz`` archives, never pickle.

Opening a policy file must not be able to run code, so files are read with
``allow_pickle=False`` and carry their metadata as a JSON string array.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np


class PolicyError(ValueError):
    """A policy file is missing, corrupt, or belongs to another learner or plant."""


def write_policy(path: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Write ``arrays`` and ``meta`` to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        with open(tmp, "wb") as handle:
            contents = {"__meta__": np.array(json.dumps(meta)), **arrays}
            np.savez_compressed(handle, **contents)  # type: ignore[arg-type]
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_policy(path: Path) -> dict[str, np.ndarray]:
    """Read a policy file; raise ``PolicyError`` naming the file if it cannot be used."""
    path = Path(path)
    if not path.is_file():
        raise PolicyError(f"{path}: policy file not found")
    if not zipfile.is_zipfile(path):
        raise PolicyError(f"{path}: not a policy file (not a numpy .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise PolicyError(f"{path}: not a policy file ({error})") from None
    if "__meta__" not in arrays:
        raise PolicyError(f"{path}: not a policy file (no metadata)")
    try:
        json.loads(str(arrays["__meta__"]))
    except json.JSONDecodeError:
        raise PolicyError(f"{path}: corrupt policy metadata") from None
    return arrays
