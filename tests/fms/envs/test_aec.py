"""Tests for fms.envs.aec: PettingZoo conformance, and that the environment is the same plant."""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pettingzoo.test import api_test, seed_test

import dispatchers
from dispatchers.rules import NearestStationFirst
from fms.actions import Primitive
from fms.envs import FmsAecEnv, aec_env, raw_env
from fms.envs.aec import OrderEnforcing
from fms.envs.bench import NearestByPrimitives
from fms.layout import Layout
from fms.run import simulate
from fms.scenario import ScenarioError, load_scenario

LEVELS = ["task", "primitive"]



def drive(env: Any, choose: Callable[[str, dict[str, np.ndarray]], int]) -> int:
    """Run an episode to the end with ``choose(agent, observation)``; return the steps taken."""
    steps = 0
    for agent in env.agent_iter():
        observation, _, terminated, truncated, _ = env.last()
        if terminated or truncated:
            env.step(None)
            continue
        env.step(choose(agent, observation))
        steps += 1
    return steps


def random_legal(seed: int) -> Callable[[str, dict[str, np.ndarray]], int]:
    rng = np.random.default_rng(seed)

    def choose(agent: str, observation: dict[str, np.ndarray]) -> int:
        legal = np.flatnonzero(observation["action_mask"])
        return int(legal[rng.integers(len(legal))])

    return choose


# --------------------------------------------------------------------------- conformance


@pytest.mark.parametrize("level", LEVELS)
def test_pettingzoo_api_test(level: str, layout: Layout) -> None:
    with warnings.catch_warnings():
        # Dict observations with an action mask, as PettingZoo's classic games have.
        warnings.filterwarnings("ignore", message="Observation is not a NumPy array")
        warnings.filterwarnings("ignore", message="Observation space for each agent probably")
        api_test(aec_env(level=level, horizon_s=150, layout=layout), num_cycles=600)


@pytest.mark.parametrize("level", LEVELS)
def test_pettingzoo_seed_test(level: str, layout: Layout) -> None:
    seed_test(lambda: aec_env(level=level, horizon_s=150, layout=layout), num_cycles=300)


@pytest.mark.parametrize("level", LEVELS)
def test_observations_are_in_their_space_and_fresh(level: str, layout: Layout) -> None:
    env = raw_env(level=level, horizon_s=60, layout=layout)
    env.reset(seed=3)
    space = env.observation_space("agv_0")
    kept = []
    choose = random_legal(0)
    for _ in range(300):
        observation, _, _, truncated, _ = env.last()
        if truncated:
            break
        assert space.contains(observation)
        assert env.state_space.contains(env.state())
        kept.append((observation, {k: v.copy() for k, v in observation.items()}))
        env.step(choose(env.agent_selection, observation))
    for handed_out, copy in kept:  # nothing the env handed out changed afterwards
        for key in copy:
            np.testing.assert_array_equal(handed_out[key], copy[key])


def test_observation_fields_describe_the_vector(layout: Layout) -> None:
    env = raw_env(level="primitive", horizon_s=60, layout=layout)
    env.reset(seed=1)
    fields = env.observer.observation_fields
    space = env.observation_space("agv_0")["observation"]
    assert [size for _, size in fields] == space.nvec.tolist()
    names = [name for name, _ in fields]
    assert names[:3] == ["location", "heading", "load"]
    assert "other3_task" in names and "other1_action" in names
    choose = random_legal(1)
    for _ in range(200):
        env.step(choose(env.agent_selection, env.observe(env.agent_selection)))
    plant = env.plant
    for k, agent in enumerate(env.possible_agents):
        vector = dict(zip(names, env.observe(agent)["observation"].tolist(), strict=True))
        assert vector["location"] == plant.agv_location[k]
        assert vector["heading"] == plant.agv_heading[k]
        assert vector["load"] == plant.agv_load[k]
        for i in range(4):
            assert vector[f"D{i + 1}"] == len(plant.input_buffer[i])
            assert vector[f"P{i + 1}"] == len(plant.output_buffer[i])
            assert vector[f"has{i + 1}"] == (len(plant.warehouse[i]) > 0)
            assert vector[f"stock{i + 1}"] == min(len(plant.warehouse[i]), 9)
        for r in range(8):
            assert vector[f"open{r + 1}"] == (plant.request_since[r] >= 0.0)
        other = (k + 1) % 4
        assert vector["other1_task"] == plant.agv_task[other] + 1
        assert vector["other1_action"] == plant.agv_action[other] + 1


