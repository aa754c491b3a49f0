"""What an agent holds: its stack, trajectory, random stream and schedules, and the look-ups
of its graph that every path reads.

``AgentCore`` is the state of one agent executing a task graph (section 2.4 of the paper):
the stack of subtasks it runs, the states, times and joint contexts visited since each frame
started (Algorithm 1's Seq), its own random stream and the learning rate and exploration its
schedules give now, and how it draws a choice from Q values. The layers above it add the
rules: ``FrozenRules`` (``learners.maxq.frozen``), ``Values`` (``learners.maxq.values``),
``Communication`` and ``Planning``, and ``ReferenceAgent`` (``learners.maxq.agent``), which
executes the graph.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Sequence

import numpy as np

from learners.maxq.graph import State, Subtask, TaskGraph
from learners.maxq.settings import Settings
from learners.maxq.tables import Table, Tables
from learners.maxq.team import Team

LOWEST = -math.inf
"""Where a search for the best value starts."""



def check_epsilon_names(settings: Settings, graph: TaskGraph) -> None:
    """Refuse an exploration table per subtask that names a subtask the graph lacks (a
    misspelt name would otherwise fall silently to the ``"*"`` entry)."""
    if not isinstance(settings.epsilon, dict):
        return
    names = [task.name for task in graph.subtasks]
    for name in settings.epsilon:
        if name != "*" and name not in names:
            close = difflib.get_close_matches(name, names, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ValueError(
                f"epsilon: no subtask is named {name!r}; {hint}subtasks: {', '.join(names)}"
            )

class AgentCore:
    """The state of one agent executing a task graph, and the schedules and draws it reads.

    Args:
        graph: the task graph.
        tables: the agent's value tables (agents may share one object).
        settings: learning settings.
        rng: the agent's own random stream (exploration, ties).
        team: the team, for cooperative subtasks; None for a lone or selfish agent.
        index: the agent's index in its team.

    Attributes:
        stack: the frames, root first: [task id, child position (-1 before the frame's
            first choice), index in the trajectory where the frame started].
        states: the states at which each primitive of the trajectory started.
        times: the domain's clock at those states.
        contexts: per cooperative depth, the teammates' subtasks at those states.
        pending: the primitive now executing, or -1.
        primitive_steps: primitives chosen so far.
    """

    def __init__(
        self,
        graph: TaskGraph,
        tables: Tables,
        settings: Settings,
        rng: np.random.Generator,
        *,
        team: Team | None = None,
        index: int = 0,
    ) -> None:
        self.graph = graph
        self.tasks = graph.subtasks
        self.tables = tables
        self.settings = settings
        self.rng = rng
        self.team = team
        self.index = index
        if settings.planning and tables.model is None:
            tables.model = tables.new_model()
        check_epsilon_names(settings, graph)
        if team is not None:
            team.agents.append(self)
        elif graph.joint_values:
            raise ValueError("a graph with cooperative subtasks needs a Team")
        self.stack: list[list[int]] = [[graph.root, -1, 0]]
        # One trajectory for all frames, each frame remembering where it began.
        self.states: list[State] = []
        self.times: list[float] = []
        coop_depths = sorted({graph.depth[i] for i in graph.joint_values})
        self.contexts: dict[int, list[tuple[int, ...]]] = {d: [] for d in coop_depths}
        self.pending = -1
        self.primitive_steps = 0
        self._uniforms: list[float] = []
        self._epsilon_cache: dict[int, tuple[float, float, float]] = {}
        self._alpha = 0.0
        self._alpha_from = self._alpha_until = -math.inf
        # Per cooperative subtask, (team epoch at its joint depth, the teammates' subtasks).
        self._context_cache: dict[int, tuple[int, tuple[int, ...]]] = {}
        # The Q values ``_complete`` left for the choice that follows it: (task, state, qs).
        self._fresh_qs: tuple[int, State, dict[int, float]] | None = None
        self._replace_first = settings.first_update == "target"
        tasks = self.tasks
        self._is_primitive = [task.primitive for task in tasks]
        self._terminated = [task.terminated for task in tasks]
        self._actions = [task.action for task in tasks]
        self._child_primitive = [tuple(tasks[c].primitive for c in task.children) for task in tasks]
        self._child_key = [tuple(tasks[c].key for c in task.children) for task in tasks]
        # Updates to Root's completion values and to its primitive children's values leave
        # every subtask's value unchanged; all others move tables.version.
        parents: dict[int, set[int]] = {}
        for parent, task in enumerate(tasks):
            for child in task.children:
                parents.setdefault(child, set()).add(parent)
        self._root_level = [
            task_id == graph.root
            or (self._is_primitive[task_id] and parents.get(task_id, set()) <= {graph.root})
            for task_id in range(len(tasks))
        ]
        # Per subtask, what ``_complete`` reads; last, whether its successors may be
        # recorded for planning (not the root's, nor a cooperative subtask's).
        self._complete_info = [
            (
                task.pseudo_reward,
                tables.c[task_id],
                task.children,
                task.key,
                task.key_per_child,
                task.cooperative,
                task_id != graph.root and not task.cooperative,
            )
            for task_id, task in enumerate(tasks)
        ]
        # Per subtask, what ``_qs`` reads (the tables are refilled in place, never replaced).
        self._qs_info = [
            (
                task.children,
                len(task.children),
                tables.c[task_id],
                task.key,
                task.key_per_child,
                task.cooperative,
                task.options,
                task.available,
                self._child_primitive[task_id],
                self._child_key[task_id],
                tuple(tables.v[c] for c in task.children),
            )
            for task_id, task in enumerate(tasks)
        ]
        # Per subtask, the (subtask, completion table, id) of those it shares its
        # transitions with.
        self._shared: list[tuple[tuple[Subtask, Table, int], ...]] = [
            tuple((tasks[o], tables.c[o], o) for o in task.shares_with) for task in tasks
        ]
        self._context_sizes = (
            {t: team.context_size(t) for t in graph.joint_values} if team is not None else {}
        )
        self._codes_cache: dict[int, dict[tuple[int, ...], list[int]]] = {
            task_id: {} for task_id in graph.joint_values
        }
        self._joint_depths = {task_id: graph.joint_depth(task_id) for task_id in graph.joint_values}
        # Depths whose subtasks some cooperative subtask watches: choosing a primitive there
        # changes what the teammates see (Team.others).
        self._watched_depths = frozenset(self._joint_depths.values())
        # Frozen evaluation (``FrozenRules``): per subtask, a 0.0 per child, the completion
        # values read where none is stored while learning (one shared list per subtask,
        # never written); and what a frozen agent reads for untried and unseen entries,
        # built once (its tables never change).
        self._zeros = [[0.0] * len(task.children) for task in tasks]
        self._worst: dict[int, float] = {}
        self._unseen: dict[int, Sequence[float]] = {}
        self._backoff: dict[int, dict[int, float]] = {}
        # COM-Cooperative HRL (``Communication``, Settings.communicate): per cooperative
        # subtask, whether the choice now running there was made after communicating, and
        # the belief: what the teammates last told (-1 for a teammate never asked).
        self._com_tasks = (
            frozenset(graph.joint_values) if settings.communicate != "free" else frozenset()
        )
        others = (team.n_agents - 1) if team is not None else 0
        self._communicated = dict.fromkeys(self._com_tasks, False)
        self._belief: dict[int, tuple[int, ...]] = {t: (-1,) * others for t in self._com_tasks}
        self._com_decided = -1  # the subtask whose communication decision awaits its choice
        self.com_decisions = 0
        self.communications = 0
        self.messages = 0

    # --------------------------------------------------------------- schedules and draws

    def _uniform(self) -> float:
        if not self._uniforms:
            self._uniforms.extend(self.rng.random(1024).tolist())
        return self._uniforms.pop()

    def _epsilon(self, task_id: int, now: float) -> float:
        cached = self._epsilon_cache.get(task_id)
        if cached is not None and cached[1] <= now < cached[2]:
            return cached[0]
        spec = self.settings.epsilon
        if isinstance(spec, dict):
            schedule = spec.get(self.tasks[task_id].name) or spec["*"]
        else:
            schedule = spec
        value = schedule.value(now)
        self._epsilon_cache[task_id] = (value, now, schedule.next_change(now))
        return value

    def _alpha_now(self, now: float) -> float:
        if not self._alpha_from <= now < self._alpha_until:
            schedule = self.settings.alpha
            self._alpha = schedule.value(now)
            self._alpha_from, self._alpha_until = now, schedule.next_change(now)
        return self._alpha

    def _discount(self, now: float, k: int) -> float:
        """The discount of the one step from the trajectory's state ``k`` to ``now``."""
        settings = self.settings
        if settings.discount == "time":
            return settings.gamma ** (now - self.times[k])
        return settings.gamma

    def _pick(self, task_id: int, qs: dict[int, float], now: float) -> int:
        """The child position chosen from ``qs`` (not empty): epsilon-greedy or softmax."""
        if len(qs) == 1:
            return next(iter(qs))
        settings = self.settings
        if settings.exploring:
            known = self._epsilon_cache.get(task_id)
            if known is not None and known[1] <= now < known[2]:
                epsilon = known[0]  # ``_epsilon``'s cached value
            else:
                epsilon = self._epsilon(task_id, now)
        else:
            epsilon = settings.evaluation_epsilon
        if settings.exploration == "epsilon-greedy" or not settings.exploring:
            if epsilon > 0.0:
                uniforms = self._uniforms  # ``_uniform``, written out
                if not uniforms:
                    uniforms.extend(self.rng.random(1024).tolist())
                if uniforms.pop() < epsilon:
                    options = list(qs)
                    return options[int(self._uniform() * len(options))]
            # The greedy choice, ties broken at random (a draw only when there are ties).
            best = LOWEST
            best_pos = -1
            ties = 0
            for pos, q in qs.items():
                if q > best:
                    best, best_pos, ties = q, pos, 1
                elif q == best:
                    ties += 1
            if ties == 1:
                return best_pos
            tied = [pos for pos in qs if qs[pos] == best]
            return tied[int(self._uniform() * len(tied))]
        # Softmax with temperature epsilon.
        options = list(qs)
        top = max(qs.values())
        weights = [math.exp((qs[pos] - top) / max(epsilon, 1e-9)) for pos in options]
        pick = self._uniform() * sum(weights)
        for pos, weight in zip(options, weights, strict=True):
            pick -= weight
            if pick <= 0.0:
                return pos
        return options[-1]

    # --------------------------------------------------------------- teammates

    def _context(self, task_id: int) -> tuple[int, ...]:
        """What the others are doing at cooperative ``task_id``'s joint depth, cached until
        a teammate's stack changes at that depth."""
        team = self.team
        assert team is not None
        epoch = team.epoch[self._joint_depths[task_id]]
        cached = self._context_cache.get(task_id)
        if cached is not None and cached[0] == epoch:
            return cached[1]
        others = team.others(self.index, task_id)
        self._context_cache[task_id] = (epoch, others)
        return others

    def _codes(self, task_id: int, others: tuple[int, ...]) -> list[int]:
        """Per child position, the joint-context code for ``others`` (cached per context)."""
        by_context = self._codes_cache[task_id]
        known = by_context.get(others)
        if known is not None:
            return known
        team = self.team
        assert team is not None
        codes = [
            team.code(task_id, pos, others) for pos in range(len(self.tasks[task_id].children))
        ]
        # A joint key is a function of the position and the teammates' subtasks alone, so
        # the codes of a context never change; a team meets few contexts.
        by_context[others] = codes
        return codes

    def _bump_own(self, depth: int) -> None:
        """Tell the teammates that this agent's subtask at ``depth`` changed."""
        team = self.team
        assert team is not None
        team.epoch[depth] += 1
