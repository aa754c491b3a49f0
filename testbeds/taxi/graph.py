"""The multi-agent taxi's task graph on the MAXQ core: the paper's Figure 12, its states.

Root (cooperative in Cooperative and COM-Cooperative HRL) -> GetR, GetG, GetY, GetB, Wait,
Put; Get X -> Nav X, Pick X; Put -> Nav R, Nav G, Nav Y, Nav B, Putdown; Nav X -> North,
South, East, West. U_root = {GetR, GetG, GetY, GetB, Wait, Put}. The communication level of
COM-Cooperative HRL is the core's (``learners.maxq``, ``Settings.communicate``): before
choosing at Root a taxi decides whether to ask the others what they do in U_root.

State abstractions (each agent sees only its own taxi and the stations):

* Nav X: the taxi's cell (25).
* Get X: nothing (1): Nav X is offered only away from X, Pick X only at X.
* Put: the passenger's destination and the station the taxi is at, if any (4 x 5).
* Root: the taxi's cell, whether it is carrying, and which stations have a waiting passenger
  (25 x 2 x 16 = 800) with ``root_state = "waiting"`` (default); ``"paper"`` adds each
  waiting passenger's destination (25 x 2 x 5^4 = 31,250), the paper's station variables.
* Primitives: V(north..west, wait) has one value each; V(pick X) one per (at X, carrying,
  a passenger waiting at X), V(putdown) one per (station the taxi is at, its passenger's
  destination): what their rewards depend on.

The learners on this graph are ``testbeds.taxi.learners``; the simulator is
``testbeds.taxi.sim``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

from learners.maxq import Subtask, TaskGraph
from testbeds.taxi.sim import CELLS, PICK_FIRST, STATION_AT, STATIONS, Action

ROOT_STATES = ("waiting", "paper")
U_ROOT = ("GetR", "GetG", "GetY", "GetB", "Wait", "Put")
"""Root's children in order: the cooperation set's members."""

# The learners' state: one int per taxi, (cell * 5 + carry) * 625 + station code, where
# carry is 0 or 1 + destination and the station code is sum(status_k * 5**k).
_STATION_CODES = 625
_POWERS = (1, 5, 25, 125)


def encode(pos: int, carry: int, station: list[int]) -> int:
    """One taxi's state as the learners see it (the int the graph's keys read)."""
    code = station[0] + 5 * station[1] + 25 * station[2] + 125 * station[3]
    return (pos * 5 + carry) * _STATION_CODES + code


def _waiting_mask(code: int) -> int:
    return (
        (code % 5 > 0)
        | (((code // 5) % 5 > 0) << 1)
        | (((code // 25) % 5 > 0) << 2)
        | ((code // 125 > 0) << 3)
    )


_MASK = tuple(_waiting_mask(code) for code in range(_STATION_CODES))

STATES = CELLS * 5 * _STATION_CODES
"""The learners' states run from 0 to this (exclusive)."""


@functools.cache
def _tabulated(function: Callable[[int], Any]) -> tuple[Any, ...]:
    """``function`` of every state, as a tuple indexed by the state.

    Root's and Put's keys and Root's options are read several times per step (the
    update, the choice, every state of a finished child's trajectory): an index is
    cheaper than the arithmetic. Built once per function (78,125 states, ~15 ms).
    """
    return tuple(function(s) for s in range(STATES))


