"""The paper's first testbed: two-robot trash collection (Section 2.1 and 4.1, Figure 1).

Three rooms and a corridor; trash can T1 in Room 1, T2 in Room 2, the Dump in Room 3. The
robots' behaviours (find a wall, align with it, follow it, exit or enter a door, align or move
in the corridor, pick, put) are macro moves on a grid of cells; each lasts a whole number of
steps (its duration). The episode ends when the trash of both cans is in the Dump. Every
choice the paper leaves open is in ``docs/trash.md``.

What a robot sees is the paper's percept: its room, its location class in the room (a
corner, beside one of the four walls, or the open middle: 9 per room; in the corridor, at one
of the three doors or between them: 4), and its heading, 124 values; and per can whether its
trash is still at the can, carried by this robot, or gone (carried by the other robot or in
the Dump): 124 x 3 x 3 = 1,116 views.

This module is the domain alone: no learner, no drawing. ``testbeds.trash.episodes.run_episode``
drives it with any ``TeamController``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum


class Heading(IntEnum):
    """A robot's orientation, clockwise from north (y grows southwards)."""

    N = 0
    E = 1
    S = 2
    W = 3


_STEP = {Heading.N: (0, -1), Heading.E: (1, 0), Heading.S: (0, 1), Heading.W: (-1, 0)}


class Action(IntEnum):
    """The paper's primitive behaviours."""

    FIND_WALL_N = 0
    FIND_WALL_E = 1
    FIND_WALL_S = 2
    FIND_WALL_W = 3
    ALIGN_LEFT = 4
    """Facing a wall, turn so that it is on the left (a quarter turn clockwise)."""
    ALIGN_RIGHT = 5
    """Facing a wall, turn so that it is on the right (a quarter turn anticlockwise)."""
    FOLLOW_WALL = 6
    EXIT_DOOR = 7
    ENTER_DOOR = 8
    CORRIDOR_NORTH = 9
    CORRIDOR_SOUTH = 10
    CORRIDOR_MOVE = 11
    PICK = 12
    PUT = 13


MOVES: tuple[Action, ...] = tuple(a for a in Action if a not in (Action.PICK, Action.PUT))
"""The navigation behaviours (every action but pick and put)."""

ACTION_NAMES = tuple(a.name.lower().replace("_", "-") for a in Action)
"""``find-wall-n`` .. ``put``, by action code."""


class Zone(IntEnum):
    """Location classes inside a room: its corners, beside each wall, or the middle."""

    NW = 0
    N = 1
    NE = 2
    W = 3
    MIDDLE = 4
    E = 5
    SW = 6
    S = 7
    SE = 8


ZONES_PER_ROOM = 9
CORRIDOR_CLASSES = ("door-room1", "door-room2", "door-room3", "hall")
"""The corridor's four location classes: beside each room's door, or between doors."""
N_ROOMS = 3
N_CLASSES = N_ROOMS * ZONES_PER_ROOM + len(CORRIDOR_CLASSES)
"""31 location classes: 9 per room, 4 in the corridor."""
N_LOCATIONS = N_CLASSES * 4
"""124: location class x heading, the paper's robot locations."""
N_CANS = 2
AT_CAN, CARRIED, GONE = 0, 1, 2
"""A can's trash as one robot sees it: at the can, on this robot, elsewhere."""
N_VIEWS = N_LOCATIONS * 3 * 3
"""1,116: the single-agent state count of the paper."""
HALL = N_ROOMS * ZONES_PER_ROOM + 3

# Global trash status: a robot index while carried, else one of these.
TRASH_AT_CAN = -1
TRASH_IN_DUMP = -2


@dataclass(frozen=True)
class Room:
    """A rectangular room of cells ``x0..x1`` by ``y0..y1`` with one door.

    Attributes:
        name: ``room1`` .. ``room3``.
        x0, y0, x1, y1: the room's cells (inclusive), y growing southwards.
        door: the room's cell beside its doorway (on the wall ``door_side``).
        door_side: the wall the door is in.
    """

    name: str
    x0: int
    y0: int
    x1: int
    y1: int
    door: tuple[int, int]
    door_side: Heading

    def contains(self, x: int, y: int) -> bool:
        """Whether cell (x, y) is in the room."""
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1

    def at_wall(self, x: int, y: int, side: Heading) -> bool:
        """Whether cell (x, y) is beside the room's wall ``side``."""
        return {
            Heading.N: y == self.y0,
            Heading.S: y == self.y1,
            Heading.W: x == self.x0,
            Heading.E: x == self.x1,
        }[side]

    def zone(self, x: int, y: int) -> Zone:
        """The location class of cell (x, y)."""
        row = 0 if y == self.y0 else 2 if y == self.y1 else 1
        col = 0 if x == self.x0 else 2 if x == self.x1 else 1
        return Zone(row * 3 + col)


