"""Dietterich's taxi on the same MAXQ core: MAXQ-Q and flat Q reach near-optimal reward.

The 5 x 5 grid with its walls and four stations R, G, Y, B; 500 states (taxi location x
passenger location, one of the four stations or in the taxi, x destination); six actions
(south, north, east, west, pickup, putdown); -1 per step, +20 for a delivery (which ends the
episode), -10 for an illegal pickup or putdown. The MAXQ graph is Dietterich's:
Root -> Get, Put; Get -> Navigate(t) (t in R, G, Y, B), Pickup; Put -> Navigate(t), Putdown;
Navigate(t) -> North, South, East, West.

The sanity domain of the learners' core, single-agent and episodic; it lives beside the tests
that are its only use, and is no testbed the runner drives (the paper's multi-agent taxi is
``testbeds.taxi``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from learners.flatq import FlatQ
from learners.maxq import HierarchicalAgent, Settings, Subtask, Tables, TaskGraph
from learners.schedules import Constant, DivideBySelf, Schedule

STATIONS = ((0, 0), (0, 4), (4, 0), (4, 3))
"""R, G, Y, B as (row, column), row 0 at the top."""
IN_TAXI = 4
SOUTH, NORTH, EAST, WEST, PICKUP, PUTDOWN = range(6)
# Walls: a move east from (row, col) is blocked if (row, col) is here; west from col + 1.
_WALLS_EAST = {(0, 1), (1, 1), (3, 0), (3, 2), (4, 0), (4, 2)}

TaxiState = tuple[int, int, int, int]
"""(row, column, passenger location 0-3 or IN_TAXI, destination 0-3)."""


class Taxi:
    """The episodic single-taxi domain, seeded by its own generator."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.state: TaxiState = (0, 0, 0, 1)

    def reset(self) -> TaxiState:
        """A uniformly random start: taxi anywhere, passenger and destination distinct stations."""
        row, col = (int(x) for x in self.rng.integers(5, size=2))
        passenger = int(self.rng.integers(4))
        destination = int(self.rng.integers(3))
        destination += destination >= passenger
        self.state = (row, col, passenger, destination)
        return self.state

    @staticmethod
    def transition(state: TaxiState, action: int) -> tuple[TaxiState, float, bool]:
        """Deterministic dynamics: (next state, reward, episode over)."""
        row, col, passenger, destination = state
        if action == SOUTH:
            return (min(row + 1, 4), col, passenger, destination), -1.0, False
        if action == NORTH:
            return (max(row - 1, 0), col, passenger, destination), -1.0, False
        if action == EAST:
            blocked = col == 4 or (row, col) in _WALLS_EAST
            return (row, col if blocked else col + 1, passenger, destination), -1.0, False
        if action == WEST:
            blocked = col == 0 or (row, col - 1) in _WALLS_EAST
            return (row, col if blocked else col - 1, passenger, destination), -1.0, False
        if action == PICKUP:
            if passenger < IN_TAXI and STATIONS[passenger] == (row, col):
                return (row, col, IN_TAXI, destination), -1.0, False
            return state, -10.0, False
        if passenger == IN_TAXI and STATIONS[destination] == (row, col):
            return (row, col, destination, destination), 20.0, True
        return state, -10.0, False

    def step(self, action: int) -> tuple[TaxiState, float, bool]:
        """Apply ``action``."""
        self.state, reward, done = self.transition(self.state, action)
        return self.state, reward, done


def taxi_graph() -> TaskGraph:
    """Dietterich's MAXQ graph for the taxi, with his state abstractions."""
    moves = [
        Subtask(name=name, action=code)
        for name, code in (("south", SOUTH), ("north", NORTH), ("east", EAST), ("west", WEST))
    ]

    def pickup_key(s: TaxiState, pos: int) -> int:
        return (s[0] * 5 + s[1]) * 5 + s[2]

    def putdown_key(s: TaxiState, pos: int) -> int:
        return ((s[0] * 5 + s[1]) * 5 + s[2]) * 4 + s[3]

    tasks: list[Subtask] = [Subtask(name="Root")]  # completed below
    first_move = len(tasks)
    tasks.extend(moves)
    move_ids = tuple(range(first_move, first_move + 4))
    pickup = len(tasks)
    tasks.append(Subtask(name="pickup", action=PICKUP, key=pickup_key, key_size=125))
    putdown = len(tasks)
    tasks.append(Subtask(name="putdown", action=PUTDOWN, key=putdown_key, key_size=500))

    def nav_key(s: TaxiState, pos: int) -> int:
        return s[0] * 5 + s[1]

    navs = []
    for t, (name, (row, col)) in enumerate(zip("RGYB", STATIONS, strict=True)):

        def at_target(s: TaxiState, row: int = row, col: int = col) -> bool:
            return s[0] == row and s[1] == col

        navs.append(len(tasks))
        tasks.append(
            Subtask(
                name=f"Navigate{name}",
                children=move_ids,
                key=nav_key,
                key_size=25,
                terminated=at_target,
            )
        )
        del t

    def get_done(s: TaxiState) -> bool:
        return s[2] == IN_TAXI

    def put_done(s: TaxiState) -> bool:
        return s[2] != IN_TAXI

    get = len(tasks)
    tasks.append(
        Subtask(
            name="Get",
            children=(*navs, pickup),
            key=lambda s, pos: s[2],
            key_size=5,
            terminated=get_done,
        )
    )
    put = len(tasks)
    tasks.append(
        Subtask(
            name="Put",
            children=(*navs, putdown),
            key=lambda s, pos: s[3],
            key_size=4,
            terminated=put_done,
        )
    )
    tasks[0] = Subtask(
        name="Root",
        children=(get, put),
        key=lambda s, pos: s[2] * 4 + s[3],
        key_size=20,
    )
    return TaskGraph(tasks, root=0)


