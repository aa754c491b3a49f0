"""The environment benchmark's command runs and checks both paths make the same run.

Speed is not asserted here (no timed unit tests): ``python -m fms.envs.bench`` prints it.
"""

from __future__ import annotations

import pytest

from fms.envs import bench


def test_bench_prints_every_workload_and_both_paths_agree(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert bench.main(["--horizon", "150", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    for workload in ("task / nearest", "primitive / nearest", "primitive / random"):
        line = next(line for line in out.splitlines() if line.startswith(workload))
        assert line.split()[-1] == "yes"
    assert "primitive level through the AEC API" in out


def test_bench_rejects_an_unknown_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    assert bench.main(["--scenario", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
