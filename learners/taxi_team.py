"""The multi-agent taxi's learners on the MAXQ core: the paper's Figure 12 task graph.

Root (cooperative in Cooperative and COM-Cooperative HRL) -> GetR, GetG, GetY, GetB, Wait,
Put; Get X -> Nav X, Pick X; Put -> Nav R, Nav G, Nav Y, Nav B, Putdown; Nav X -> North,
South, East, West. U_root = {GetR, GetG, GetY, GetB, Wait, Put}. The communication level of
COM-Cooperative HRL is the core's (``learners.maxq``, ``Settings.communication``): before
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

The simulator is ``testbeds/taxi.py``; the controller protocol is its ``bind``/``act``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from learners.flatq import FlatQ
from learners.maxq import (
    COMMUNICATION,
    HierarchicalAgent,
    Settings,
    Subtask,
    Tables,
    TaskGraph,
    Team,
    communication_stats,
)
from learners.policy import (
    load_team_tables,
    read_policy,
    save_team_tables,
    write_policy,
)
from learners.schedules import Constant, DivideBySelf, Schedule, make_schedule
from testbeds.taxi import CELLS, N_ACTIONS, PICK_FIRST, STATION_AT, STATIONS, Action, TaxiSim

MODES = ("single", "selfish", "coop", "com-coop")
ROOT_STATES = ("waiting", "paper")
U_ROOT = ("GetR", "GetG", "GetY", "GetB", "Wait", "Put")
"""Root's children in order: the cooperation set's members."""

PAPER_EPSILON = {"kind": "divide-by-self", "start": 0.1, "every": 5000.0}
"""The paper's taxi exploration: 0.1, divided by (1 + epsilon) every 5,000 steps."""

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

_STATES = CELLS * 5 * _STATION_CODES
"""The learners' states run from 0 to this (exclusive)."""


@functools.cache
def _tabulated(function: Callable[[int], Any]) -> tuple[Any, ...]:
    """``function`` of every state, as a tuple indexed by the state.

    Root's and Put's keys and Root's options are read several times per step (the
    update, the choice, every state of a finished child's trajectory): an index is
    cheaper than the arithmetic. Built once per function (78,125 states, ~15 ms).
    """
    return tuple(function(s) for s in range(_STATES))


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


def _schedule(name: str, spec: Any) -> Schedule:
    try:
        return make_schedule(spec)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}: {error}") from None