def _put_key(s: int) -> int:
    # The passenger's destination and the station the taxi is at, if any.
    return ((s // 625) % 5 - 1) * 5 + STATION_AT[s // 3125] + 1


def _waiting_root_key(s: int) -> int:
    # The taxi's cell, whether it is carrying, which stations have a waiting passenger.
    return (s // 3125 * 2 + ((s // 625) % 5 > 0)) * 16 + _MASK[s % 625]


def _paper_root_key(s: int) -> int:
    # The taxi's cell, whether it is carrying, every station's status.
    return (s // 3125 * 2 + ((s // 625) % 5 > 0)) * _STATION_CODES + s % 625


_ROOT_CHOICES = tuple(tuple([k for k in range(4) if mask >> k & 1] + [4]) for mask in range(16))
"""Root's choices per waiting mask when not carrying: a Get per waiting passenger, Wait."""


def _root_options(s: int) -> tuple[int, ...]:
    if (s // 625) % 5:
        return (5,)  # carrying: Put is the only choice
    return _ROOT_CHOICES[_MASK[s % 625]]


def taxi_graph(*, cooperative: bool, root_state: str = "waiting") -> TaskGraph:
    """The Figure 12 task graph (without the communication level, which is the core's)."""
    if root_state not in ROOT_STATES:
        raise ValueError(f"root_state must be one of {', '.join(ROOT_STATES)} (got {root_state!r})")
    tasks: list[Subtask] = [Subtask(name="Root")]  # completed below
    moves = []
    for name, code in (
        ("north", Action.NORTH),
        ("south", Action.SOUTH),
        ("east", Action.EAST),
        ("west", Action.WEST),
    ):
        moves.append(len(tasks))
        tasks.append(Subtask(name=name, action=int(code)))
    wait = len(tasks)
    tasks.append(Subtask(name="Wait", action=int(Action.WAIT)))

    def putdown_key(s: int, pos: int) -> int:
        # The station the taxi is at (or none) and its passenger's destination (or none):
        # all a put-down's outcome depends on.
        return (STATION_AT[s // 3125] + 1) * 5 + (s // 625) % 5

    putdown = len(tasks)
    tasks.append(Subtask(name="putdown", action=int(Action.PUTDOWN), key=putdown_key, key_size=25))
    picks = []
    for k, station in enumerate("RGYB"):
        target, power = STATIONS[k], _POWERS[k]

        def pick_key(s: int, pos: int, target: int = target, power: int = power) -> int:
            # At the station, carrying, a passenger waiting there: a pick-up's outcome.
            at = s // 3125 == target
            return (at * 2 + ((s // 625) % 5 > 0)) * 2 + ((s % 625) // power % 5 > 0)

        picks.append(len(tasks))
        tasks.append(
            Subtask(name=f"pick{station}", action=PICK_FIRST + k, key=pick_key, key_size=8)
        )

    def cell_key(s: int, pos: int) -> int:
        return s // 3125

    all_moves = (0, 1, 2, 3)

    def every_move(s: int) -> tuple[int, ...]:
        return all_moves

    navs = [len(tasks) + k for k in range(4)]
    for k, station in enumerate("RGYB"):
        target = STATIONS[k]

        def arrived(s: int, target: int = target) -> bool:
            return s // 3125 == target

        tasks.append(
            Subtask(
                name=f"Nav{station}",
                children=tuple(moves),
                key=cell_key,
                key_size=CELLS,
                terminated=arrived,
                terminated_by_key=True,  # the cell is the key
                options=every_move,
                shares_with=tuple(n for n in navs if n != navs[k]),
            )
        )
    gets = []
    for k, station in enumerate("RGYB"):
        target = STATIONS[k]
        power = _POWERS[k]

        def get_over(s: int, power: int = power) -> bool:
            # Picked up (carrying), or the passenger is gone (another taxi took it).
            return (s // 625) % 5 > 0 or (s % 625) // power % 5 == 0

        def get_options(s: int, target: int = target) -> tuple[int, ...]:
            return (1,) if s // 3125 == target else (0,)

        gets.append(len(tasks))
        tasks.append(
            Subtask(
                name=f"Get{station}",
                children=(navs[k], picks[k]),
                terminated=get_over,
                options=get_options,
            )
        )

    put_keys = _tabulated(_put_key)

    def put_key(s: int, pos: int) -> int:
        return put_keys[s]

    def put_over(s: int) -> bool:
        return (s // 625) % 5 == 0

    put_choices = []
    for cell in range(CELLS):
        here = STATION_AT[cell]
        put_choices.append(tuple([k for k in range(4) if k != here] + ([4] if here >= 0 else [])))

    def put_options(s: int) -> tuple[int, ...]:
        return put_choices[s // 3125]

    put = len(tasks)
    tasks.append(
        Subtask(
            name="Put",
            children=(*navs, putdown),
            key=put_key,
            key_size=20,
            terminated=put_over,
            options=put_options,
        )
    )

    if root_state == "waiting":
        root_keys = _tabulated(_waiting_root_key)
        root_size = CELLS * 2 * 16
    else:
        root_keys = _tabulated(_paper_root_key)
        root_size = CELLS * 2 * _STATION_CODES

    def root_key(s: int, pos: int) -> int:
        return root_keys[s]

    root_choices = _tabulated(_root_options)

    def root_options(s: int) -> tuple[int, ...]:
        return root_choices[s]

    tasks[0] = Subtask(
        name="Root",
        children=(*gets, wait, put),
        key=root_key,
        key_size=root_size,
        options=root_options,
        cooperative=cooperative,
    )
    return TaskGraph(tasks, root=0)


def value_count(graph: TaskGraph, n_agents: int, *, communication: bool) -> int:
    """How many V and C values one agent can hold: the paper's per-agent table size.

    Every composite subtask holds key_size x children completion values (times the joint
    contexts if cooperative; a COM-cooperative subtask holds its selfish table as well),
    every primitive key_size values.
    """
    total = 0
    for task in graph.subtasks:
        if task.primitive:
            total += task.key_size
            continue
        size = task.key_size * len(task.children)
        if task.cooperative:
            contexts = (len(graph.joint_values[graph.index(task.name)]) + 1) ** (n_agents - 1)
            size *= contexts
            if communication:
                size += task.key_size * len(task.children)
        total += size
    return total


def counts(scenario: Any) -> dict[str, int]:
    """The values one taxi can hold (:func:`value_count`, the learners' own abstractions),
    with the default Root state and with ``root_state = "paper"``, and the flat state space
    of the simulator's variables (``docs/testbeds.md``): the counts ``fms-bench reproduce``
    sets beside the paper's."""
    n = scenario.taxis
    found = {}
    for root_state, suffix in (("waiting", ""), ("paper", ", root_state paper")):
        selfish = taxi_graph(cooperative=False, root_state=root_state)
        coop = taxi_graph(cooperative=True, root_state=root_state)
        found[f"selfish HRL values per agent{suffix}"] = value_count(
            selfish, n, communication=False
        )
        found[f"Cooperative HRL values per agent{suffix}"] = value_count(
            coop, n, communication=False
        )
        found[f"COM-Cooperative HRL values per agent{suffix}"] = value_count(
            coop, n, communication=True
        )
    # A taxi: its cell and empty or carrying to one of the stations; a station: empty or
    # holding a passenger for one of the stations.
    destinations = len(STATIONS) + 1
    found["flat state space"] = (CELLS * destinations) ** n * destinations ** len(STATIONS)
    return found
