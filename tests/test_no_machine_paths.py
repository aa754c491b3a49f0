"""Nothing committed carries a path of the machine it was made on (a temporary folder, a
home directory, a work tree): reports, docs and code name files relative to the repository."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Spelled in pieces so that this file does not match itself.
MACHINE_PATH = re.compile("/(" + "|".join(("tmp", "home", "work", "root")) + ")/")


def _tracked() -> list[Path]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: no list of committed files")
    listed = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout.decode()
    return [ROOT / name for name in listed.split("\0") if name]


def test_no_committed_file_names_a_machine_path() -> None:
    found = []
    for path in _tracked():
        if not path.is_file():
            continue  # deleted in the work tree, not yet committed
        data = path.read_bytes()
        if b"\0" in data:
            continue  # a binary file (the example report's figures)
        text = data.decode("utf-8", errors="replace")
        for number, line in enumerate(text.splitlines(), 1):
            if MACHINE_PATH.search(line):
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()[:120]}")
    assert found == []


def test_the_pattern_finds_them() -> None:
    assert MACHINE_PATH.search("15 runs, from " + "/tm" + "p/final/example")
    assert not MACHINE_PATH.search("runs/cmp/report.html, tmp_path / 'x'")