@dataclass(frozen=True)
class TrashLayout:
    """Where everything is (cells (x, y), y growing southwards).

    Attributes:
        rooms: Room 1, Room 2, Room 3.
        corridor_x: the corridor's column.
        corridor_y: its first and last row.
        cans: the cells of T1 and T2.
        dump: the Dump's cell.
    """

    rooms: tuple[Room, Room, Room]
    corridor_x: int
    corridor_y: tuple[int, int]
    cans: tuple[tuple[int, int], tuple[int, int]]
    dump: tuple[int, int]

    def door_cells(self) -> tuple[tuple[int, int], ...]:
        """Per room, the corridor cell beside its doorway."""
        return tuple((self.corridor_x, room.door[1]) for room in self.rooms)

    def cells(self) -> list[tuple[int, int]]:
        """Every cell a robot can be in: the rooms' and the corridor's."""
        found = [
            (x, y)
            for room in self.rooms
            for y in range(room.y0, room.y1 + 1)
            for x in range(room.x0, room.x1 + 1)
        ]
        low, high = self.corridor_y
        return found + [(self.corridor_x, y) for y in range(low, high + 1)]


FIGURE_1 = TrashLayout(
    rooms=(
        Room("room1", 0, 6, 4, 10, door=(4, 8), door_side=Heading.E),
        Room("room2", 0, 0, 4, 4, door=(4, 2), door_side=Heading.E),
        Room("room3", 8, 0, 12, 10, door=(8, 5), door_side=Heading.W),
    ),
    corridor_x=6,
    corridor_y=(2, 8),
    cans=((0, 6), (0, 0)),
    dump=(12, 10),
)
"""The paper's Figure 1 on a grid: Rooms 2 and 1 on the left (5 x 5 cells each, one above
the other), the corridor (one column, between the three doors), Room 3 on the right (5 x 11);
T2 in Room 2's north-west corner, T1 in Room 1's, the Dump in Room 3's south-east corner."""


@dataclass(frozen=True)
class Pose:
    """A robot's cell and heading."""

    x: int
    y: int
    heading: Heading


PAPER_STARTS = (Pose(6, 3, Heading.E), Pose(6, 7, Heading.E))
"""A1 and A2 in the corridor, A1 the nearer to Room 2 and A2 to Room 1, as Figure 1 draws
them, both facing Room 3's wall."""
SINGLE_START = Pose(2, 8, Heading.N)
"""The single robot of Section 4.1 starts in the middle of Room 1 (here facing north)."""


@dataclass(frozen=True)
class Durations:
    """How many steps a behaviour lasts: the sum of its parts, at least one step.

    Attributes:
        cell: per cell moved.
        turn: for a change of heading (any angle), or a behaviour that cannot act.
        door: for passing a doorway (exit or enter).
        pick: the pick behaviour.
        put: the put behaviour.
    """

    cell: int = 1
    turn: int = 1
    door: int = 2
    pick: int = 1
    put: int = 1

    def __post_init__(self) -> None:
        for name in ("cell", "turn", "door", "pick", "put"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"durations.{name} must be a whole number >= 1 (got {value!r})")


@dataclass(frozen=True)
class Outcome:
    """Where a navigation behaviour leaves a robot, and how long it takes."""

    x: int
    y: int
    heading: Heading
    duration: int
    acted: bool
    via: tuple[int, int] | None = None
    """A cell passed on the way where the path turns (the doorway's room cell on an exit)."""


