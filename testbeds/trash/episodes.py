"""A trash run as episodes: ``run_episode`` drives a world with a team controller until both
cans are in the Dump (or the cut); the world a scenario makes, one time-series row per episode
and the run's measures (``docs/trash.md`` section 7)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from testbeds.trash.scenario import TrashScenario
from testbeds.trash.world import (
    FIGURE_1,
    N_CANS,
    TRASH_IN_DUMP,
    TrashWorld,
    floor_plan,
    served_labels,
)

TIMESERIES_COLUMNS = (
    "t_steps",
    "episode",
    "steps",
    "finished",
    "behaviours",
    "t1_robot",
    "t2_robot",
)
"""Columns of a trash run's ``timeseries.csv``, one row per episode: the run's clock at the
episode's end, its number (from 1), its steps, whether it was done (1) or cut (0), the
behaviours the robots started, and the robot (1-based, 0 for none) that put each can's trash
in the Dump."""

PAPER_SPLIT = (2, 1)
"""Figure 2's split: T1 served by A2, T2 by A1 (the robot nearer each can's room)."""


def make_world(scenario: TrashScenario, *, single_robot: bool) -> TrashWorld:
    """The scenario's world: every robot of ``robots.start``, or one from ``single_start``."""
    starts = (scenario.robots.single_start,) if single_robot else scenario.robots.start
    return TrashWorld(
        FIGURE_1, starts=starts, durations=scenario.durations, capacity=scenario.robots.capacity
    )


def row(clock: int, number: int, episode: Episode) -> tuple[float, ...]:
    """The time-series row of the ``number``-th episode, ended at ``clock``."""
    return (
        float(clock),
        float(number),
        float(episode.steps),
        float(episode.finished),
        float(episode.behaviours),
        *(float(robot) for robot in episode.served),
    )


def summarize(
    scenario: TrashScenario,
    world: TrashWorld,
    episodes: list[Episode],
    *,
    steps: int,
    behaviours: int,
    policy: Episode | None,
) -> dict[str, Any]:
    """The run's figures (``docs/trash.md`` section 7)."""
    n = len(episodes)
    tail = episodes[n - max(1, round(n * scenario.metrics.tail_share)) :] if n else []
    mean = float(np.mean([e.steps for e in tail])) if tail else None
    done_tail = [e for e in tail if e.finished]
    served_share = {
        f"T{k + 1}": [
            sum(1 for e in done_tail if e.served[k] == robot + 1) / len(done_tail)
            if done_tail
            else None
            for robot in range(world.n_robots)
        ]
        for k in range(N_CANS)
    }
    split = (
        sum(1 for e in done_tail if e.served == PAPER_SPLIT) / len(done_tail)
        if done_tail and world.n_robots == 2
        else None
    )
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "testbed": "trash",
        "headline": "mean_steps_per_episode",
        "headline_value": mean,
        "headline_better": "lower",
        "measures": [
            "mean_steps_per_episode",
            "episodes",
            "mean_steps_per_episode_whole_run",
            "paper_split_share",
        ],
        "learning_curves": [{"x": "episode", "y": "steps", "log": True}],
        "horizon_unit": "steps",
        "steps": steps,
        "robots": world.n_robots,
        "primitive_actions": behaviours,
        "episodes": n,
        "episodes_finished": sum(1 for e in episodes if e.finished),
        "episodes_cut": sum(1 for e in episodes if not e.finished),
        "tail_episodes": len(tail),
        "mean_steps_per_episode": mean,
        "mean_steps_per_episode_whole_run": (
            float(np.mean([e.steps for e in episodes])) if episodes else None
        ),
        "first_episode_steps": episodes[0].steps if episodes else None,
        "served_share": served_share,
        "paper_split_share": split,
    }
    if policy is not None:
        summary["policy_episode"] = {
            "steps": policy.steps,
            "finished": policy.finished,
            "served": list(policy.served),
        }
        # What the report draws (reports.routes): the learned policy as Figure 2 draws it.
        summary["routes"] = {
            "title": f"{policy.steps} steps" + ("" if policy.finished else ", cut"),
            "caption": (
                "The learned policy as the paper's Figure 2 draws it: the episode played "
                "frozen after the run, each robot's route (A1 blue, A2 red) and the cans it "
                "put in the Dump."
            ),
            "plan": floor_plan(world.layout),
            "paths": [[list(cell) for cell in path] for path in policy.paths],
            "labels": served_labels(policy.served, world.n_robots),
        }
    return summary


class TeamController(Protocol):
    """Decides for the robots of a world, one robot at a time (tau_continue)."""

    def act(self, robot: int, view: int, reward: float, now: float) -> int:
        """The next behaviour of ``robot``, which sees ``view``; ``reward`` is what its last
        behaviour earned (0 at its first decision of an episode), ``now`` the run's clock."""
        ...

    def finish(self, robot: int, view: int, reward: float, now: float, terminal: bool) -> None:
        """The episode is over for ``robot``: ``terminal`` if its task is done, else cut."""
        ...


