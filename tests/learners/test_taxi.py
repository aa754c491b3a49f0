"""Dietterich's taxi on the same core: MAXQ-Q and flat Q reach near-optimal reward."""

from __future__ import annotations

import numpy as np
import pytest

from learners.taxi import Taxi, optimal_average, taxi_graph, train_flat, train_maxq

EVALUATION = 300


def test_taxi_dynamics_follow_dietterich() -> None:
    # Wall between columns 1 and 2 in the top rows: east from (0, 1) is blocked.
    assert Taxi.transition((0, 1, 0, 1), 2) == ((0, 1, 0, 1), -1.0, False)
    assert Taxi.transition((2, 1, 0, 1), 2) == ((2, 2, 0, 1), -1.0, False)
    assert Taxi.transition((0, 0, 0, 1), 4) == ((0, 0, 4, 1), -1.0, False)  # pickup at R
    assert Taxi.transition((0, 1, 0, 1), 4)[1] == -10.0  # illegal pickup
    assert Taxi.transition((0, 4, 4, 1), 5) == ((0, 4, 1, 1), 20.0, True)  # deliver at G


def test_taxi_graph_has_dietterichs_shape() -> None:
    graph = taxi_graph()
    names = {task.name for task in graph.subtasks}
    assert {"Root", "Get", "Put", "NavigateR", "NavigateB", "pickup", "putdown"} <= names
    assert graph.depth[graph.index("north")] == 3


def test_maxq_and_flat_q_reach_near_optimal_reward() -> None:
    # A fixed budget of 4,000 episodes; evaluation on 300 fresh starts (epsilon 0.01).
    optimal = optimal_average(EVALUATION, seed=1)
    maxq = train_maxq(episodes=4000, seed=1, evaluation_episodes=EVALUATION)
    flat = train_flat(episodes=4000, seed=1, evaluation_episodes=EVALUATION)
    assert optimal == pytest.approx(7.61)
    assert maxq.greedy_average >= optimal - 1.0
    assert flat.greedy_average >= optimal - 1.0
    # Training rewards rise from the first episodes to the last.
    assert np.mean(maxq.episode_rewards[-500:]) > np.mean(maxq.episode_rewards[:100]) + 50