# --------------------------------------------------------------------------- the same plant


@pytest.mark.parametrize(
    ("scenario", "seed", "horizon"),
    [
        ("paper", 1, 1500.0),
        ("paper", 2, 1500.0),
        ("paper-slow", 2, 3000.0),
        ("paper-cap1", 3, 1500.0),
    ],
)
def test_task_level_with_nsf_is_fms_bench_run(
    scenario: str, seed: int, horizon: float, layout: Layout
) -> None:
    """NSF's choices through the AEC API give exactly the run `fms-bench run` makes."""
    plant_scenario = load_scenario(scenario)
    env = aec_env(scenario=scenario, level="task", horizon_s=horizon, layout=layout)
    env.reset(seed=seed)
    nsf = NearestStationFirst()
    nsf.bind(env.unwrapped.plant, np.random.default_rng(0))
    index = {name: k for k, name in enumerate(env.possible_agents)}
    drive(env, lambda agent, observation: nsf.decide(index[agent]))
    stepped = env.unwrapped.result()
    reference = simulate(
        plant_scenario, dispatchers.make("nsf"), seed=seed, horizon_s=horizon, layout=layout
    )
    for key in ("assemblies_delivered", "parts_arrived", "primitive_actions"):
        assert stepped.summary[key] == reference.summary[key], key
    assert json.dumps(stepped.summary, sort_keys=True, default=repr) == json.dumps(
        reference.summary, sort_keys=True, default=repr
    )
    assert stepped.plant.delivery_times == reference.plant.delivery_times


def test_primitive_level_with_a_scripted_controller_is_the_in_process_run(
    layout: Layout,
) -> None:
    paper = load_scenario("paper")
    env = aec_env(level="primitive", horizon_s=400, layout=layout)
    env.reset(seed=5)
    controller = NearestByPrimitives()
    controller.bind(env.unwrapped.plant, np.random.default_rng(0))
    index = {name: k for k, name in enumerate(env.possible_agents)}
    drive(env, lambda agent, observation: controller.decide(index[agent]))
    reference = simulate(paper, NearestByPrimitives(), seed=5, horizon_s=400, layout=layout)
    stepped = env.unwrapped.result()
    assert stepped.summary["assemblies_delivered"] > 0
    assert stepped.plant.delivery_times == reference.plant.delivery_times
    assert stepped.summary["primitive_actions"] == reference.summary["primitive_actions"]
    assert stepped.plant.reward_total == reference.plant.reward_total


def test_seed_gives_the_cli_arrivals_and_other_seeds_differ(layout: Layout) -> None:
    env = raw_env(level="task", horizon_s=600, layout=layout)
    arrivals = {}
    for seed in (1, 2):
        env.reset(seed=seed)
        drive(env, lambda agent, observation: 0)  # idle throughout: every part stays put
        plant = env.plant
        arrivals[seed] = sorted(t for queue in plant.warehouse for t in queue)
        reference = simulate(
            load_scenario("paper"), dispatchers.make("fcfs"), seed=seed, horizon_s=600
        )
        assert plant.parts_arrived == reference.summary["parts_arrived"] == len(arrivals[seed])
    assert arrivals[1] != arrivals[2]


def test_reset_without_seed_continues_a_reproducible_sequence(layout: Layout) -> None:
    def episode_seeds() -> list[int | None]:
        env = raw_env(level="task", horizon_s=10, layout=layout)
        env.reset(seed=42)
        seeds = [env.episode_seed]
        for _ in range(3):
            env.reset()
            seeds.append(env.episode_seed)
        return seeds

    first, second = episode_seeds(), episode_seeds()
    assert first == second
    assert first[0] == 42 and len(set(first)) == 4


# --------------------------------------------------------------------------- rewards and ends


@pytest.mark.parametrize("level", LEVELS)
def test_rewards_add_up_to_the_plants_reward(level: str, layout: Layout) -> None:
    env = raw_env(level=level, horizon_s=120, layout=layout)
    env.reset(seed=7)
    collected = dict.fromkeys(env.possible_agents, 0.0)
    choose = random_legal(2)
    for agent in env.agent_iter():
        observation, reward, terminated, truncated, info = env.last()
        collected[agent] += reward  # what the agent earned since its last step
        assert set(info) == {"time_s", "assemblies_delivered", "throughput_per_min"}
        env.step(None if terminated or truncated else choose(agent, observation))
    totals = env.plant.reward_total
    assert [collected[agent] for agent in env.possible_agents] == totals
    assert all(total != 0.0 for total in totals)


