"""The multi-agent taxi's learners: hierarchical (the paper's four) and flat Q, one per taxi.

``TaxiHRL`` runs the Figure 12 task graph of ``testbeds.taxi.graph`` on the MAXQ core in
modes ``single``, ``selfish``, ``coop`` (Cooperative HRL) and ``com-coop`` (COM-Cooperative
HRL: the core's communication level at Root, ``learners.maxq``, ``Settings.communication``);
``TaxiFlatQ`` learns flat Q over a taxi's whole state. Both are controllers of the simulator
``testbeds.taxi.sim``: its ``bind``/``act``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from learners.flatq import FlatQ
from learners.maxq import (
    COMMUNICATION,
    HierarchicalAgent,
    Settings,
    Tables,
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
from testbeds.taxi.graph import STATES, encode, taxi_graph, value_count
from testbeds.taxi.sim import N_ACTIONS, TaxiSim

MODES = ("single", "selfish", "coop", "com-coop")

PAPER_EPSILON = {"kind": "divide-by-self", "start": 0.1, "every": 5000.0}
"""The paper's taxi exploration: 0.1, divided by (1 + epsilon) every 5,000 steps."""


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
            "values_per_agent": STATES * N_ACTIONS,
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


__all__ = ["MODES", "TaxiFlatQ", "TaxiHRL"]
_ = Constant, DivideBySelf  # schedules the settings may name
