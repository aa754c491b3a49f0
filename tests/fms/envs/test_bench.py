"""The environment benchmark's command runs and checks both paths make the same run.

Speed is not asserted here (no timed unit tests): ``python -m fms.envs.bench`` prints it.
"""

from __future__ import annotations

import pytest

from fms import callgrind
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


def test_a_counted_process_runs_one_workload_on_one_path(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # What --instructions runs under valgrind, here without it: both paths take the same
    # decisions, so they print the same number of steps.
    steps = []
    for path in bench.PATHS:
        argv = ["--horizon", "150", "--count", path, "--workload", "primitive / random"]
        assert bench.main(argv) == 0
        out = capsys.readouterr().out
        assert out.startswith("steps: ")
        steps.append(int(out.split()[-1]))
    assert steps[0] == steps[1] > 0


def test_counts_give_instructions_per_step_and_their_ratio() -> None:
    counts = bench.Counts(workload="primitive / random", steps=1000, in_process=20_000_000,
                          aec=45_000_000)  # fmt: skip
    assert counts.ratio == 2.25
    table = bench.format_counts([counts])
    assert "primitive / random        1000          45,000      20,000   2.25" in table


def test_instructions_need_valgrind(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(callgrind.shutil, "which", lambda name: None)
    assert bench.main(["--horizon", "150", "--instructions"]) == 2
    assert "--instructions counts instructions under valgrind" in capsys.readouterr().err


def test_a_counted_process_runs_with_one_blas_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    # OpenBLAS's spinning threads made the same code's count move by 2 % from run to run.
    seen: dict[str, object] = {}

    class Done:
        returncode = 0
        stderr = "==1== Collected : 1234"
        stdout = "steps: 5\n"

    def run(command: list[str], **kwargs: object) -> Done:
        seen.update(command=command, env=kwargs["env"])
        return Done()

    monkeypatch.setattr(callgrind.subprocess, "run", run)
    assert callgrind.counted("fms.envs.bench", ["--count", "aec"]) == (1234, "steps: 5\n")
    env = seen["env"]
    assert isinstance(env, dict)
    assert env["PYTHONHASHSEED"] == "0"
    assert env["OPENBLAS_NUM_THREADS"] == env["OMP_NUM_THREADS"] == env["MKL_NUM_THREADS"] == "1"
    command = seen["command"]
    assert isinstance(command, list)
    assert command[:2] == ["valgrind", "--tool=callgrind"]
    assert command[-3:] == ["fms.envs.bench", "--count", "aec"]