def test_task_level_reward_is_what_the_agv_earned_since_its_decision(layout: Layout) -> None:
    env = raw_env(level="task", horizon_s=300, layout=layout)
    env.reset(seed=8)
    plant = env.plant
    total_at_decision = [0.0] * 4
    choose = random_legal(3)
    for agent in env.agent_iter():
        observation, reward, terminated, truncated, _ = env.last()
        k = int(agent.removeprefix("agv_"))
        assert reward == plant.reward_total[k] - total_at_decision[k]
        total_at_decision[k] = plant.reward_total[k]
        env.step(None if terminated or truncated else choose(agent, observation))


def test_horizon_truncates_every_agent(layout: Layout) -> None:
    env = aec_env(level="task", horizon_s=50, layout=layout)
    env.reset(seed=1)
    truncated_agents = []
    for agent in env.agent_iter():
        _, _, terminated, truncated, info = env.last()
        assert not terminated
        if truncated:
            truncated_agents.append(agent)
            assert info["time_s"] == 50.0
            env.step(None)
        else:
            assert info["time_s"] <= 50.0
            env.step(0)
    assert sorted(truncated_agents) == env.possible_agents
    assert env.agents == []


# --------------------------------------------------------------------------- masks


@pytest.mark.parametrize("level", LEVELS)
def test_actions_the_mask_allows_never_fail(level: str, layout: Layout) -> None:
    env = raw_env(level=level, horizon_s=300, layout=layout)
    env.reset(seed=11)
    steps = drive(env, random_legal(4))
    assert steps > 500
    plant = env.plant
    assert plant.failed_actions == [0, 0, 0, 0]
    if level == "task":
        assert plant.assemblies_delivered > 0


def test_primitive_mask_rules_out_exactly_the_failing_loads_and_unloads(layout: Layout) -> None:
    env = raw_env(level="primitive", horizon_s=5000, layout=layout)
    env.reset(seed=12)
    plant = env.plant
    choose = random_legal(5)
    checked = 0
    for _ in range(3000):
        agent = env.agent_selection
        k = int(agent.removeprefix("agv_"))
        mask = env.observe(agent)["action_mask"]
        # Try a load or unload the mask forbids, whenever there is one: it must fail.
        forbidden = [a for a in range(3, len(mask)) if a != Primitive.IDLE and not mask[a]]
        if forbidden and checked < 200:
            failures = plant.failed_actions[k]
            env.step(forbidden[checked % len(forbidden)])
            while env.agent_selection != agent:
                env.step(choose(env.agent_selection, env.observe(env.agent_selection)))
            assert plant.failed_actions[k] == failures + 1
            checked += 1
        else:
            env.step(choose(agent, env.observe(agent)))
    assert checked == 200


def test_task_mask_opens_exactly_the_open_requests(layout: Layout) -> None:
    env = raw_env(level="task", horizon_s=200, layout=layout)
    env.reset(seed=13)
    choose = random_legal(6)
    for _ in range(400):
        agent = env.agent_selection
        mask = env.observe(agent)["action_mask"].tolist()
        assert mask == [1] + [int(env.plant.is_open(task)) for task in range(1, 9)]
        env.step(choose(agent, env.observe(agent)))


# --------------------------------------------------------------------------- arguments


def test_a_users_toml_scenario_works(tmp_path: Path, layout: Layout) -> None:
    path = tmp_path / "two.toml"
    path.write_text(
        'extends = "paper"\nname = "two"\n[agvs]\ncount = 2\nstart = ["x100y60", "x100y70"]\n'
    )
    env = aec_env(scenario=str(path), level="task", horizon_s=100, layout=layout)
    env.reset(seed=1)
    assert env.possible_agents == ["agv_0", "agv_1"]
    assert drive(env, random_legal(7)) > 0