class TrashWorld:
    """The trash-collection world: robots on the grid, the cans' trash, the clock.

    Args:
        layout: the rooms, corridor, cans and Dump.
        starts: where each robot starts (one pose per robot).
        durations: how long behaviours last.
        capacity: how many cans' trash a robot can carry at once (1 or 2).
    """

    def __init__(
        self,
        layout: TrashLayout = FIGURE_1,
        *,
        starts: Sequence[Pose] = PAPER_STARTS,
        durations: Durations = Durations(),
        capacity: int = 1,
    ) -> None:
        if capacity not in (1, 2):
            raise ValueError(f"capacity must be 1 or 2 (got {capacity!r})")
        self.capacity = capacity
        self.layout = layout
        self.durations = durations
        self.starts = tuple(starts)
        if not self.starts:
            raise ValueError("the world needs at least one robot")
        self._cells = layout.cells()
        self._cell_index = {cell: i for i, cell in enumerate(self._cells)}
        for pose in self.starts:
            if (pose.x, pose.y) not in self._cell_index:
                raise ValueError(f"start ({pose.x}, {pose.y}) is not a cell of the layout")
        self._class = [self._location_class(x, y) for x, y in self._cells]
        # Navigation outcomes are the same whatever the trash does: tabulate them once,
        # per (cell, heading, action).
        self._moves: dict[tuple[int, int, int], Outcome] = {}
        for x, y in self._cells:
            for heading in Heading:
                for action in MOVES:
                    self._moves[(self._cell_index[(x, y)], heading, action)] = self._navigate(
                        x, y, heading, action
                    )
        self.n_robots = len(self.starts)
        self.reset()

    # --------------------------------------------------------------- geometry

    def _room_of(self, x: int, y: int) -> int:
        for k, room in enumerate(self.layout.rooms):
            if room.contains(x, y):
                return k
        return -1

    def _location_class(self, x: int, y: int) -> int:
        room = self._room_of(x, y)
        if room >= 0:
            return room * ZONES_PER_ROOM + self.layout.rooms[room].zone(x, y)
        doors = self.layout.door_cells()
        if (x, y) in doors:
            return N_ROOMS * ZONES_PER_ROOM + doors.index((x, y))
        return HALL

    def location(self, x: int, y: int, heading: Heading) -> int:
        """The robot location (class x heading, 0..123) of a pose."""
        return self._class[self._cell_index[(x, y)]] * 4 + heading

    def _navigate(self, x: int, y: int, heading: Heading, action: Action) -> Outcome:
        """Where behaviour ``action`` takes a robot at (x, y) facing ``heading``."""
        d = self.durations
        stay = Outcome(x, y, heading, d.turn, False)
        room_index = self._room_of(x, y)
        if room_index >= 0:
            room = self.layout.rooms[room_index]
            facing_wall = room.at_wall(x, y, heading)
            if Action.FIND_WALL_N <= action <= Action.FIND_WALL_W:
                side = Heading(action - Action.FIND_WALL_N)
                if facing_wall and side == heading:
                    return stay  # already there, facing it
                cells = 0
                dx, dy = _STEP[side]
                while not room.at_wall(x + cells * dx, y + cells * dy, side):
                    cells += 1
                turn = d.turn if side != heading else 0
                duration = max(1, turn + cells * d.cell)
                return Outcome(x + cells * dx, y + cells * dy, side, duration, True)
            if action in (Action.ALIGN_LEFT, Action.ALIGN_RIGHT):
                if not facing_wall:
                    return stay
                turned = Heading((heading + (1 if action == Action.ALIGN_LEFT else 3)) % 4)
                return Outcome(x, y, turned, d.turn, True)
            if action == Action.FOLLOW_WALL:
                left, right = Heading((heading + 3) % 4), Heading((heading + 1) % 4)
                beside = room.at_wall(x, y, left) or room.at_wall(x, y, right)
                if facing_wall or not beside:
                    return stay
                dx, dy = _STEP[heading]
                cells = 0
                while not room.at_wall(x + cells * dx, y + cells * dy, heading):
                    cells += 1
                return Outcome(x + cells * dx, y + cells * dy, heading, cells * d.cell, True)
            if action == Action.EXIT_DOOR:
                if not room.at_wall(x, y, room.door_side):
                    return stay
                along = abs(room.door[0] - x) + abs(room.door[1] - y)
                corridor = self.layout.door_cells()[room_index]
                duration = along * d.cell + d.door
                return Outcome(
                    corridor[0], corridor[1], room.door_side, duration, True, via=room.door
                )
            return stay  # corridor behaviours do nothing in a room
        # In the corridor.
        doors = self.layout.door_cells()
        if action == Action.ENTER_DOOR:
            if (x, y) not in doors:
                return stay
            room = self.layout.rooms[doors.index((x, y))]
            inward = Heading((room.door_side + 2) % 4)
            return Outcome(room.door[0], room.door[1], inward, d.door, True)
        if action in (Action.CORRIDOR_NORTH, Action.CORRIDOR_SOUTH):
            target = Heading.N if action == Action.CORRIDOR_NORTH else Heading.S
            if heading == target:
                return stay
            return Outcome(x, y, target, d.turn, True)
        if action == Action.CORRIDOR_MOVE:
            if heading not in (Heading.N, Heading.S):
                return stay
            ahead = [dy for _, dy in doors if (dy - y) * (1 if heading == Heading.S else -1) > 0]
            if not ahead:
                return stay
            stop = min(ahead, key=lambda dy: abs(dy - y))
            return Outcome(x, stop, heading, abs(stop - y) * d.cell, True)
        return stay  # room behaviours do nothing in the corridor

    # --------------------------------------------------------------- episode state

    def reset(self) -> None:
        """Every robot at its start, both cans full, the clock at 0."""
        self.poses = list(self.starts)
        self.trash = [TRASH_AT_CAN] * N_CANS
        self._pending: list[tuple[Action, Outcome | None] | None] = [None] * self.n_robots
        self.last_via: tuple[int, int] | None = None

    @property
    def done(self) -> bool:
        """Both cans' trash is in the Dump."""
        return all(status == TRASH_IN_DUMP for status in self.trash)

    def trash_status(self, can: int) -> str:
        """``"at-can"``, ``"dump"`` or ``"robot<i>"`` (1-based) for can ``can`` (0 for T1)."""
        status = self.trash[can]
        if status == TRASH_AT_CAN:
            return "at-can"
        if status == TRASH_IN_DUMP:
            return "dump"
        return f"robot{status + 1}"

    def view(self, robot: int) -> int:
        """What ``robot`` sees: location x status of T1 x status of T2, an int below 1,116."""
        pose = self.poses[robot]
        loc = self._class[self._cell_index[(pose.x, pose.y)]] * 4 + pose.heading
        code = loc
        for status in self.trash:
            seen = AT_CAN if status == TRASH_AT_CAN else CARRIED if status == robot else GONE
            code = code * 3 + seen
        return code

    def at_can(self, can: int) -> bool:
        """Whether can ``can``'s trash (0 for T1) is still at the can."""
        return self.trash[can] == TRASH_AT_CAN

    def carrying(self, robot: int) -> bool:
        """Whether ``robot`` carries some can's trash."""
        return robot in self.trash

    def idle(self, robot: int) -> bool:
        """Nothing is left for ``robot``: no trash at a can, none on it."""
        return all(status != TRASH_AT_CAN and status != robot for status in self.trash)

    def legal(self, robot: int, action: int) -> bool:
        """Whether ``action`` would act (move, turn, pick or put) for ``robot`` now."""
        pose = self.poses[robot]
        cell = (pose.x, pose.y)
        if action == Action.PICK:
            return self._can_pick(robot, cell) >= 0
        if action == Action.PUT:
            return cell == self.layout.dump and robot in self.trash
        return self.outcome(pose.x, pose.y, pose.heading, action).acted

    def outcome(self, x: int, y: int, heading: Heading, action: int) -> Outcome:
        """Where navigation behaviour ``action`` takes a robot at (x, y) facing ``heading``."""
        return self._moves[(self._cell_index[(x, y)], heading, action)]

    def begin(self, robot: int, action: int) -> int:
        """Start ``action`` for ``robot``; return its duration in steps.

        Its effect lands when it ends (``end``): a pick or put succeeds if it can act then.
        """
        pose = self.poses[robot]
        if action == Action.PICK:
            self._pending[robot] = (Action.PICK, None)
            return self.durations.pick
        if action == Action.PUT:
            self._pending[robot] = (Action.PUT, None)
            return self.durations.put
        outcome = self._moves[(self._cell_index[(pose.x, pose.y)], pose.heading, action)]
        self._pending[robot] = (Action.FIND_WALL_N, outcome)  # a move: its outcome says all
        return outcome.duration

    def end(self, robot: int) -> bool:
        """Land ``robot``'s current behaviour; return whether it acted."""
        pending = self._pending[robot]
        assert pending is not None, "end() without begin()"
        self._pending[robot] = None
        act, outcome = pending
        self.last_via = outcome.via if outcome is not None else None
        if outcome is not None:
            self.poses[robot] = Pose(outcome.x, outcome.y, outcome.heading)
            return outcome.acted
        cell = (self.poses[robot].x, self.poses[robot].y)
        if act == Action.PICK:
            can = self._can_pick(robot, cell)
            if can >= 0:
                self.trash[can] = robot
            return can >= 0
        if cell == self.layout.dump and robot in self.trash:
            self.trash = [TRASH_IN_DUMP if status == robot else status for status in self.trash]
            return True
        return False

    def _can_pick(self, robot: int, cell: tuple[int, int]) -> int:
        """The can whose trash ``robot`` would pick at ``cell`` now, or -1."""
        if self.trash.count(robot) >= self.capacity:
            return -1
        for k in range(N_CANS):
            if self.layout.cans[k] == cell and self.trash[k] == TRASH_AT_CAN:
                return k
        return -1

    def interrupt(self, robot: int) -> None:
        """Drop ``robot``'s current behaviour unlanded (the episode ended under it)."""
        self._pending[robot] = None

    def check(self) -> None:
        """Raise ``AssertionError`` if a rule of the world is broken: every can's trash at
        its can, in the Dump or on one robot; no robot carrying more than its capacity;
        every robot on a cell of the layout."""
        for k, status in enumerate(self.trash):
            if status not in (TRASH_AT_CAN, TRASH_IN_DUMP) and not 0 <= status < self.n_robots:
                raise AssertionError(f"T{k + 1}'s trash has no place (status {status})")
        for robot, pose in enumerate(self.poses):
            if self.trash.count(robot) > self.capacity:
                raise AssertionError(f"robot {robot + 1} carries more than {self.capacity}")
            if (pose.x, pose.y) not in self._cell_index:
                raise AssertionError(f"robot {robot + 1} is off the layout at {pose}")

    def cells(self) -> list[tuple[int, int]]:
        """Every cell of the layout."""
        return list(self._cells)

    def location_class(self, x: int, y: int) -> int:
        """The location class (0..30) of cell (x, y)."""
        return self._class[self._cell_index[(x, y)]]