@dataclass
class Episode:
    """What one episode was.

    Attributes:
        steps: steps until both cans were in the Dump (or until the cut).
        finished: the task was done (not cut).
        behaviours: behaviours started, all robots together.
        served: per can, the 1-based robot that put its trash in the Dump (0: none).
        paths: per robot, the cells it passed through, in order (when recorded).
    """

    steps: int
    finished: bool
    behaviours: int
    served: tuple[int, ...]
    paths: list[list[tuple[int, int]]] = field(default_factory=list)


def run_episode(
    world: TrashWorld,
    controller: TeamController,
    *,
    clock: int = 0,
    max_steps: int = 2000,
    record_paths: bool = False,
) -> Episode:
    """One episode from the starts: every robot decides when its behaviour ends.

    Rewards are minus each behaviour's duration, so a robot's return is minus the steps it
    spent working. Robots whose behaviours end at the same step land and decide in index
    order, after all of them have landed (two picks of one can at the same step: the lower
    index gets it). A robot for which nothing is left (no trash at a can, none on it) ends
    its episode then and waits; the episode ends when both cans' trash is in the Dump, or is
    cut at ``max_steps`` (a behaviour that would end later is interrupted at the cut).

    Args:
        world: the world, reset here.
        controller: decides every behaviour.
        clock: the run's clock at the episode's start (steps of earlier episodes), passed
            on as ``now`` so that schedules run across episodes.
        max_steps: the episode's cut.
        record_paths: record every robot's cells (for drawing a policy).
    """
    world.reset()
    n = world.n_robots
    served = [0] * N_CANS
    paths: list[list[tuple[int, int]]] = (
        [[(pose.x, pose.y)] for pose in world.poses] if record_paths else []
    )
    free = [0.0] * n  # when each robot's behaviour ends; inf once it waits for good
    started = [0] * n
    behaviours = 0
    for robot in range(n):
        if world.idle(robot):
            free[robot] = math.inf
            continue
        action = controller.act(robot, world.view(robot), 0.0, float(clock))
        free[robot] = world.begin(robot, action)
        behaviours += 1
    while True:
        now = min(free)
        if now == math.inf:
            # Every robot waits and the task is not done: the world is stuck (cannot happen
            # in a layout where every can and the Dump are reachable).
            return Episode(int(max_steps), False, behaviours, tuple(served), paths)
        if now > max_steps:
            _cut(world, controller, free, started, at=max_steps, now=clock + max_steps)
            return Episode(max_steps, False, behaviours, tuple(served), paths)
        # Every behaviour ending now lands first; then the robots decide, in index order.
        landing = [robot for robot in range(n) if free[robot] == now]
        for robot in landing:
            carrying = robot in world.trash
            world.end(robot)
            if record_paths:
                pose = world.poses[robot]
                if world.last_via is not None and paths[robot][-1] != world.last_via:
                    paths[robot].append(world.last_via)
                if paths[robot][-1] != (pose.x, pose.y):
                    paths[robot].append((pose.x, pose.y))
            if carrying:  # a put may have landed: each can reaches the Dump once
                for k in range(N_CANS):
                    if world.trash[k] == TRASH_IN_DUMP and not served[k]:
                        served[k] = robot + 1
        if world.done or now >= max_steps:
            done = world.done
            for robot in landing:
                reward = -float(now - started[robot])
                controller.finish(robot, world.view(robot), reward, float(clock + now), done)
                free[robot] = math.inf
            _cut(world, controller, free, started, at=int(now), now=clock + now, terminal=done)
            return Episode(int(now), done, behaviours, tuple(served), paths)
        for robot in landing:
            reward = -float(now - started[robot])
            if world.idle(robot):
                controller.finish(robot, world.view(robot), reward, float(clock + now), True)
                free[robot] = math.inf
                continue
            action = controller.act(robot, world.view(robot), reward, float(clock + now))
            started[robot] = int(now)
            free[robot] = now + world.begin(robot, action)
            behaviours += 1


def _cut(
    world: TrashWorld,
    controller: TeamController,
    free: list[float],
    started: list[int],
    *,
    at: int,
    now: float,
    terminal: bool = False,
) -> None:
    """End the episode at step ``at`` for every robot still in a behaviour, unlanded: its
    reward is minus the steps it ran."""
    for robot in range(world.n_robots):
        if free[robot] != math.inf:
            world.interrupt(robot)
            controller.finish(robot, world.view(robot), -float(at - started[robot]), now, terminal)
            free[robot] = math.inf