class TaxiHRL:
    """Hierarchical learners on the multi-agent taxi, one per taxi, each with its own tables.

    Args:
        mode: ``"single"`` (taxi 0 learns alone; the other taxis wait, parked),
            ``"selfish"`` (every taxi its own hierarchy, ignoring the others), ``"coop"``
            (Cooperative HRL: Root cooperative, what the others do in U_root known for free),
            ``"com-coop"`` (COM-Cooperative HRL: the communication level at Root).
        alpha: learning rate (the paper's 0.1), a number or a schedule table.
        epsilon: exploration (the paper's 0.1 divided by 1 + itself every 5,000 steps).
        gamma: discount per step (the paper's best, 0.99).
        comm_cost: COM only: the price of one communication, >= 0, charged as a negative
            reward (``learners.maxq.Settings.comm_cost``); the paper's ComCost 0, 1, 5, 10.
        communicate: COM only: ``"learned"`` (the paper), ``"always"`` or ``"never"``
            (``learners.maxq.Settings.communication``).
        root_state: ``"waiting"`` or ``"paper"`` (the module docstring).
        first_update: ``"target"`` or ``"blend"`` (``learners.maxq.Settings``).
        evaluation_epsilon: exploration left in evaluation.
    """

    testbed = "taxi"  # the testbed it runs on; the plant refuses it by this

    def __init__(
        self,
        *,
        mode: str = "coop",
        alpha: Any = 0.1,
        epsilon: Any = None,
        gamma: float = 0.99,
        comm_cost: float = 0.0,
        communicate: str = "learned",
        root_state: str = "waiting",
        first_update: str = "target",
        evaluation_epsilon: float = 0.01,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)} (got {mode!r})")
        if (
            isinstance(comm_cost, bool)
            or not isinstance(comm_cost, int | float)
            or not comm_cost >= 0
        ):
            raise ValueError(f"comm_cost must be a number >= 0 (got {comm_cost!r})")
        if mode != "com-coop" and (comm_cost != 0 or communicate != "learned"):
            raise ValueError(
                f"comm_cost and communicate are settings of com-coop-hrl, not {mode}-hrl"
            )
        if communicate not in COMMUNICATION[1:]:
            raise ValueError(
                f"communicate must be one of {', '.join(COMMUNICATION[1:])} (got {communicate!r})"
            )
        self.mode = mode
        self.settings = Settings(
            alpha=_schedule("alpha", alpha),
            epsilon=_schedule("epsilon", PAPER_EPSILON if epsilon is None else epsilon),
            gamma=float(gamma),
            first_update=first_update,
            evaluation_epsilon=float(evaluation_epsilon),
            communication=communicate if mode == "com-coop" else "free",
            comm_cost=float(comm_cost),
        )
        self.config = {
            "mode": mode,
            "alpha": alpha,
            "epsilon": PAPER_EPSILON if epsilon is None else epsilon,
            "gamma": gamma,
            "comm_cost": comm_cost,
            "communicate": communicate,
            "root_state": root_state,
            "first_update": first_update,
            "evaluation_epsilon": evaluation_epsilon,
        }
        self.graph = taxi_graph(cooperative=mode in ("coop", "com-coop"), root_state=root_state)
        self.sim: TaxiSim | None = None
        self.agents: list[HierarchicalAgent] = []
        self._loaded: dict[str, np.ndarray] | None = None
        self._policy_path: Path | None = None

    def bind(self, sim: TaxiSim, rng: np.random.Generator) -> None:
        """One learning agent per taxi (one for ``single``), each with its own stream."""
        self.sim = sim
        learners = 1 if self.mode == "single" else sim.n
        team = Team(self.graph, learners) if self.graph.joint_values else None
        streams = rng.spawn(learners)
        self.agents = [
            HierarchicalAgent(
                self.graph, Tables(self.graph), self.settings, streams[k], team=team, index=k
            )
            for k in range(learners)
        ]
        self._steps = [agent.step for agent in self.agents]
        if self._loaded is not None:
            self._apply_policy(self._loaded)

    def act(self, taxi: int, reward: float, now: int) -> int:
        """The taxi's next primitive, after learning from its last one."""
        steps = self._steps
        if taxi >= len(steps):
            return 4  # a parked taxi waits (Action.WAIT)
        sim = self.sim  # read each time: a caller may hand the agents another simulator
        assert sim is not None
        station = sim.station
        state = (sim.pos[taxi] * 5 + sim.carry[taxi]) * 625 + (
            station[0] + 5 * station[1] + 25 * station[2] + 125 * station[3]
        )
        return steps[taxi](state, reward, now)

    # --------------------------------------------------------------- runner hooks

    def set_evaluation(self, on: bool) -> None:
        """Evaluation: act (nearly) greedily, learn nothing."""
        self.settings.learning = not on
        self.settings.exploring = not on

    def stats(self) -> dict[str, Any]:
        """Table sizes and, for COM, communications and messages (``summary.json``)."""
        entries = [agent.tables.entries() for agent in self.agents]
        n = len(self.agents)
        stats: dict[str, Any] = {
            "learner": f"taxi-hrl-{self.mode}",
            "learning_agents": n,
            "values_per_agent": value_count(
                self.graph, n, communication=self.settings.communication != "free"
            ),
            "table_entries": sum(entries),
            "table_entries_per_agent": entries,
            "primitive_steps": sum(agent.primitive_steps for agent in self.agents),
        }
        stats.update(communication_stats(self.agents, self.settings))
        return stats

    def _signature(self) -> dict[str, Any]:
        return {
            "learner": f"taxi-hrl-{self.mode}",
            "tasks": [task.name for task in self.graph.subtasks],
            "agents": len(self.agents),
        }

    def save_policy(self, path: Path) -> None:
        """Write every agent's tables to ``path`` (numpy ``.npz``, no pickle)."""
        save_team_tables(path, self.agents, {**self._signature(), "config": self.config})

    def load_policy(self, path: Path) -> None:
        """Continue from the tables in ``path`` (applied when the run binds the simulator)."""
        self._loaded = read_policy(path)
        self._policy_path = path
        if self.sim is not None:
            self._apply_policy(self._loaded)

    def _apply_policy(self, arrays: dict[str, np.ndarray]) -> None:
        load_team_tables(arrays, self.agents, self._signature(), self._policy_path)