def legal_moves_by_location(world: TrashWorld) -> tuple[tuple[int, ...], ...]:
    """Per robot location (0..123), the navigation behaviours that act there.

    Whether a behaviour acts depends only on the location class and heading, never on the
    cell within the class (``tests/testbeds/test_trash.py`` checks every cell), so a learner
    that sees only the paper's percept can be offered exactly the behaviours that act.
    Locations no cell has (none in this layout) offer every behaviour.
    """
    found: dict[int, set[tuple[int, ...]]] = {}
    for x, y in world.cells():
        for heading in Heading:
            loc = world.location(x, y, heading)
            legal: tuple[int, ...] = tuple(
                int(a) for a in MOVES if world.outcome(x, y, heading, a).acted
            )
            found.setdefault(loc, set()).add(legal)
    table: list[tuple[int, ...]] = []
    for loc in range(N_LOCATIONS):
        options = found.get(loc)
        if options is None:
            table.append(tuple(int(a) for a in MOVES))
            continue
        if len(options) != 1:
            raise ValueError(f"location {loc}: the behaviours that act differ between cells")
        table.append(next(iter(options)))
    return tuple(table)


def floor_plan(layout: TrashLayout = FIGURE_1) -> dict[str, list[dict[str, object]]]:
    """The layout as plain data for a drawing (``reports.routes``): rooms and the corridor
    as rectangles of cells, the doorways between them, the cans and the Dump as marks."""
    low, high = layout.corridor_y
    rooms: list[dict[str, object]] = [
        {"x0": r.x0, "y0": r.y0, "x1": r.x1, "y1": r.y1, "label": r.name.replace("room", "Room ")}
        for r in layout.rooms
    ]
    rooms.append(
        {"x0": layout.corridor_x, "y0": low, "x1": layout.corridor_x, "y1": high, "label": ""}
    )
    doors: list[dict[str, object]] = [
        {
            "x0": min(room.door[0], cell[0]),
            "y0": cell[1],
            "x1": max(room.door[0], cell[0]),
            "y1": cell[1],
        }
        for room, cell in zip(layout.rooms, layout.door_cells(), strict=True)
    ]
    marks: list[dict[str, object]] = [
        {"x": x, "y": y, "label": f"T{k + 1}"} for k, (x, y) in enumerate(layout.cans)
    ]
    marks.append({"x": layout.dump[0], "y": layout.dump[1], "label": "Dump"})
    return {"rooms": rooms, "doors": doors, "marks": marks}


def served_labels(served: Sequence[int], robots: int) -> list[str]:
    """Per robot, which cans it put in the Dump: ``"A1: T2"``, ``"A1: T1, T2"``, ``"A2: none"``."""
    labels = []
    for robot in range(1, robots + 1):
        cans = [f"T{k + 1}" for k, who in enumerate(served) if who == robot]
        labels.append(f"A{robot}: {', '.join(cans) if cans else 'none'}")
    return labels
