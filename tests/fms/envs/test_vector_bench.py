"""The vector benchmark's logic: its policy, its figures and verdict, its command.

Speed is not asserted here (no timed unit tests): ``python -m fms.envs.vector_bench`` prints
it.
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from fms.control import Level
from fms.envs import vector_bench
from fms.envs.vector_bench import NullAgvEnv, VectorTiming, format_vector_table, random_legal
from fms.scenario import load_scenario


def test_random_legal_picks_only_allowed_actions_uniformly() -> None:
    rng = np.random.default_rng(0)
    masks = np.array([[0, 1, 0, 1, 1], [1, 0, 0, 0, 0], [0, 0, 0, 0, 1]], dtype=np.int8)
    picks = np.stack([random_legal(rng, masks) for _ in range(3000)])
    assert picks.shape == (3000, 3)
    assert set(picks[:, 0]) == {1, 3, 4}
    assert set(picks[:, 1]) == {0} and set(picks[:, 2]) == {4}
    counts = np.bincount(picks[:, 0], minlength=5)[[1, 3, 4]]
    assert counts.min() > 900  # about 1000 each
    assert int(random_legal(rng, masks[0])) in (1, 3, 4)  # one mask alone


def test_ratios_and_verdict() -> None:
    timings = [
        VectorTiming("task", 3200, 32, one_s=2.0, async_s=4.0, batched_s=1.0, floor_s=1.6),
        VectorTiming("primitive", 3200, 32, one_s=1.0, async_s=4.0, batched_s=0.625, floor_s=2.0),
    ]
    assert timings[0].async_ratio == 0.5
    assert timings[0].batched_ratio == 2.0
    assert timings[0].bound == 1.25
    assert timings[1].batched_ratio == 1.6
    table = format_vector_table(timings)
    assert "AgvVectorEnv: at least 1.60x one environment's steps/s (target 1.7x: NOT met)" in table
    line = next(line for line in table.splitlines() if line.startswith("task"))
    assert line.split() == [
        "task",
        "3200",
        "1,600",
        "800",
        "0.50",
        "3,200",
        "32",
        "2.00",
        "2,000",
        "1.25",
    ]
    assert vector_bench.verdict(timings[:1]).endswith("(target 1.7x: met)")


def test_the_null_environment_is_a_valid_environment_with_agv_v0s_spaces() -> None:
    env = NullAgvEnv(scenario=load_scenario("paper"), level=Level.PRIMITIVE)
    check_env(env, skip_render_check=True)
    observation, info = env.reset(seed=1)
    assert env.observation_space.contains(observation)
    assert set(info) == {"time_s", "assemblies_delivered", "throughput_per_min"}


def test_the_command_prints_every_path_and_the_target(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--steps", "40", "--repeat", "1", "--num-envs", "4", "--level", "task"]
    assert vector_bench.main(argv) == 0
    out = capsys.readouterr().out
    assert "AgvVectorEnv/s" in out and "async/s" in out and "one env/s" in out
    row = next(line for line in out.splitlines() if line.startswith("task"))
    assert row.split()[1] == "40"  # 4 plants, 10 steps each
    assert "(target 1.7x:" in out


def test_the_command_refuses_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert vector_bench.main(["--scenario", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        vector_bench.main(["--workers", "0"])
    with pytest.raises(SystemExit):
        vector_bench.main(["--steps", "3", "--num-envs", "4"])
    assert "steps must be at least num_envs (4)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        vector_bench.main(["--num-envs", "5"])
    assert "num_envs (5) must be a multiple of workers (2)" in capsys.readouterr().err