class TaxiFlatQ:
    """Flat Q-learning, one learner per taxi over its own whole state and the ten actions.

    The paper's flat baseline; each taxi sees its cell, its passenger's destination and every
    station's status (the learners' int state), not the other taxis.
    """

    testbed = "taxi"  # the testbed it runs on; the plant refuses it by this

    def __init__(self, *, alpha: Any = 0.1, epsilon: Any = None, gamma: float = 0.99) -> None:
        self.alpha = _schedule("alpha", alpha)
        self.epsilon = _schedule("epsilon", PAPER_EPSILON if epsilon is None else epsilon)
        self.gamma = float(gamma)
        self.config = {
            "alpha": alpha,
            "epsilon": PAPER_EPSILON if epsilon is None else epsilon,
            "gamma": gamma,
        }
        self.learners: list[FlatQ] = []
        self.sim: TaxiSim | None = None
        self._loaded: dict[str, np.ndarray] | None = None

    def bind(self, sim: TaxiSim, rng: np.random.Generator) -> None:
        """One flat learner per taxi."""
        self.sim = sim
        self.learners = [
            FlatQ(
                n_actions=N_ACTIONS,
                alpha=self.alpha,
                epsilon=self.epsilon,
                gamma=self.gamma,
                rng=stream,
            )
            for stream in rng.spawn(sim.n)
        ]
        if self._loaded is not None:
            for k, learner in enumerate(self.learners):
                learner.load_arrays(
                    {
                        key[len(f"agent{k}/") :]: value
                        for key, value in self._loaded.items()
                        if key.startswith(f"agent{k}/")
                    }
                )

    def act(self, taxi: int, reward: float, now: int) -> int:
        """The taxi's next action."""
        sim = self.sim
        assert sim is not None
        state = encode(sim.pos[taxi], sim.carry[taxi], sim.station)
        return self.learners[taxi].step(state, reward, float(now))

    def set_evaluation(self, on: bool) -> None:
        """Evaluation: act (nearly) greedily, learn nothing."""
        for learner in self.learners:
            learner.learning = learner.exploring = not on
        self._evaluation = on

    def stats(self) -> dict[str, Any]:
        """Table sizes."""
        return {
            "learner": "taxi-flat-q",
            "values_per_agent": CELLS * 5 * _STATION_CODES * N_ACTIONS,
            "table_entries": sum(learner.entries() for learner in self.learners),
        }

    def save_policy(self, path: Path) -> None:
        """Write every taxi's table to ``path``."""
        arrays: dict[str, np.ndarray] = {}
        for k, learner in enumerate(self.learners):
            arrays.update({f"agent{k}/{key}": value for key, value in learner.to_arrays().items()})
        write_policy(
            path,
            arrays,
            {"learner": "taxi-flat-q", "agents": len(self.learners), "config": self.config},
        )

    def load_policy(self, path: Path) -> None:
        """Continue from the tables in ``path``."""
        self._loaded = read_policy(path)


__all__ = ["MODES", "U_ROOT", "TaxiFlatQ", "TaxiHRL", "encode", "taxi_graph", "value_count"]
_ = Constant, DivideBySelf  # schedules the settings may name
