"""The documentation builds as a site with no broken link or reference, and the README's links
into the repository name files that exist (GitHub resolves them relative to the README)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_the_site_builds_in_strict_mode(tmp_path: Path) -> None:
    site = tmp_path / "site"
    built = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert built.returncode == 0, built.stdout + built.stderr
    # The API reference is generated from the docstrings, the plugin interface among them.
    api = (site / "api" / "dispatchers" / "index.html").read_text(encoding="utf-8")
    assert 'id="dispatchers.check_dispatcher"' in api
    # The committed reports are in the site, where the pages link to them.
    assert (site / "leaderboard" / "leaderboard" / "index.html").is_file()
    assert (site / "example-report" / "report.html").is_file()


def test_every_relative_link_of_the_readme_names_a_file() -> None:
    targets = LINK.findall((ROOT / "README.md").read_text(encoding="utf-8"))
    relative = [t.split("#")[0] for t in targets if "://" not in t and not t.startswith("#")]
    assert relative, "the README links into docs/"
    missing = [target for target in relative if not (ROOT / target).exists()]
    assert missing == []
