"""nearest-can-v0, the trash task's baseline: shortest routes, one can per robot."""

from __future__ import annotations

import numpy as np

from testbeds.trash.episodes import run_episode
from testbeds.trash.rules import NearestCan, steps_to
from testbeds.trash.world import PAPER_STARTS, SINGLE_START, Heading, TrashWorld


def test_the_routes_are_the_shortest_by_hand() -> None:
    world = TrashWorld()
    to_t2 = steps_to(world, world.layout.cans[1])
    # A1's hand-checked route to T2 (tests/testbeds/test_trash.py): 11 steps, then pick.
    assert to_t2[(6, 3, int(Heading.E))][0] == 11
    assert to_t2[(0, 0, int(Heading.S))] == (0, -1)  # there already


def test_the_pair_splits_the_cans_and_finishes_in_38_steps() -> None:
    world = TrashWorld(starts=PAPER_STARTS)
    rule = NearestCan()
    rule.bind(world, np.random.default_rng(0))
    for _ in range(3):  # every episode the same: the rule holds no state across them
        episode = run_episode(world, rule)
        assert (episode.steps, episode.finished, episode.served) == (38, True, (2, 1))


def test_one_robot_does_both_trips_in_84_steps() -> None:
    world = TrashWorld(starts=(SINGLE_START,))
    rule = NearestCan()
    rule.bind(world, np.random.default_rng(0))
    episode = run_episode(world, rule)
    assert (episode.steps, episode.served) == (84, (1, 1))  # T1 first: T2 first takes 100


def test_two_robots_from_one_cell_do_not_chase_the_same_can() -> None:
    start = PAPER_STARTS[0]
    world = TrashWorld(starts=(start, start))
    rule = NearestCan()
    rule.bind(world, np.random.default_rng(0))
    episode = run_episode(world, rule)
    assert sorted(episode.served) == [1, 2] and episode.steps == 42  # A2 takes T1: 42 steps
