"""The trash world: the paper's state counts, and its dynamics on hand-checked cases.

Cells are (x, y) with y growing southwards (``testbeds.trash.world.FIGURE_1``): Room 2 is x 0..4,
y 0..4; Room 1 x 0..4, y 6..10; the corridor x 6, y 2..8 with the doors of Room 2, Room 3 and
Room 1 at y 2, 5 and 8; Room 3 x 8..12, y 0..10. T2 at (0, 0), T1 at (0, 6), the Dump at
(12, 10). Durations: 1 per cell, 1 per turn, 2 per doorway, 1 per pick or put.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import pytest

from testbeds.trash.episodes import run_episode
from testbeds.trash.world import (
    AT_CAN,
    CARRIED,
    FIGURE_1,
    GONE,
    HALL,
    MOVES,
    N_CLASSES,
    N_LOCATIONS,
    N_VIEWS,
    PAPER_STARTS,
    SINGLE_START,
    Action,
    Heading,
    Pose,
    TrashWorld,
    Zone,
    legal_moves_by_location,
)

A = Action

# The shortest collection of one can (Dijkstra over poses gives 38 steps for each of these).
A1_COLLECTS_T2 = [
    (A.CORRIDOR_NORTH, 1),  # (6, 3) facing N
    (A.CORRIDOR_MOVE, 1),  # (6, 2), Room 2's door
    (A.ENTER_DOOR, 2),  # (4, 2) facing W
    (A.FIND_WALL_W, 4),  # (0, 2)
    (A.ALIGN_LEFT, 1),  # facing N, the west wall on the left
    (A.FOLLOW_WALL, 2),  # (0, 0): T2
    (A.PICK, 1),
    (A.FIND_WALL_E, 5),  # a turn and 4 cells: (4, 0)
    (A.EXIT_DOOR, 4),  # 2 cells along the east wall to (4, 2), the doorway: (6, 2) facing E
    (A.CORRIDOR_SOUTH, 1),
    (A.CORRIDOR_MOVE, 3),  # (6, 5), Room 3's door
    (A.ENTER_DOOR, 2),  # (8, 5) facing E
    (A.FIND_WALL_E, 4),  # (12, 5)
    (A.ALIGN_LEFT, 1),  # facing S
    (A.FOLLOW_WALL, 5),  # (12, 10): the Dump
    (A.PUT, 1),
]
A2_COLLECTS_T1 = [
    (A.CORRIDOR_SOUTH, 1),  # (6, 7) facing S
    (A.CORRIDOR_MOVE, 1),  # (6, 8), Room 1's door
    (A.ENTER_DOOR, 2),  # (4, 8) facing W
    (A.FIND_WALL_W, 4),  # (0, 8)
    (A.ALIGN_LEFT, 1),  # facing N
    (A.FOLLOW_WALL, 2),  # (0, 6): T1
    (A.PICK, 1),
    (A.FIND_WALL_E, 5),  # (4, 6)
    (A.EXIT_DOOR, 4),  # (4, 8), then the doorway: (6, 8) facing E
    (A.CORRIDOR_NORTH, 1),
    (A.CORRIDOR_MOVE, 3),  # (6, 5)
    (A.ENTER_DOOR, 2),
    (A.FIND_WALL_E, 4),
    (A.ALIGN_LEFT, 1),
    (A.FOLLOW_WALL, 5),
    (A.PUT, 1),
]


@dataclass
class Script:
    """A controller that plays fixed plans and records what it is told."""

    plans: list[list[tuple[Action, int]]]
    rewards: list[list[float]] = field(default_factory=list)
    finished: list[tuple[int, float, bool]] = field(default_factory=list)
    times: list[list[float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.rewards = [[] for _ in self.plans]
        self.times = [[] for _ in self.plans]
        self._next = [0] * len(self.plans)

    def act(self, robot: int, view: int, reward: float, now: float) -> int:
        self.rewards[robot].append(reward)
        self.times[robot].append(now)
        action = self.plans[robot][self._next[robot]][0]
        self._next[robot] += 1
        return int(action)

    def finish(self, robot: int, view: int, reward: float, now: float, terminal: bool) -> None:
        self.rewards[robot].append(reward)
        self.finished.append((robot, now, terminal))


def test_the_state_counts_are_the_papers() -> None:
    assert N_CLASSES == 9 * 3 + 4
    assert N_LOCATIONS == ((9 * 3) + 4) * 4 == 124
    assert N_VIEWS == 124 * 3 * 3 == 1116
    world = TrashWorld(starts=(SINGLE_START,))
    classes = Counter(world.location_class(x, y) for x, y in world.cells())
    assert sorted(classes) == list(range(N_CLASSES))  # every class has cells
    views = {
        world.location(x, y, h) * 9 + s1 * 3 + s2
        for x, y in world.cells()
        for h in Heading
        for s1 in (AT_CAN, CARRIED, GONE)
        for s2 in (AT_CAN, CARRIED, GONE)
    }
    assert views == set(range(N_VIEWS))


def test_each_room_has_nine_classes_and_the_corridor_four() -> None:
    world = TrashWorld()
    for k, room in enumerate(FIGURE_1.rooms):
        found = {
            world.location_class(x, y)
            for x in range(room.x0, room.x1 + 1)
            for y in range(room.y0, room.y1 + 1)
        }
        assert found == set(range(9 * k, 9 * k + 9))
    corridor = {world.location_class(6, y) for y in range(2, 9)}
    assert corridor == {27, 28, 29, HALL}
    assert world.location_class(6, 8) == 27  # Room 1's door
    assert world.location_class(6, 2) == 28  # Room 2's door
    assert world.location_class(6, 5) == 29  # Room 3's door
    assert world.location_class(0, 6) == Zone.NW  # T1: Room 1's north-west corner
    assert world.location_class(0, 0) == 9 + Zone.NW  # T2
    assert world.location_class(12, 10) == 18 + Zone.SE  # the Dump


def test_which_behaviours_act_depends_on_the_location_class_alone() -> None:
    table = legal_moves_by_location(TrashWorld())  # raises if two cells of a class differ
    assert len(table) == N_LOCATIONS
    middle_of_room1 = TrashWorld(starts=(SINGLE_START,))
    loc = middle_of_room1.location(2, 8, Heading.N)
    assert table[loc] == (A.FIND_WALL_N, A.FIND_WALL_E, A.FIND_WALL_S, A.FIND_WALL_W)
    # Room 2's door, facing north: no door further north.
    door = middle_of_room1.location(6, 2, Heading.N)
    assert table[door] == (A.ENTER_DOOR, A.CORRIDOR_SOUTH)


@pytest.mark.parametrize(
    ("pose", "action", "expected"),
    [
        # find wall: a turn and the cells to the wall; facing it already, nothing.
        (Pose(2, 8, Heading.N), A.FIND_WALL_N, (2, 6, Heading.N, 2, True)),
        (Pose(2, 8, Heading.N), A.FIND_WALL_W, (0, 8, Heading.W, 3, True)),
        (Pose(0, 8, Heading.W), A.FIND_WALL_W, (0, 8, Heading.W, 1, False)),
        (Pose(0, 8, Heading.N), A.FIND_WALL_W, (0, 8, Heading.W, 1, True)),  # a turn only
        # align: only facing a wall; left = a quarter turn clockwise.
        (Pose(0, 8, Heading.W), A.ALIGN_LEFT, (0, 8, Heading.N, 1, True)),
        (Pose(0, 8, Heading.W), A.ALIGN_RIGHT, (0, 8, Heading.S, 1, True)),
        (Pose(2, 8, Heading.W), A.ALIGN_LEFT, (2, 8, Heading.W, 1, False)),
        # follow wall: along a wall beside the robot, to the corner ahead.
        (Pose(0, 8, Heading.N), A.FOLLOW_WALL, (0, 6, Heading.N, 2, True)),
        (Pose(0, 8, Heading.S), A.FOLLOW_WALL, (0, 10, Heading.S, 2, True)),
        (Pose(2, 8, Heading.N), A.FOLLOW_WALL, (2, 8, Heading.N, 1, False)),  # no wall beside
        (Pose(0, 6, Heading.N), A.FOLLOW_WALL, (0, 6, Heading.N, 1, False)),  # facing a wall
        # exit: from the door's wall, along it to the door, through the doorway.
        (Pose(4, 6, Heading.E), A.EXIT_DOOR, (6, 8, Heading.E, 4, True)),
        (Pose(4, 8, Heading.N), A.EXIT_DOOR, (6, 8, Heading.E, 2, True)),
        (Pose(0, 6, Heading.E), A.EXIT_DOOR, (0, 6, Heading.E, 1, False)),
        (Pose(8, 0, Heading.N), A.EXIT_DOOR, (6, 5, Heading.W, 7, True)),  # Room 3's west wall
        # the corridor: enter at a door, turn north or south, move to the next door.
        (Pose(6, 5, Heading.W), A.ENTER_DOOR, (8, 5, Heading.E, 2, True)),  # any heading
        (Pose(6, 5, Heading.S), A.ENTER_DOOR, (8, 5, Heading.E, 2, True)),
        (Pose(6, 3, Heading.S), A.ENTER_DOOR, (6, 3, Heading.S, 1, False)),  # between doors
        (Pose(6, 3, Heading.E), A.CORRIDOR_SOUTH, (6, 3, Heading.S, 1, True)),
        (Pose(6, 3, Heading.S), A.CORRIDOR_SOUTH, (6, 3, Heading.S, 1, False)),
        (Pose(6, 3, Heading.S), A.CORRIDOR_MOVE, (6, 5, Heading.S, 2, True)),
        (Pose(6, 3, Heading.N), A.CORRIDOR_MOVE, (6, 2, Heading.N, 1, True)),
        (Pose(6, 5, Heading.S), A.CORRIDOR_MOVE, (6, 8, Heading.S, 3, True)),
        (Pose(6, 8, Heading.S), A.CORRIDOR_MOVE, (6, 8, Heading.S, 1, False)),  # the south end
        (Pose(6, 5, Heading.E), A.CORRIDOR_MOVE, (6, 5, Heading.E, 1, False)),  # not aligned
        (Pose(6, 5, Heading.N), A.FIND_WALL_N, (6, 5, Heading.N, 1, False)),  # a room behaviour
    ],
)
def test_a_behaviour_lands_where_and_when_it_should(
    pose: Pose, action: Action, expected: tuple[int, int, Heading, int, bool]
) -> None:
    outcome = TrashWorld().outcome(pose.x, pose.y, pose.heading, action)
    assert (outcome.x, outcome.y, outcome.heading, outcome.duration, outcome.acted) == expected


def test_two_robots_on_their_shortest_plans_finish_at_step_38() -> None:
    world = TrashWorld(starts=PAPER_STARTS)
    script = Script([A1_COLLECTS_T2, A2_COLLECTS_T1])
    episode = run_episode(world, script, clock=1000, record_paths=True)
    assert (episode.steps, episode.finished, episode.behaviours) == (38, True, 32)
    assert episode.served == (2, 1)  # T1 by A2, T2 by A1: Figure 2's split
    # The rewards are minus the durations; a robot's return is minus its working steps.
    assert script.rewards[0][1:] == [-float(d) for _, d in A1_COLLECTS_T2]
    assert sum(script.rewards[1]) == -38.0
    # A1 lands first (index order) and has nothing left: its episode ends (terminal); A2's
    # put then ends the task.
    assert script.finished == [(0, 1038.0, True), (1, 1038.0, True)]
    assert script.times[0][:3] == [1000.0, 1001.0, 1002.0]
    assert episode.paths[0][:4] == [(6, 3), (6, 2), (4, 2), (0, 2)]
    assert (4, 2) in episode.paths[0][6:9]  # the exit's turn at the doorway is drawn
    assert episode.paths[1][-1] == (12, 10)


def test_one_robot_collects_both_cans_in_two_trips() -> None:
    world = TrashWorld(starts=(Pose(6, 3, Heading.E),))
    # T2's trip, then from the Dump facing S: T1's, and back.
    to_t1 = [
        (A.FIND_WALL_N, 11),  # a turn and 10 cells: (12, 0)
        (A.ALIGN_RIGHT, 1),  # facing W
        (A.FOLLOW_WALL, 4),  # (8, 0)
        (A.EXIT_DOOR, 7),  # 5 cells to (8, 5), the doorway: (6, 5) facing W
        (A.CORRIDOR_SOUTH, 1),
        (A.CORRIDOR_MOVE, 3),
        (A.ENTER_DOOR, 2),
        (A.FIND_WALL_W, 4),
        (A.ALIGN_LEFT, 1),
        (A.FOLLOW_WALL, 2),
        (A.PICK, 1),
    ]
    script = Script([A1_COLLECTS_T2 + to_t1 + A2_COLLECTS_T1[7:]])
    episode = run_episode(world, script)
    assert episode.finished and episode.served == (1, 1)
    assert episode.steps == 38 + sum(d for _, d in to_t1) + sum(d for _, d in A2_COLLECTS_T1[7:])


def test_pick_and_put_act_only_where_they_can() -> None:
    world = TrashWorld(starts=(Pose(0, 6, Heading.N), Pose(0, 6, Heading.N)))
    assert world.legal(0, A.PICK) and not world.legal(0, A.PUT)
    assert world.view(0) % 9 == AT_CAN * 3 + AT_CAN
    # Both pick at once: the first to land (robot 1) gets T1, the other's pick fails.
    assert world.begin(0, A.PICK) == 1 and world.begin(1, A.PICK) == 1
    assert world.end(0) is True and world.end(1) is False
    assert world.trash_status(0) == "robot1"
    assert world.view(0) % 9 == CARRIED * 3 + AT_CAN
    assert world.view(1) % 9 == GONE * 3 + AT_CAN  # taken by the other robot
    assert not world.legal(0, A.PUT)  # not at the Dump
    world.check()


def test_a_robot_carries_one_cans_trash_unless_capacity_says_two() -> None:
    for capacity, second in ((1, False), (2, True)):
        world = TrashWorld(starts=(Pose(0, 0, Heading.N),), capacity=capacity)
        world.trash[0] = 0  # already carrying T1; T2 is here
        assert world.legal(0, A.PICK) is second
        world.begin(0, A.PICK)
        assert world.end(0) is second
    with pytest.raises(ValueError, match="capacity must be 1 or 2"):
        TrashWorld(capacity=3)


def test_an_episode_is_cut_after_max_steps() -> None:
    world = TrashWorld()
    spin = [(A.CORRIDOR_NORTH, 1), (A.CORRIDOR_SOUTH, 1)] * 20
    script = Script([spin, spin])
    episode = run_episode(world, script, max_steps=7)
    assert (episode.steps, episode.finished) == (7, False)
    assert script.finished == [(0, 7.0, False), (1, 7.0, False)]
    assert script.rewards[0][-1] == -1.0  # the interrupted behaviour, up to the cut


def test_every_navigation_behaviour_is_listed_once() -> None:
    assert len(MOVES) == 12 and A.PICK not in MOVES and A.PUT not in MOVES
