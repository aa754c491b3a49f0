"""Tests for fms.envs.gym_env: the registered one-AGV Gymnasium environment."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from fms.envs import AgvEnv
from fms.envs.bench import NearestTask
from fms.plant import default_starts
from fms.run import simulate
from fms.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[3]


def subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH", "")]))
    return env


def test_make_works_with_nothing_imported_first() -> None:
    code = (
        "import sys, gymnasium\n"
        "assert 'fms.envs' not in sys.modules\n"
        "env = gymnasium.make('fms.envs:AGV-v0', scenario='paper', horizon_s=30)\n"
        "observation, info = env.reset(seed=1)\n"
        "observation, reward, terminated, truncated, info = env.step(0)\n"
        "print(env.unwrapped.scenario.agvs.count, info['time_s'] > 0)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=subprocess_env(),
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1", "True"]


def test_fms_imports_without_the_rl_libraries() -> None:
    code = (
        "import sys\n"
        "sys.modules['gymnasium'] = None\n"
        "sys.modules['pettingzoo'] = None\n"
        "import fms, fms.run, fms.plant, fms.metrics, dispatchers\n"
        "try:\n"
        "    import fms.envs\n"
        "except ImportError:\n"
        "    print('envs need the rl extra')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=subprocess_env(),
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "envs need the rl extra"


@pytest.mark.parametrize("level", ["task", "primitive"])
def test_check_env(level: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings are failures here
        check_env(gymnasium.make("fms.envs:AGV-v0", level=level, horizon_s=100).unwrapped)


def test_many_agvs_are_cut_to_the_first() -> None:
    env = AgvEnv(scenario="paper", horizon_s=10)
    paper = load_scenario("paper")
    assert env.scenario.agvs.count == 1
    assert env.scenario.agvs.start == paper.agvs.start[:1]
    assert env.scenario.name == "paper-1agv"
    assert env.scenario.machines == paper.machines


def test_an_episode_is_the_in_process_run_and_ends_truncated() -> None:
    env = AgvEnv(scenario="paper-slow", level="task", horizon_s=1200)
    observation, info = env.reset(seed=4)
    controller = NearestTask()
    controller.bind(env.plant, np.random.default_rng(0))
    rewards = 0.0
    truncated = False
    steps = 0
    while not truncated:
        assert env.observation_space.contains(observation)
        assert env.action_masks()[0]  # idle is always allowed
        observation, reward, terminated, truncated, info = env.step(controller.decide(0))
        assert not terminated
        rewards += float(reward)
        steps += 1
    assert info["time_s"] == 1200.0
    reference = simulate(env.scenario, NearestTask(), seed=4, horizon_s=1200)
    assert env.plant.delivery_times == reference.plant.delivery_times
    assert rewards == reference.plant.reward_total[0]
    assert steps == reference.plant.decisions[0]
    assert info["assemblies_delivered"] == reference.summary["assemblies_delivered"]
    assert info["assemblies_delivered"] > 0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)


def test_bad_actions_and_arguments_are_named() -> None:
    with pytest.raises(TypeError, match="unknown argument 'levl'; did you mean 'level'"):
        gymnasium.make("fms.envs:AGV-v0", levl="task")
    env = AgvEnv(level="primitive", horizon_s=10)
    env.reset(seed=1)
    with pytest.raises(ValueError, match=r"allowed 0\.\.8"):
        env.step(9)
    with pytest.raises(ValueError, match="an action is an int"):
        env.step(1.5)  # type: ignore[arg-type]


def test_make_cuts_a_default_start_fleet_to_its_first_agv(user_plant: object) -> None:
    # Issue 12: agvs.start = [] with several AGVs raised IndexError in one_agv.
    scenario = load_scenario(user_plant.scenario)  # type: ignore[attr-defined]
    assert scenario.agvs.count == 2 and scenario.agvs.start == ()
    env = gymnasium.make("fms.envs:AGV-v0", scenario=scenario, horizon_s=50)
    assert env.unwrapped.scenario.agvs.count == 1
    assert env.unwrapped.scenario.agvs.start == ()
    observation, _ = env.reset(seed=1)
    # The one AGV starts where the first of the two would: the layout's first default start.
    layout = env.unwrapped.layout
    assert observation["observation"][0] == default_starts(layout, 2)[0]
    env.close()