@dataclass(frozen=True)
class TrainingResult:
    """What a taxi training run produced.

    Attributes:
        episode_rewards: the reward of every training episode.
        greedy_average: average reward per episode of the greedy policy afterwards.
        steps: primitive steps taken in training.
    """

    episode_rewards: tuple[float, ...]
    greedy_average: float
    steps: int


DEFAULT_EPSILON = DivideBySelf(start=0.2, every=2000.0)
"""Exploration for the taxi: 0.2, then x <- x / (1 + x) every 2,000 steps (the paper's taxi
rule, 0.1 every 5,000, made a little faster for the single-taxi budget)."""

EVALUATION_EPSILON = 0.01
"""Evaluation acts greedily but for this chance of a random action: a frozen table can hold
untried choices (an illegal pickup never tried at some square) whose zero value beats every
tried one, and a purely greedy taxi would repeat it until the episode is cut."""

MAX_EPISODE_STEPS = 200
"""Episodes are cut after this many steps (a greedy policy can loop early in learning)."""


def _run_episode(
    taxi: Taxi,
    act: Callable[[TaxiState, float, float], int],
    finish: Callable[[TaxiState, float, float, bool], None] | None = None,
    clock: int = 0,
) -> tuple[float, int]:
    """One episode; ``clock`` counts steps across episodes (the learners' schedules)."""
    state = taxi.reset()
    reward = 0.0
    total = 0.0
    for step in range(1, MAX_EPISODE_STEPS + 1):
        action = act(state, reward, float(clock + step))
        state, reward, done = taxi.step(action)
        total += reward
        if done:
            break
    if finish is not None:
        finish(state, reward, float(clock + step), done)
    return total, step


def train_maxq(
    *,
    episodes: int,
    seed: int,
    alpha: Schedule | None = None,
    epsilon: Schedule | None = None,
    gamma: float = 1.0,
    evaluation_episodes: int = 500,
    evaluation_epsilon: float = EVALUATION_EPSILON,
) -> TrainingResult:
    """Train MAXQ-Q on the taxi for ``episodes`` and evaluate its near-greedy policy."""
    graph = taxi_graph()
    settings = Settings(
        alpha=alpha or Constant(0.25),
        epsilon=epsilon or DEFAULT_EPSILON,
        gamma=gamma,
        first_update="blend",
        evaluation_epsilon=0.01,
        planning=False,
    )
    root_rng = np.random.default_rng(np.random.SeedSequence(seed))
    env_rng, agent_rng, eval_rng = root_rng.spawn(3)
    agent = HierarchicalAgent(graph, Tables(graph), settings, agent_rng)
    taxi = Taxi(env_rng)
    rewards = []
    steps = 0
    for _ in range(episodes):
        total, n = _run_episode(taxi, agent.step, agent.finish, clock=steps)
        rewards.append(total)
        steps += n
    settings.learning = settings.exploring = False
    settings.evaluation_epsilon = evaluation_epsilon
    evaluation = Taxi(eval_rng)
    scores = [
        _run_episode(evaluation, agent.step, agent.finish)[0] for _ in range(evaluation_episodes)
    ]
    return TrainingResult(tuple(rewards), float(np.mean(scores)), steps)


def train_flat(
    *,
    episodes: int,
    seed: int,
    alpha: Schedule | None = None,
    epsilon: Schedule | None = None,
    gamma: float = 1.0,
    evaluation_episodes: int = 500,
    evaluation_epsilon: float = EVALUATION_EPSILON,
) -> TrainingResult:
    """Train flat Q-learning on the taxi for ``episodes`` and evaluate its near-greedy policy."""
    root_rng = np.random.default_rng(np.random.SeedSequence(seed))
    env_rng, agent_rng, eval_rng = root_rng.spawn(3)
    learner = FlatQ(
        n_actions=6,
        alpha=alpha or Constant(0.25),
        epsilon=epsilon or DEFAULT_EPSILON,
        gamma=gamma,
        rng=agent_rng,
    )
    taxi = Taxi(env_rng)

    def finish(state: TaxiState, reward: float, now: float, done: bool) -> None:
        learner.finish(reward, now, terminal=done)

    rewards = []
    steps = 0
    for _ in range(episodes):
        total, n = _run_episode(taxi, learner.step, finish, clock=steps)
        rewards.append(total)
        steps += n
    learner.learning = learner.exploring = False
    learner.evaluation_epsilon = evaluation_epsilon
    evaluation = Taxi(eval_rng)
    scores = [_run_episode(evaluation, learner.step, finish)[0] for _ in range(evaluation_episodes)]
    return TrainingResult(tuple(rewards), float(np.mean(scores)), steps)


def optimal_average(evaluation_episodes: int, seed: int) -> float:
    """The optimal policy's average reward over the same evaluation starts (value iteration)."""
    states = [(r, c, p, d) for r in range(5) for c in range(5) for p in range(5) for d in range(4)]
    value = dict.fromkeys(states, 0.0)
    for _ in range(100):
        for s in states:
            if s[2] == s[3] and s[2] != IN_TAXI:
                continue  # delivered: terminal
            best = -np.inf
            for action in range(6):
                s2, reward, done = Taxi.transition(s, action)
                best = max(best, reward + (0.0 if done else value[s2]))
            value[s] = best
    root_rng = np.random.default_rng(np.random.SeedSequence(seed))
    eval_rng = root_rng.spawn(3)[2]
    evaluation = Taxi(eval_rng)
    return float(np.mean([value[evaluation.reset()] for _ in range(evaluation_episodes)]))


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