@pytest.mark.parametrize(
    ("kwargs", "error", "words"),
    [
        ({"level": "macro"}, ValueError, ["level", "'task'", "'primitive'"]),
        ({"horizon_s": -1.0}, ValueError, ["horizon_s", "positive"]),
        ({"horizon_s": "long"}, TypeError, ["horizon_s"]),
        ({"render_mode": "human"}, ValueError, ["render_mode", "'ansi'", "'rgb_array'"]),
        ({"count_cap": 0}, ValueError, ["count_cap"]),
        ({"horizon": 10}, TypeError, ["'horizon'", "horizon_s", "level"]),
        ({"scenario": "papr"}, ScenarioError, ["papr", "paper"]),
        ({"scenario": 3}, TypeError, ["scenario"]),
    ],
)
def test_bad_arguments_are_named(kwargs: dict[str, Any], error: type, words: list[str]) -> None:
    with pytest.raises(error) as caught:
        aec_env(**kwargs)
    for word in words:
        assert word in str(caught.value)


def test_bad_actions_and_seeds_are_named(layout: Layout) -> None:
    env = raw_env(level="task", horizon_s=10, layout=layout)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    env.reset(seed=1)
    with pytest.raises(ValueError, match=r"agv_0.*allowed 0\.\.8"):
        env.step(9)
    with pytest.raises(ValueError, match="must be an int"):
        env.step(None)
    with pytest.raises(ValueError, match="unknown agent 'agv_9'"):
        env.observe("agv_9")
    env.step(np.int64(0))  # numpy integers are actions too
    assert isinstance(env, FmsAecEnv)


def test_wrapped_env_enforces_the_call_order(layout: Layout) -> None:
    env = aec_env(level="task", horizon_s=10, layout=layout)
    with pytest.raises(AttributeError, match="before reset"):
        _ = env.agent_selection
    with pytest.raises(AssertionError, match="reset"):
        env.step(0)


@pytest.mark.parametrize("level", LEVELS)
def test_mask_array_and_mask_values_agree(level: str, layout: Layout) -> None:
    env = raw_env(level=level, horizon_s=2000, layout=layout)
    env.reset(seed=14)
    observer = env.observer
    choose = random_legal(8)
    for _ in range(3000):
        for k in range(4):
            assert observer.mask_array(k).tolist() == [int(x) for x in observer.mask_values(k)]
        env.step(choose(env.agent_selection, env.observe(env.agent_selection)))


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("scenario", ["paper", "paper-slow-6agv", "plant8-zones", "paper-cap1"])
def test_observation_arrays_agree_with_observation_values(level: str, scenario: str) -> None:
    # The arrays are copied from a template refreshed when plant.levels_version moves;
    # observation_values rebuilds every entry from the plant: they must agree at every
    # decision, for every agent (the mask likewise, with claims made by a controller).
    env = raw_env(scenario=scenario, level=level, horizon_s=1500)
    env.reset(seed=5)
    observer = env.observer
    choose = random_legal(9)
    nearest = NearestByPrimitives()
    nearest.bind(env.plant, np.random.default_rng(0))
    steps = 0
    while not env.truncations[env.agent_selection] and steps < 2500:
        for agent in env.agents:
            k = env.possible_agents.index(agent)
            observation = env.observe(agent)
            assert observation["observation"].tolist() == [
                int(x) for x in observer.observation_values(k)
            ]
            assert observation["action_mask"].tolist() == [
                int(x) for x in observer.mask_values(k)
            ]
        agent = env.agent_selection
        if level == "primitive" and steps % 2:
            action = nearest.decide(env.possible_agents.index(agent))  # declares tasks
        else:
            action = choose(agent, env.observe(agent))
        env.step(action)
        steps += 1
    assert steps > 100


def test_the_wrapper_calls_a_subclasss_own_step_and_last(layout: Layout) -> None:
    # The wrapper calls the compiled step and last directly, unless a subclass overrides them.
    calls: list[str] = []

    class Counting(FmsAecEnv):
        def step(self, action: int | np.integer | None) -> None:
            calls.append("step")
            super().step(action)

        def last(self, observe: bool = True) -> Any:
            calls.append("last")
            return super().last(observe)

    env = OrderEnforcing(Counting(scenario="paper", layout=layout, horizon_s=50.0))
    env.reset(seed=1)
    for _ in env.agent_iter(max_iter=3):
        _, _, terminated, truncated, _ = env.last()
        env.step(None if terminated or truncated else 0)
    assert calls == ["last", "step"] * 3
    plain = OrderEnforcing(FmsAecEnv(scenario="paper", layout=layout, horizon_s=50.0))
    assert plain._direct and not env._direct
