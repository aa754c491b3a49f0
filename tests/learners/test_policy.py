"""Policy files: metadata read without the tables, the training record, file modes."""

from __future__ import annotations

import os
import stat
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from learners.policy import (
    PolicyError,
    is_policy_file,
    read_policy,
    read_policy_meta,
    stamp_policy,
    write_policy,
)


@pytest.fixture
def umask() -> Iterator[None]:
    previous = os.umask(0o022)
    yield
    os.umask(previous)


@pytest.mark.parametrize(("mask", "mode"), [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600)])
def test_a_policy_file_has_the_mode_the_umask_gives(
    tmp_path: Path, umask: None, mask: int, mode: int
) -> None:
    os.umask(mask)
    path = tmp_path / "p.npz"
    write_policy(path, {"x": np.arange(3)}, {"learner": "test"})
    assert stat.S_IMODE(path.stat().st_mode) == mode
    stamp_policy(path, {"seeds": [1]})  # rewritten: the same mode
    assert stat.S_IMODE(path.stat().st_mode) == mode
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left


def test_stamp_adds_the_training_record_and_keeps_the_tables(tmp_path: Path) -> None:
    path = tmp_path / "p.npz"
    write_policy(path, {"x": np.arange(3)}, {"learner": "test", "agents": 2})
    stamp_policy(path, {"dispatcher": "coop-hrl-v0", "seeds": [1, 2]})
    assert read_policy_meta(path) == {
        "learner": "test",
        "agents": 2,
        "trained_on": {"dispatcher": "coop-hrl-v0", "seeds": [1, 2]},
    }
    assert read_policy(path)["x"].tolist() == [0, 1, 2]
    assert is_policy_file(path)


def test_a_file_that_is_no_policy_is_named(tmp_path: Path) -> None:
    path = tmp_path / "plugin.json"
    path.write_text("{}")
    assert not is_policy_file(path)
    with pytest.raises(PolicyError, match=r"plugin\.json: not a policy file \(not a numpy"):
        read_policy_meta(path)
    bare = tmp_path / "bare.npz"
    np.savez(bare, x=np.arange(2))
    with pytest.raises(PolicyError, match=r"bare\.npz: not a policy file \(no metadata\)"):
        read_policy_meta(bare)
