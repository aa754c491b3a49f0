"""A non-learning baseline for the trash task: the nearest can, reserved, by shortest routes.

The paper compares its trash learners only with each other; this rule is the reference
they can approach: a robot carrying trash goes to the Dump by the quickest sequence of
behaviours and puts it; an empty robot reserves the can whose trash is still there, that no
other robot has reserved, and that is quickest to reach (ties to T1), goes there and picks;
if every can left is reserved it heads for the nearest one anyway (it may get there first).
It sees the whole world (cells, not the learners' location classes), so its routes are the
shortest there are: 38 steps for the two robots of scenario ``trash``, 84 for one robot from
the middle of Room 1.
"""

from __future__ import annotations

import heapq
from typing import Any

import numpy as np

from testbeds.trash.world import MOVES, N_CANS, Action, Heading, TrashWorld

Pose = tuple[int, int, int]
"""(x, y, heading)."""


def steps_to(world: TrashWorld, cell: tuple[int, int]) -> dict[Pose, tuple[int, int]]:
    """Per pose, the fewest steps to reach ``cell`` (any heading) and the behaviour to start
    with (-1 at the cell): Dijkstra over the behaviours' durations, backwards from the cell."""
    back: dict[Pose, list[tuple[Pose, int, int]]] = {}
    poses = [(x, y, int(h)) for x, y in world.cells() for h in Heading]
    for x, y, h in poses:
        for move in MOVES:
            outcome = world.outcome(x, y, Heading(h), move)
            if outcome.acted:
                after = (outcome.x, outcome.y, int(outcome.heading))
                back.setdefault(after, []).append(((x, y, h), outcome.duration, int(move)))
    best: dict[Pose, tuple[int, int]] = {}
    queue: list[tuple[int, int, Pose]] = [(0, -1, (cell[0], cell[1], int(h))) for h in Heading]
    heapq.heapify(queue)
    while queue:
        cost, action, pose = heapq.heappop(queue)
        if pose in best:
            continue
        best[pose] = (cost, action)
        for before, duration, first in back.get(pose, ()):
            if before not in best:
                heapq.heappush(queue, (cost + duration, first, before))
    return best


class NearestCan:
    """Nearest unreserved can, shortest routes (see the module docstring)."""

    testbed = "trash"  # the testbed it runs on; the plant refuses it by this

    single_robot = False

    def __init__(self) -> None:
        self.world: TrashWorld | None = None

    def bind(self, world: TrashWorld, rng: np.random.Generator) -> None:
        """Route tables to both cans and the Dump; no reservations."""
        self.world = world
        layout = world.layout
        self._to_can = [steps_to(world, cell) for cell in layout.cans]
        self._to_dump = steps_to(world, layout.dump)
        self._reserved: list[int] = [-1] * world.n_robots

    def act(self, robot: int, view: int, reward: float, now: float) -> int:
        """The robot's next behaviour."""
        world = self.world
        assert world is not None, "bind() first"
        pose = world.poses[robot]
        here = (pose.x, pose.y, int(pose.heading))
        if world.carrying(robot):
            self._reserved[robot] = -1
            if (pose.x, pose.y) == world.layout.dump:
                return int(Action.PUT)
            return self._to_dump[here][1]
        target = self._reserved[robot]
        if target < 0 or not world.at_can(target):
            left = [k for k in range(N_CANS) if world.at_can(k)]
            free = [k for k in left if k not in self._reserved] or left
            target = min(free, key=lambda k: (self._to_can[k][here][0], k))
            self._reserved[robot] = target
        if (pose.x, pose.y) == world.layout.cans[target]:
            return int(Action.PICK)
        return self._to_can[target][here][1]

    def finish(self, robot: int, view: int, reward: float, now: float, terminal: bool) -> None:
        """The episode is over for the robot: its reservation goes."""
        self._reserved[robot] = -1

    def stats(self) -> dict[str, Any]:
        """Nothing learned."""
        return {"learner": None}
