"""The learners' mix reward (``learners.agv_reward``): successes weighted by how far their
part type lags the demanded mix, and the lagging type in the state that the reward weighs."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

import dispatchers
from fms.run import simulate
from fms.scenario import load_scenario
from learners.agv_reward import STEP_S, MixReward
from learners.policy import PolicyError


def _plant(delivered: list[int], offered: list[int], now: float = 0.0) -> SimpleNamespace:
    return SimpleNamespace(
        n_types=len(delivered),
        delivered_by_type=delivered,
        offered_by_type=offered,
        env=SimpleNamespace(now=now),
    )


def test_a_success_is_weighted_by_the_lagging_types_share_over_its_own() -> None:
    plant = _plant([9, 19, 4, 0], [19, 19, 9, 9])  # shares (d+1)/(a+1): 1/2, 1, 1/2, 1/10
    mix = MixReward(plant, 0.0)  # type: ignore[arg-type]
    assert mix.lagging() == 3
    # Loading a part of type 2 (0 -> 2), putting it down (2 -> 0), unloading an assembly of
    # type 4 (4 + 4 = 8 -> 0): the weight is min share / the type's share.
    assert mix(20.0, 0, 2) == pytest.approx(20.0 * 0.1 / 1.0)
    assert mix(20.0, 2, 0) == pytest.approx(2.0)
    assert mix(20.0, 8, 0) == 20.0  # the lagging type earns the full reward
    assert mix(20.0, 0, 5) == pytest.approx(20.0 * 0.1 / 0.5)  # an assembly of type 1
    # Steps and failures, and an action that loaded nothing, are paid as the plant pays.
    assert mix(-1.0, 0, 0) == -1.0 and mix(-5.0, 3, 3) == -5.0 and mix(20.0, 3, 3) == 20.0


def test_a_window_counts_only_its_own_arrivals_and_deliveries() -> None:
    plant = _plant([0, 0], [0, 0])
    mix = MixReward(plant, 2 * STEP_S)  # type: ignore[arg-type]
    plant.env.now = STEP_S  # type 1 served, type 2 not: at the mark (1, 0) of (10, 10)
    plant.delivered_by_type, plant.offered_by_type = [10, 0], [10, 10]
    assert mix.lagging() == 1
    plant.env.now = 3 * STEP_S  # since then type 2 alone: the window starts at the first mark
    plant.delivered_by_type, plant.offered_by_type = [10, 10], [20, 20]
    assert mix.lagging() == 0  # (0+1)/(10+1) against (10+1)/(10+1)
    whole = MixReward(plant, 0.0)  # type: ignore[arg-type]
    assert whole.lagging() == 0 and whole(20.0, 0, 2) == pytest.approx(20.0)


def test_the_mix_reward_trains_and_its_policy_is_refused_under_the_paper_reward(
    tmp_path: Path,
) -> None:
    scenario = load_scenario("paper-slow")
    learner = dispatchers.make("selfish-hrl", reward="mix")
    result = simulate(scenario, learner, seed=4, horizon_s=6000.0)
    assert learner.config["reward"] == "mix" and learner.config["mix_window_s"] == 0.0
    # A learner's reward setting changes what it learns from, not what the plant pays.
    paper = simulate(scenario, dispatchers.make("selfish-hrl"), seed=4, horizon_s=6000.0)
    assert result.summary["reward_total"] != paper.summary["reward_total"]
    path = tmp_path / "policy.npz"
    learner.save_policy(path)
    frozen = dispatchers.make("selfish-hrl")
    frozen.load_policy(path)
    with pytest.raises(PolicyError, match=r"reward='mix', this run has reward='paper'"):
        simulate(scenario, frozen, seed=5, horizon_s=100.0)
    again = dispatchers.make("selfish-hrl", reward="mix")
    again.load_policy(path)
    assert simulate(scenario, again, seed=5, horizon_s=100.0).summary["horizon_s"] == 100.0


def test_the_reward_setting_is_checked() -> None:
    with pytest.raises(ValueError, match="reward must be one of paper, mix"):
        dispatchers.make("coop-hrl", reward="deficit")
    with pytest.raises(ValueError, match='mix_window_s is a setting of reward = "mix"'):
        dispatchers.make("coop-hrl", mix_window_s=600.0)
