"""A third-party dispatcher: a throwaway package, installed, run through the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

PYPROJECT = """
[build-system]
requires = ["setuptools>=68"]
build-backend = "setuptools.build_meta"

[project]
name = "fms-bench-example-plugin"
version = "0.0.1"

[project.entry-points."fms.dispatchers"]
assemblies-first-v0 = "example_plugin:AssembliesFirst"

[tool.setuptools]
py-modules = ["example_plugin"]
"""

MODULE = '''
"""An example plugin: serve assembly requests before material, the oldest first."""

from dispatchers import TaskRule


class AssembliesFirst(TaskRule):
    def choose(self, plant, agv, requests):
        since = plant.request_since
        return min(requests, key=lambda r: (r < plant.n_types, since[r], r))
'''


@pytest.fixture(scope="module")
def plugin_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build and install the plugin package into a folder of its own."""
    root = tmp_path_factory.mktemp("plugin")
    source = root / "src"
    source.mkdir()
    (source / "pyproject.toml").write_text(textwrap.dedent(PYPROJECT))
    (source / "example_plugin.py").write_text(textwrap.dedent(MODULE))
    site = root / "site"
    subprocess.run(
        [
            *(sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index"),
            *("--no-build-isolation", "--target", str(site), str(source)),
        ],
        check=True,
        capture_output=True,
    )
    assert list(site.glob("fms_bench_example_plugin-0.0.1.dist-info"))
    return site


def _run(site: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    paths = [str(site), *filter(None, [os.environ.get("PYTHONPATH")])]
    # Keep the source tree importable when the tests run from it uninstalled.
    paths.append(str(Path(__file__).resolve().parents[2]))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )


def test_an_installed_plugin_is_listed_and_runs_through_the_cli(
    plugin_site: Path, tmp_path: Path
) -> None:
    listed = _run(plugin_site, tmp_path, "-m", "fms_bench.cli", "list")
    assert listed.returncode == 0, listed.stderr
    assert "assemblies-first-v0" in listed.stdout and "plugin" in listed.stdout

    out = tmp_path / "out"
    ran = _run(
        plugin_site,
        tmp_path,
        *("-m", "fms_bench.cli", "run", "--dispatcher", "assemblies-first"),
        *("--dispatcher", "nsf", "--horizon", "2000", "--out", str(out), "--no-report"),
    )
    assert ran.returncode == 0, ran.stderr
    plugin = json.loads((out / "paper/assemblies-first-v0/seed-1/summary.json").read_text())
    builtin = json.loads((out / "paper/nsf-v0/seed-1/summary.json").read_text())
    assert plugin["dispatcher"] == "assemblies-first-v0"
    assert plugin["assemblies_delivered"] > 0
    assert plugin["parts_arrived"] == builtin["parts_arrived"]  # common random numbers


def test_the_plugin_passes_check_dispatcher(plugin_site: Path, tmp_path: Path) -> None:
    code = (
        "from dispatchers import check_dispatcher, make\n"
        "summary = check_dispatcher(lambda: make('assemblies-first'), horizon_s=300)\n"
        "print(summary['assemblies_delivered'])\n"
    )
    checked = _run(plugin_site, tmp_path, "-c", code)
    assert checked.returncode == 0, checked.stderr
    assert int(checked.stdout.strip()) > 0


BROKEN_PYPROJECT = """
[build-system]
requires = ["setuptools>=68"]
build-backend = "setuptools.build_meta"

[project]
name = "fms-bench-broken-plugin"
version = "0.0.1"

[project.entry-points."fms.dispatchers"]
broken-on-import-v0 = "broken_plugin:Rule"

[tool.setuptools]
py-modules = ["broken_plugin"]
"""


@pytest.fixture(scope="module")
def broken_plugin_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A plugin whose module raises (not ImportError) when it is imported."""
    root = tmp_path_factory.mktemp("broken-plugin")
    source = root / "src"
    source.mkdir()
    (source / "pyproject.toml").write_text(textwrap.dedent(BROKEN_PYPROJECT))
    (source / "broken_plugin.py").write_text('raise RuntimeError("no licence server")\n')
    site = root / "site"
    subprocess.run(
        [
            *(sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index"),
            *("--no-build-isolation", "--target", str(site), str(source)),
        ],
        check=True,
        capture_output=True,
    )
    return site


def test_a_plugin_that_raises_on_import_is_marked_by_list_and_refused_by_run(
    broken_plugin_site: Path, tmp_path: Path
) -> None:
    listed = _run(broken_plugin_site, tmp_path, "-m", "fms_bench.cli", "list")
    assert listed.returncode == 0, listed.stderr
    line = next(row for row in listed.stdout.splitlines() if "broken-on-import-v0" in row)
    reason = (
        "dispatcher 'broken-on-import-v0': cannot load entry point 'broken_plugin:Rule' "
        "(from fms-bench-broken-plugin): importing it raised RuntimeError: no licence server"
    )
    assert line.split(None, 2)[1:] == ["plugin", f"BROKEN: {reason}"]
    out = tmp_path / "out"
    ran = _run(
        broken_plugin_site,
        tmp_path,
        *("-m", "fms_bench.cli", "run", "--dispatcher", "broken-on-import", "--out", str(out)),
    )
    assert ran.returncode == 2
    assert ran.stderr == f"fms-bench: error: {reason}\n"
    assert not out.exists()
