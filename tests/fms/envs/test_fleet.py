"""FleetDispatch-v0: the central dispatcher's environment is faithful, deterministic, and
works with Gymnasium's and Stable-Baselines3's tools."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from dispatchers.mixed import MIXED_RULES, mixed_rules
from dispatchers.policy import FleetPolicyDispatcher
from dispatchers.registry import make
from fms.envs import FleetDispatchEnv, FleetView
from fms.envs.fleet import OPENING, SLOT_FEATURES
from fms.envs.fleet_policies import modified_sttf, nearest_station
from fms.run import simulate
from fms.scenario import load_scenario, replace_in

DATA = Path(__file__).resolve().parents[1] / "data"


def _same(reference: dict[str, object], got: dict[str, object]) -> list[str]:
    """The summary keys whose values differ (NaN equals NaN)."""
    return [
        key
        for key, value in reference.items()
        if value != got[key]
        and not (isinstance(value, float) and math.isnan(value) and math.isnan(got[key]))  # type: ignore[arg-type]
    ]


def _episode(env: FleetDispatchEnv, policy, seed: int) -> tuple[int, float]:  # type: ignore[no-untyped-def]
    observation, _ = env.reset(seed=seed)
    decisions, total, done = 0, 0.0, False
    while not done:
        observation, reward, _, done, _ = env.step(policy(observation, env.action_masks()))
        decisions += 1
        total += float(reward)
    return decisions, total


@pytest.mark.parametrize(
    "scenario", ["paper-fleet", "paper-breakdowns", "paper-rush", "plant8-zones", "paper"]
)
@pytest.mark.parametrize("rule", ["nsf-v0", "mod-sttf-v0"])
def test_policies_over_the_observation_reproduce_the_rules_exactly(
    scenario: str, rule: str
) -> None:
    loaded = load_scenario(scenario)
    horizon = 4000.0
    reference = simulate(loaded, make(rule), seed=3, horizon_s=horizon).summary
    env = FleetDispatchEnv(scenario=loaded, horizon_s=horizon)
    writes = nearest_station if rule == "nsf-v0" else modified_sttf
    decisions, _ = _episode(env, writes(env.view), seed=3)
    assert decisions > 100
    assert _same(reference, env.result().summary) == []
    # In process, the same policy through the dispatcher gives the same run again.
    dispatcher = FleetPolicyDispatcher()
    dispatcher.set_policy(writes(FleetDispatchEnv(scenario=loaded).view))
    in_process = simulate(loaded, dispatcher, seed=3, horizon_s=horizon).summary
    assert _same(reference, in_process) == []


def test_mod_sttf_over_the_observation_diverts_and_takes_over() -> None:
    """The faithfulness test above is not empty: MOD STTF diverts vehicles on paper-fleet."""
    env = FleetDispatchEnv(scenario="paper-fleet", horizon_s=4000.0)
    _episode(env, modified_sttf(env.view), seed=3)
    assert env.plant.diversions > 20


@pytest.mark.parametrize("rule", MIXED_RULES)
def test_the_mixed_rule_space_always_choosing_one_rule_is_that_rule(rule: str) -> None:
    loaded = load_scenario("paper-rush")
    reference = simulate(loaded, make(rule), seed=2, horizon_s=4000.0).summary
    env = FleetDispatchEnv(
        scenario=loaded, horizon_s=4000.0, action_space="rule", rules=mixed_rules()
    )
    index = MIXED_RULES.index(rule)
    _episode(env, lambda _o, _m: index, seed=2)
    assert _same(reference, env.result().summary) == []


def test_rewards_add_up_to_the_throughput_score() -> None:
    env = FleetDispatchEnv(scenario="paper-fleet", horizon_s=6000.0)
    _, total = _episode(env, modified_sttf(env.view), seed=1)
    summary = env.result().summary
    measured_min = (6000.0 - float(summary["warmup_s"])) / 60.0  # type: ignore[arg-type]
    assert summary["score"] > 0
    assert total == pytest.approx(float(summary["score"]) * measured_min, rel=1e-12)  # type: ignore[arg-type]


def test_rewards_add_up_to_minus_the_flow_time_over_its_bound() -> None:
    env = FleetDispatchEnv(scenario="paper-rush", horizon_s=6000.0)
    _, total = _episode(env, nearest_station(env.view), seed=1)
    plant = env.plant
    summary = env.result().summary
    arrived = sum(plant.arrived_by_type) - sum(plant.at_warmup.arrived)  # type: ignore[union-attr]
    bound = float(summary["flow_time_bound_s"])  # type: ignore[arg-type]
    assert total < 0
    assert -total * bound / arrived == pytest.approx(summary["score"], rel=1e-9)


def test_the_same_seed_gives_the_same_episode_bit_for_bit() -> None:
    def trajectory() -> list[tuple[bytes, float]]:
        env = FleetDispatchEnv(scenario="paper-breakdowns", horizon_s=3000.0)
        rng = np.random.default_rng(7)
        observation, _ = env.reset(seed=11)
        seen, done = [], False
        while not done:
            allowed = np.flatnonzero(env.action_masks())
            observation, reward, _, done, _ = env.step(int(rng.choice(allowed)))
            seen.append((observation.tobytes(), float(reward)))
        return seen

    first = trajectory()
    assert len(first) > 500
    assert first == trajectory()


def test_the_observation_is_fixed_in_shape_and_bounded_and_names_every_entry() -> None:
    env = FleetDispatchEnv(scenario="paper-fleet", horizon_s=2000.0)
    assert env.observation_space.shape == (len(env.view.feature_names),)
    # 8 slots of the paper's 4 types, the deciding vehicle, 5 others, the plant.
    assert env.view.n_slots == 8
    assert env.action_space.n == 9
    rng = np.random.default_rng(1)
    for seed in (1, 2):
        observation, _ = env.reset(seed=seed)
        done = False
        while not done:
            assert env.observation_space.contains(observation)
            mask = env.action_masks()
            # The mask is in the observation too (each slot's "available" column).
            column = SLOT_FEATURES.index("available")
            width = len(SLOT_FEATURES)
            assert list(observation[column : 8 * width : width] > 0.5) == list(mask[1:])
            allowed = np.flatnonzero(mask)
            observation, _, _, done, _ = env.step(int(rng.choice(allowed)))


def test_an_opening_decision_offers_only_keeping_or_open_requests() -> None:
    env = FleetDispatchEnv(scenario="paper-fleet", horizon_s=3000.0)
    env.reset(seed=4)
    openings = 0
    while env.decision is not None:
        decision = env.decision
        mask = env.action_masks()
        if decision.kind == OPENING:
            openings += 1
            assert mask[0] and mask[decision.request + 1]
            assert list(mask[1:]) == [s >= 0.0 for s in env.plant.request_since]
            assert env.plant.divertible(decision.agv)
        env.step(0)
    assert openings > 10


def test_every_plant_scenario_and_a_users_layout_make_an_environment() -> None:
    for name in ("paper", "paper-slow", "paper-cap1", "paper-slow-6agv", "plant8", "plant8-zones"):
        env = FleetDispatchEnv(scenario=name, horizon_s=500.0)
        env.reset(seed=1)
        assert env.decision is not None
    users = replace_in(
        load_scenario("paper-fleet"),
        **{
            "layout": str(DATA / "three-cell-layout.toml"),
            "arrivals.part_mix": (0.4, 0.3, 0.3),
            "machines.assembly_mean_s": (20.0, 20.0, 20.0),
            "agvs.count": 3,
        },
    )
    env = FleetDispatchEnv(scenario=users, horizon_s=2000.0)
    decisions, _ = _episode(env, nearest_station(env.view), seed=1)
    assert env.view.n_slots == 6 and decisions > 10


def test_check_env_passes_in_both_action_spaces() -> None:
    check_env(FleetDispatchEnv(scenario="paper-fleet", horizon_s=1000.0), skip_render_check=True)
    check_env(
        FleetDispatchEnv(
            scenario="paper-fleet", horizon_s=1000.0, action_space="rule", rules=mixed_rules()
        ),
        skip_render_check=True,
    )


def test_gymnasium_make_and_its_async_vector_env() -> None:
    env = gymnasium.make("fms.envs:FleetDispatch-v0", scenario="paper-fleet", horizon_s=1000.0)
    observation, _ = env.reset(seed=1)
    assert observation.shape == env.observation_space.shape
    vector = gymnasium.make_vec(
        "fms.envs:FleetDispatch-v0",
        num_envs=2,
        vectorization_mode="async",
        scenario="paper-fleet",
        horizon_s=1000.0,
    )
    try:
        observations, _ = vector.reset(seed=[1, 2])
        masks = vector.call("action_masks")
        actions = np.array([int(np.flatnonzero(m)[-1]) for m in masks])
        observations, _, _, _, _ = vector.step(actions)
        assert observations.shape == (2, env.observation_space.shape[0])
    finally:
        vector.close()


def test_stable_baselines3_subproc_vec_env_with_maskable_ppo() -> None:
    pytest.importorskip("sb3_contrib")
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.vec_env import SubprocVecEnv

    vector = SubprocVecEnv(
        [lambda: FleetDispatchEnv(scenario="paper-fleet", horizon_s=1000.0) for _ in range(2)]
    )
    try:
        model = MaskablePPO("MlpPolicy", vector, n_steps=64, batch_size=64, n_epochs=1, seed=1)
        model.learn(total_timesteps=128)
        masks = np.stack(vector.env_method("action_masks"))
        assert masks.shape == (2, 9) and masks[:, 0].all()
    finally:
        vector.close()


def test_bad_arguments_and_actions_are_refused_in_one_line() -> None:
    with pytest.raises(TypeError, match="unknown argument 'horizon'; did you mean 'horizon_s'"):
        FleetDispatchEnv(horizon=5.0)
    with pytest.raises(ValueError, match="action_space must be one of 'request', 'rule'"):
        FleetDispatchEnv(action_space="rules")
    with pytest.raises(ValueError, match="action_space='rule' needs rules"):
        FleetDispatchEnv(action_space="rule")
    with pytest.raises(ValueError, match="learner, not a rule"):
        mixed_rules(["coop-hrl"])
    with pytest.raises(ValueError, match="masked_actions must be one of 'idle', 'raise'"):
        FleetDispatchEnv(masked_actions="ignore")
    env = FleetDispatchEnv(scenario="paper-fleet", horizon_s=1000.0, masked_actions="raise")
    env.reset(seed=1)
    ruled_out = int(np.flatnonzero(~env.action_masks())[0])
    with pytest.raises(ValueError, match=f"action {ruled_out} is not allowed at this decision"):
        env.step(ruled_out)
    with pytest.raises(ValueError, match=r"action 9 is outside the action space 0\.\.8"):
        env.step(9)


def test_an_action_the_mask_rules_out_is_carried_out_as_idle_by_default() -> None:
    def run(first: int) -> tuple[bool, float]:
        env = FleetDispatchEnv(scenario="paper-fleet", horizon_s=1000.0)
        env.reset(seed=1)
        _, _, _, _, info = env.step(first)
        time = env.plant.now
        return info["masked_action"], time

    ruled_out = 3  # nothing is open at the first decision of seed 1: only 0 is allowed
    env = FleetDispatchEnv(scenario="paper-fleet", horizon_s=1000.0)
    env.reset(seed=1)
    assert not env.action_masks()[ruled_out]
    assert run(ruled_out) == (True, run(0)[1])
    assert run(0)[0] is False


def test_the_cached_buffer_levels_are_those_a_fresh_view_reads() -> None:
    """The observation's level columns are kept between level changes; a view bound afresh
    at every decision, with nothing kept, reads the same observation."""
    env = FleetDispatchEnv(scenario="paper-breakdowns", horizon_s=3000.0)
    rng = np.random.default_rng(3)
    observation, _ = env.reset(seed=5)
    checked = 0
    while env.decision is not None:
        fresh = FleetView(env.scenario, env.layout)
        fresh.bind(env.plant)
        mask = list(env.action_masks())
        assert np.array_equal(observation, fresh.observation(env.decision, mask))
        checked += 1
        allowed = np.flatnonzero(env.action_masks())
        observation, _, _, _, _ = env.step(int(rng.choice(allowed)))
    assert checked > 1000
