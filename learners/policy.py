"""Policy files: learned tables as numpy ``.npz`` archives, never pickle.

Opening a policy file must not be able to run code, so files are read with
``allow_pickle=False`` and carry their metadata as a JSON string array (``__meta__``). A
learner writes its own part of the metadata (what its tables are: learner, subtasks, agents,
settings) with :func:`write_policy`; whoever ran the training adds what it was trained on
(dispatcher id, scenario and its digest, seeds, horizon, package version) under the key
``"trained_on"`` with :func:`stamp_policy`. :func:`read_policy_meta` reads it back without
loading the tables, so a mismatched load can be refused before any run. A new learner that
writes through :func:`write_policy` gets all of this for free.
"""

from __future__ import annotations

import json
import os
import secrets
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from user_errors import UserError

if TYPE_CHECKING:
    from learners.maxq import ReferenceAgent

META = "__meta__"
"""The archive member holding the metadata, a JSON string."""

TRAINED_ON = "trained_on"
"""The metadata key of what the policy was trained on (see :func:`stamp_policy`)."""


class PolicyError(UserError, ValueError):
    """A policy file is missing, corrupt, or belongs to another learner or plant."""


def write_policy(path: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Write ``arrays`` and ``meta`` to ``path`` atomically, with the umask's permissions."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
    # os.open with 0o666 lets the umask decide the mode, as for every other output file
    # (tempfile.mkstemp would force 0600).
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as handle:
            contents = {META: np.array(json.dumps(meta)), **arrays}
            np.savez_compressed(handle, **contents)  # type: ignore[arg-type]
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _read_members(path: Path, members: Callable[[Sequence[str]], Sequence[str]]) -> dict[str, Any]:
    """The arrays ``members`` picks of the policy file's members; ``PolicyError`` naming the
    file if it is missing, no numpy archive, unreadable or without metadata."""
    path = Path(path)
    if not path.is_file():
        raise PolicyError(f"{path}: policy file not found")
    if not zipfile.is_zipfile(path):
        raise PolicyError(f"{path}: not a policy file (not a numpy .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as archive:
            if META not in archive.files:
                raise PolicyError(f"{path}: not a policy file (no metadata)")
            return {name: archive[name] for name in members(archive.files)}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        if isinstance(error, PolicyError):
            raise
        raise PolicyError(f"{path}: not a policy file ({error})") from None


def read_policy(path: Path) -> dict[str, np.ndarray]:
    """Read a policy file; raise ``PolicyError`` naming the file if it cannot be used."""
    arrays = _read_members(path, lambda names: names)
    _decode(Path(path), arrays[META])
    return arrays


def _decode(path: Path, raw: np.ndarray) -> dict[str, Any]:
    try:
        meta = json.loads(str(raw))
    except json.JSONDecodeError:
        raise PolicyError(f"{path}: corrupt policy metadata") from None
    if not isinstance(meta, dict):
        raise PolicyError(f"{path}: corrupt policy metadata (not a JSON object)")
    return meta


def policy_meta(arrays: dict[str, np.ndarray], path: Path) -> dict[str, Any]:
    """The metadata of a policy read with :func:`read_policy`."""
    return _decode(path, arrays[META])


def read_policy_meta(path: Path) -> dict[str, Any]:
    """Only the metadata of the policy file ``path`` (the tables are not decompressed)."""
    return _decode(Path(path), _read_members(path, lambda names: [META])[META])


def is_policy_file(path: Path) -> bool:
    """Whether ``path`` is a numpy archive with policy metadata (a learner's policy file)."""
    try:
        read_policy_meta(path)
    except PolicyError:
        return False
    return True


def stamp_policy(path: Path, trained_on: dict[str, Any]) -> None:
    """Record in the policy file ``path`` what it was trained on, under ``"trained_on"``.

    The file is rewritten atomically with the same tables and the learner's metadata.
    """
    arrays = read_policy(path)
    meta = policy_meta(arrays, path)
    meta[TRAINED_ON] = trained_on
    del arrays[META]
    write_policy(path, arrays, meta)


def save_team_tables(path: Path, agents: Sequence[ReferenceAgent], meta: dict[str, Any]) -> None:
    """Write every agent's tables (``agent{k}/`` prefixes) and ``meta`` to ``path``."""
    arrays: dict[str, np.ndarray] = {}
    for k, agent in enumerate(agents):
        arrays.update(agent.tables.to_arrays(f"agent{k}/"))
    write_policy(path, arrays, meta)


def load_team_tables(
    arrays: dict[str, np.ndarray],
    agents: Sequence[ReferenceAgent],
    expected: dict[str, Any],
    path: Path | None,
) -> None:
    """Fill every agent's tables from ``arrays`` (read from ``path``), after checking that
    the file's learner, subtasks and agent count are ``expected``'s."""
    meta = json.loads(str(arrays[META]))
    for name in ("learner", "tasks", "agents"):
        if meta.get(name) != expected[name]:
            raise PolicyError(
                f"{path}: policy is for {name} {meta.get(name)!r}, this run has {expected[name]!r}"
            )
    for k, agent in enumerate(agents):
        try:
            agent.tables.load_arrays(arrays, f"agent{k}/")
        except (ValueError, KeyError) as error:
            raise PolicyError(f"{path}: {error}") from None
