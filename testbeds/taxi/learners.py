"""The multi-agent taxi's learners: hierarchical (the paper's four) and flat Q, one per taxi.

``TaxiHRL`` runs the Figure 12 task graph of ``testbeds.taxi.graph`` on the MAXQ core in
modes ``single``, ``selfish``, ``coop`` (Cooperative HRL) and ``com-coop`` (COM-Cooperative
HRL: the core's communication level at Root, ``learners.maxq``, ``Settings.communicate``);
``TaxiFlatQ`` learns flat Q over a taxi's whole state. Both are controllers of the simulator
``testbeds.taxi.sim``: its ``bind``/``act``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

import learners.config as config
from learners.config import signature_of
from learners.flatq import FlatQ
from learners.maxq import ReferenceAgent
from learners.policy import read_policy, write_policy
from learners.team import TeamLearner
from testbeds.taxi.config import MODES, PAPER_EPSILON, TaxiFlatQConfig, TaxiHRLConfig
from testbeds.taxi.graph import STATES, encode, taxi_graph, value_count
from testbeds.taxi.sim import N_ACTIONS, TaxiSim

__all__ = ["MODES", "PAPER_EPSILON", "TaxiFlatQ", "TaxiHRL"]


class TaxiHRL(TeamLearner):
    """Hierarchical learners on the multi-agent taxi, one per taxi, each with its own tables.

    Built from the keyword settings of ``testbeds.taxi.config.TaxiHRLConfig``.
    """

    testbed = "taxi"  # the testbed it runs on; the plant refuses it by this

    __signature__ = signature_of(TaxiHRLConfig)  # the settings a user may give
    table_settings = ("root_state", "gamma")  # what Root keys on; what the values sum

    def __init__(self, **settings: Any) -> None:
        options = TaxiHRLConfig(**settings)
        self.options = options
        self.mode = options.mode
        self.settings = options.learning_settings()
        self.config = options.recorded()
        self.graph = taxi_graph(
            cooperative=options.mode in ("coop", "com-coop"), root_state=options.root_state
        )
        self.sim: TaxiSim | None = None
        self.agents: list[ReferenceAgent] = []  # HierarchicalAgent; ReferenceAgent in tests

    def bind(self, sim: TaxiSim, rng: np.random.Generator) -> None:
        """One learning agent per taxi (one for ``single``), each with its own stream."""
        self.sim = sim
        learners = 1 if self.mode == "single" else sim.n
        self.make_agents(learners, rng)
        self._steps = [agent.step for agent in self.agents]
        if self._loaded is not None:
            self.apply_policy(self._loaded)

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

    @property
    def learner_name(self) -> str:
        """``taxi-hrl-<mode>``."""
        return f"taxi-hrl-{self.mode}"

    def stats(self) -> dict[str, Any]:
        """Table sizes and, for COM, communications and messages (``summary.json``)."""
        stats = self.team_stats()
        stats["values_per_agent"] = value_count(
            self.graph, len(self.agents), communication=self.settings.communicate != "free"
        )
        stats["primitive_steps"] = self.primitive_steps()
        stats.update(self.communication_stats())
        return stats


class TaxiFlatQ:
    """Flat Q-learning, one learner per taxi over its own whole state and the ten actions.

    The paper's flat baseline; each taxi sees its cell, its passenger's destination and every
    station's status (the learners' int state), not the other taxis.
    """

    testbed = "taxi"  # the testbed it runs on; the plant refuses it by this

    __signature__ = signature_of(TaxiFlatQConfig)  # the settings a user may give

    def __init__(self, **settings: Any) -> None:
        options = TaxiFlatQConfig(**settings)
        self.alpha, self.epsilon, self.gamma = config.flat_q_schedules(options)
        self.config = options.recorded()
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

