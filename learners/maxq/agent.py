"""The agent: hierarchical execution of a task graph with MAXQ-Q / Cooperative HRL updates.

``HierarchicalAgent`` executes the graph with a stack (section 2.4): after every primitive,
if any subtask on the stack has terminated, everything above it is aborted and control
returns to the subtask that invoked it. Values: ``V`` for primitives, ``C`` for composite
subtasks, updated by Algorithm 1: when a child ends after N steps in state s', the
completion value of every state visited during the child is updated, the k-th most recent
discounted by gamma^k (equation 9). Cooperative subtasks store joint completion values over
what the other agents are doing now (equation 11).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from learners.maxq.graph import State, Subtask, TaskGraph
from learners.maxq.settings import Settings
from learners.maxq.tables import Tables
from learners.maxq.team import Team

_LOWEST = -math.inf
"""Where a search for the best value starts."""


def _leaf_best(plain: tuple[Any, ...], state: State) -> float:
    """V(i, s) of a plain leaf (``HierarchicalAgent._plain_leaf``) that has not terminated
    in ``state``, while learning: the best of ``_qs``'s values, untried children and unseen
    entries reading 0 (0 where no child may be chosen, as max(..., default=0.0))."""
    n_children, child_values, options_of, key_of, table = plain[:5]
    base = key_of(state, 0) * n_children
    get = table.get
    best = _LOWEST
    for pos in options_of(state):
        q = child_values[pos].get(0, 0.0) + get(base + pos, 0.0)
        if q > best:
            best = q
    return 0.0 if best == _LOWEST else best


def _not(predicate: Callable[[State], bool]) -> Callable[[State], bool]:
    """The negation of ``predicate``."""

    def negated(state: State) -> bool:
        return not predicate(state)

    return negated


class HierarchicalAgent:
    """One agent executing a task graph with MAXQ-Q / Cooperative HRL updates.

    Call ``step(state, reward, now)`` at each of the agent's decision epochs: ``reward`` is
    what the agent's last primitive earned (ignored at the first call), ``now`` the domain's
    clock. It returns the next primitive's action code.

    The general path (``_complete``, ``_descend``, ``_choose``, ``_qs``, ``value``) is
    written out for the steps agents spend most of their time in, with the same updates,
    draws and choices: a primitive child of the root that ends (``_root_step``: an idle
    at Root, the taxi's Wait), navigation that goes on (``_plain_leaf_step``, with its
    all-goals updates), a navigation child's value read directly where a parent values its
    children (``_leaf_best``), and values kept until the tables or the teammates change
    (the Q values of a subtask with no cooperative subtask below, the values of the root's
    children, the teammates' joint context, which an agent's own repeated choice leaves
    as it was). ``_use_general_path`` turns all of it off;
    ``tests/learners/test_fast_paths.py`` checks that both paths learn the same tables.

    Args:
        graph: the task graph.
        tables: the agent's value tables (agents may share one object).
        settings: learning settings.
        rng: the agent's own random stream (exploration, ties).
        team: the team, for cooperative subtasks; None for a lone or selfish agent.
        index: the agent's index in its team.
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
        if settings.planning != "none" and tables.model is None:
            tables.model = [{} for _ in graph.subtasks]
        if team is not None:
            team.agents.append(self)
        elif graph.joint_values:
            raise ValueError("a graph with cooperative subtasks needs a Team")
        # The stack: [task id, child position, trajectory index where the frame started].
        self.stack: list[list[int]] = [[graph.root, -1, 0]]
        # States at which each primitive started, their times and joint contexts; one list
        # for all frames, each frame remembering where it began (Algorithm 1's Seq).
        self.states: list[State] = []
        self.times: list[float] = []
        self.contexts: dict[int, list[tuple[int, ...]]] = {d: [] for d in self._coop_depths()}
        self.pending = -1  # the primitive now executing, or -1
        self.primitive_steps = 0
        self._uniforms: list[float] = []
        self._epsilon_cache: dict[int, tuple[float, float, float]] = {}
        self._alpha = 0.0
        self._alpha_from = self._alpha_until = -math.inf
        self._context_cache: dict[int, tuple[int, tuple[int, ...]]] = {}
        self._fresh_qs: tuple[int, State, dict[int, float]] | None = None
        # Per subtask, what the hot loops read: children, which are primitive, their V keys.
        self._child_primitive = [
            tuple(self.tasks[c].primitive for c in task.children) for task in self.tasks
        ]
        self._child_key = [tuple(self.tasks[c].key for c in task.children) for task in self.tasks]
        # Primitives whose V has a single key (key_size 1) need no key call on the hot path.
        self._is_primitive = [task.primitive for task in self.tasks]
        self._terminated = [task.terminated for task in self.tasks]
        # Per subtask, the test a parent runs before starting it: true where it may not
        # start (None: always startable). Its termination itself where it has no
        # initiation predicate, not a wrapper around it: a call less per child valued.
        self._start_blocked: list[Callable[[State], bool] | None] = []
        for task in self.tasks:
            if task.primitive:
                self._start_blocked.append(None)
            elif task.initiable is not None:
                self._start_blocked.append(_not(task.initiable))
            else:
                self._start_blocked.append(task.terminated)
        # Updates to Root's completion values and to its primitive children's values leave
        # every subtask's value unchanged; all others move tables.version.
        parents: dict[int, set[int]] = {}
        for parent, task in enumerate(self.tasks):
            for child in task.children:
                parents.setdefault(child, set()).add(parent)
        self._root_level = [
            task_id == graph.root
            or (self._is_primitive[task_id] and parents.get(task_id, set()) <= {graph.root})
            for task_id in range(len(self.tasks))
        ]
        self._worst: dict[int, float] = {}
        # Per subtask, a 0.0 per child: the completion values read where none is stored
        # while learning (one shared list per subtask, never written).
        self._zeros = [[0.0] * len(task.children) for task in self.tasks]
        self._unseen: dict[int, Sequence[float]] = {}
        self._backoff: dict[int, dict[int, float]] = {}
        self._replace_first = settings.first_update == "target"
        # COM-Cooperative HRL (Settings.communication): per cooperative subtask, whether
        # the choice now running there was made after communicating, and the belief: what
        # the teammates last told (-1 for a teammate never asked).
        self._com_tasks = (
            frozenset(graph.joint_values) if settings.communication != "free" else frozenset()
        )
        others = (team.n_agents - 1) if team is not None else 0
        self._communicated = dict.fromkeys(self._com_tasks, False)
        self._belief: dict[int, tuple[int, ...]] = {t: (-1,) * others for t in self._com_tasks}
        self._com_decided = -1  # the subtask whose communication decision awaits its choice
        self.com_decisions = 0
        self.communications = 0
        self.messages = 0
        # A subtask's value may be cached by state alone unless it or a descendant is
        # cooperative (then it depends on what the teammates do now) or it is the root.
        self._cacheable = [
            task_id != graph.root and not self._cooperative_below(task_id)
            for task_id in range(len(self.tasks))
        ]
        # Subtasks whose composite children are all cacheable: ``_qs`` keeps those
        # children's values for the last state (per subtask: version, state, values).
        # (A cacheable subtask keeps its Q values whole, ``_task_qs``.)
        self._child_values_cacheable = [
            bool(task.children)
            and not self._cacheable[task_id]
            and all(
                self._cacheable[c] for c, prim in zip(task.children, flags, strict=True) if not prim
            )
            for task_id, (task, flags) in enumerate(
                zip(self.tasks, self._child_primitive, strict=True)
            )
        ]
        self._child_values: list[tuple[int, State, dict[int, float]] | None] = [None] * len(
            self.tasks
        )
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
            for task_id, task in enumerate(self.tasks)
        ]
        self._task_qs: list[tuple[int, State, dict[int, float]] | None] = [None] * len(self.tasks)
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
            for task_id, task in enumerate(self.tasks)
        ]
        self._context_lists = list(self.contexts.values())
        # Where only Root is cooperative, its contexts list, recorded on the hot path.
        root_only = set(self.contexts) == {0} and self.tasks[graph.root].cooperative
        self._root_contexts = self.contexts[0] if root_only else None
        self._root_joint_depth = graph.joint_depth(graph.root) if root_only else -1
        self._root = graph.root
        # The team's epochs (``Team.epoch``, one list for the team's life), for kept views.
        self._epochs: list[int] = team.epoch if team is not None else []
        self._context_sizes = (
            {t: team.context_size(t) for t in graph.joint_values} if team is not None else {}
        )
        self._codes_cache: dict[int, dict[tuple[int, ...], list[int]]] = {
            task_id: {} for task_id in graph.joint_values
        }
        self._value_cache: dict[tuple[int, State], float] = {}
        self._value_cache_version = -1
        self._constant_key = [task.primitive and task.key_size == 1 for task in self.tasks]
        self._child_constant_key = [
            tuple(self._constant_key[c] for c in task.children) for task in self.tasks
        ]
        self._actions = [task.action for task in self.tasks]
        self._children = [task.children for task in self.tasks]
        self._joint_depths = {task_id: graph.joint_depth(task_id) for task_id in graph.joint_values}
        # Depths whose subtasks some cooperative subtask watches: choosing a primitive there
        # changes what the teammates see (Team.others).
        self._watched_depths = frozenset(self._joint_depths.values())
        # Per stack depth, the cooperative subtasks whose joint context is read there.
        self._watching: list[tuple[int, ...]] = [
            tuple(t for t, d in self._joint_depths.items() if d == depth)
            for depth in range(max(graph.depth) + 2)
        ]
        self._leafy = [
            bool(task.children) and all(flags)
            for task, flags in zip(self.tasks, self._child_primitive, strict=True)
        ]
        # A primitive child of the root ends where nothing below the root can terminate:
        # ``step`` completes the root at once (a root of primitives only is a leaf, and
        # the COM level has its own path).
        self._plain_root = graph.root not in self._com_tasks and not self._leafy[graph.root]
        # Per subtask, the (termination, completion table) of the subtasks it shares its
        # transitions with.
        self._shared: list[tuple[tuple[Subtask, dict[int, float], int], ...]] = [
            tuple((self.tasks[o], tables.c[o], o) for o in task.shares_with) for task in self.tasks
        ]
        self._plain_leaf: list[tuple[Any, ...] | None] = []
        for task_id, task in enumerate(self.tasks):
            plain = (
                self._leafy[task_id]
                and not task.cooperative
                and not task.key_per_child
                and task.options is not None
                and all(self._child_constant_key[task_id])
            )
            self._plain_leaf.append(
                (
                    len(task.children),
                    [tables.v[c] for c in task.children],
                    task.options,
                    task.key,
                    tables.c[task_id],
                    [self.tasks[c].action for c in task.children],
                    task.children,
                    task_id,
                    tuple(
                        (
                            self.tasks[o].terminated,
                            self.tasks[o].pseudo_reward,
                            tables.c[o],
                            tables.c[o].get,
                            o,
                        )
                        for o in task.shares_with
                    ),
                )
                if plain
                else None
            )

    # --------------------------------------------------------------- helpers

    def _cooperative_below(self, task_id: int) -> bool:
        """Whether ``task_id`` or any subtask below it is cooperative."""
        task = self.tasks[task_id]
        return task.cooperative or any(self._cooperative_below(c) for c in task.children)

    def _coop_depths(self) -> list[int]:
        return sorted({self.graph.depth[i] for i in self.graph.joint_values})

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

    def _untried(self, primitive: int) -> float:
        """V of a primitive in a state where it was never tried.

        0 while learning: MAXQ-Q's optimism, which makes an agent try what it has not. An
        agent that no longer learns would never find out, so it assumes the worst outcome it
        has seen of that primitive (an illegal pickup's -10 rather than 0): otherwise a
        greedy policy could repeat an untried action for ever.
        """
        if self.settings.learning:
            return 0.0
        worst = self._worst.get(primitive)
        if worst is None:
            values = self.tables.v[primitive].values()
            worst = self._worst[primitive] = min(values) if values else 0.0
        return worst

    def _unseen_completion(self, task_id: int) -> Sequence[float]:
        """Per child position, C of a composite subtask's child in a state (and context)
        where it was never tried.

        0 while learning (optimism, as ``_untried``). A frozen agent never finds out what an
        untried choice is worth, and new seeds reach buffer configurations its training
        never saw, so it reads such an entry as ``Settings.frozen_unseen`` says: ``"mean"``
        (the default), the mean of the values its table holds for that child, a neutral
        prior; ``"worst"``, the worst value the table holds for the subtask, so that tried
        choices are preferred (but an AGV standing where training hardly went may then
        idle for ever); ``"zero"``, the learning-time optimism (an untried choice looks
        better than every tried one and is taken again and again).
        """
        n_tasks = len(self.tasks)
        if self.settings.learning:
            return self._zeros[task_id % n_tasks]
        n_children = len(self.tasks[task_id % n_tasks].children)
        known = self._unseen.get(task_id)
        if known is None:
            # Ids past the graph's stand for a COM subtask's own (Not-Communicate) table.
            table = (self.tables.c if task_id < n_tasks else self.tables.n)[task_id % n_tasks]
            rule = self.settings.frozen_unseen
            if rule == "zero" or not table:
                known = [0.0] * n_children
            elif rule == "worst":
                known = [min(table.values())] * n_children
            else:
                sums = [0.0] * n_children
                counts = [0] * n_children
                for key, value in table.items():
                    sums[key % n_children] += value
                    counts[key % n_children] += 1
                overall = sum(sums) / sum(counts)
                known = [sums[p] / counts[p] if counts[p] else overall for p in range(n_children)]
            self._unseen[task_id] = known
        return known

    def _joint_backoff(self, task_id: int, own: int, fallback: float) -> float:
        """A frozen agent's C at cooperative ``task_id`` for a joint entry it never updated.

        ``own`` is the entry's own-state key times the children plus the child's position,
        the key without the teammates' context. The value read is the mean over the
        contexts under which that state and child were updated: what the agent learned of
        the choice whatever its teammates did, a better guess than a table-wide prior
        (``fallback``, ``Settings.frozen_unseen``), which is read only for a state and
        child never updated under any context. Built once: a frozen agent's tables never
        change.
        """
        means = self._backoff.get(task_id)
        if means is None:
            n_children = len(self.tasks[task_id].children)
            size = self._context_sizes[task_id]
            sums: dict[int, float] = {}
            counts: dict[int, int] = {}
            for key, value in self.tables.c[task_id].items():
                rest, pos = divmod(key, n_children)
                marginal = rest // size * n_children + pos
                sums[marginal] = sums.get(marginal, 0.0) + value
                counts[marginal] = counts.get(marginal, 0) + 1
            means = self._backoff[task_id] = {k: sums[k] / counts[k] for k in sums}
        return means.get(own, fallback)

    def _startable(self, task_id: int, state: State) -> bool:
        if self._is_primitive[task_id]:
            return True
        task = self.tasks[task_id]
        if task.initiable is not None:
            return task.initiable(state)
        return task.terminated is None or not task.terminated(state)

    def _options(self, task_id: int, state: State) -> list[int]:
        """Positions of the children that may be chosen in ``state``."""
        task = self.tasks[task_id]
        available = task.available
        return [
            pos
            for pos, child in enumerate(task.children)
            if (available is None or available(state, pos)) and self._startable(child, state)
        ]

    # --------------------------------------------------------------- values

    def value(self, task_id: int, state: State, memo: dict[int, float] | None = None) -> float:
        """V(i, s): a primitive's stored value, or the best Q of a composite subtask.

        ``memo`` holds the values already computed for this same state and tables (subtasks
        shared by several parents, such as NavLoad under every DMi, are valued once).
        """
        task = self.tasks[task_id]
        if self._is_primitive[task_id]:
            return self.tables.v[task_id].get(task.key(state, 0), self._untried(task_id))
        if memo is not None:
            known = memo.get(task_id)
            if known is not None:
                return known
        plain = self._plain_leaf[task_id]
        if plain is not None and self.settings.learning:
            # A plain leaf (navigation): the best of ``_qs``'s values while learning,
            # untried children and unseen entries reading 0; as cheap as a cache look-up.
            if task.terminated is not None and task.terminated(state):
                best = 0.0
            else:
                best = _leaf_best(plain, state)
            if memo is not None:
                memo[task_id] = best
            return best
        if memo is None:
            memo = {}
        # While learning, ``_qs`` keeps a cacheable subtask's Q values for the last state;
        # a frozen agent's tables never change, so its values are kept for every state.
        cacheable = self._cacheable[task_id] and not self.settings.learning
        if cacheable:
            if self._value_cache_version != self.tables.version:
                self._value_cache.clear()
                self._value_cache_version = self.tables.version
            cached = self._value_cache.get((task_id, state))
            if cached is not None:
                memo[task_id] = cached
                return cached
        if task.terminated is not None and task.terminated(state):
            best = 0.0
        else:
            qs = self._qs(task_id, state, memo)
            best = max(qs.values()) if qs else 0.0
        memo[task_id] = best
        if cacheable:
            self._value_cache[(task_id, state)] = best
        return best

    def _qs(
        self,
        task_id: int,
        state: State,
        memo: dict[int, float] | None = None,
        *,
        joint: bool | None = None,
        others: tuple[int, ...] | None = None,
    ) -> dict[int, float]:
        """Q(i, s, a) = V(a, s) + C(i, s, a) of every child that may be chosen, by position.

        At a COM-cooperative subtask ``joint`` picks the joint (Communicate) or own
        (Not-Communicate) values, by default those of the choice now running; ``others``
        replaces the teammates' subtasks the joint values are read for.
        """
        learning = self.settings.learning
        plain = self._plain_leaf[task_id]
        if plain is not None and learning:
            # A plain leaf (navigation) while learning: untried children and unseen entries
            # read 0, every child's V has the one key 0.
            n_plain, child_values, options_of, key_of, plain_table = plain[:5]
            base = key_of(state, 0) * n_plain
            plain_get = plain_table.get
            return {
                pos: child_values[pos].get(0, 0.0) + plain_get(base + pos, 0.0)
                for pos in options_of(state)
            }
        reuse = learning and self._cacheable[task_id]
        if reuse:
            # A subtask with no cooperative subtask below it: its Q values depend on the
            # state and the tables alone; those of the last state are kept until the
            # tables change (a parent values it, then chooses in it). A caller that
            # updates the subtask's table (``_complete``) moves ``tables.version``.
            last = self._task_qs[task_id]
            if last is not None and last[0] == self.tables.version and last[1] == state:
                return last[2]
        (
            children,
            n_children,
            table,
            key,
            per_child,
            cooperative,
            options,
            available,
            primitive,
            child_key,
            v_tables,
        ) = self._qs_info[task_id]
        unseen_key = task_id
        if task_id in self._com_tasks:
            if joint is None:
                joint = self._communicated[task_id]
            if not joint:
                cooperative = False  # Not-Communicate: the agent's own, selfish values
                table = self.tables.n[task_id]
                unseen_key = task_id + len(self.tasks)
        if cooperative:
            size = self._context_sizes[task_id]
            if others is None:
                others = self._context(task_id)
            codes = self._codes_cache[task_id].get(others) or self._codes(task_id, others)
        own = 0 if per_child else key(state, 0)
        qs: dict[int, float] = {}
        unseen = self._zeros[task_id] if learning else self._unseen_completion(unseen_key)
        start_blocked = self._start_blocked
        plain_leaf = self._plain_leaf
        terminated_of = self._terminated
        if options is not None:
            positions: Sequence[int] = options(state)
        elif available is not None:
            positions = [pos for pos in range(n_children) if available(state, pos)]
        else:
            positions = range(n_children)
        # The values of composite children that depend on the state and the tables alone,
        # kept for the last state until the tables change (an agent idling at Root asks
        # for them again and again); primitives' values are read afresh, as an update at
        # the root level changes them without moving ``tables.version``.
        known: dict[int, float] | None = None
        fill: dict[int, float] | None = None
        if learning and self._child_values_cacheable[task_id]:
            version = self.tables.version
            cached = self._child_values[task_id]
            if cached is not None and cached[0] == version and cached[1] == state:
                known = cached[2]
            else:
                fill = {}
        get = table.get
        for pos in positions:
            if primitive[pos]:
                # While learning an untried primitive reads 0 (``_untried``).
                v = v_tables[pos].get(
                    child_key[pos](state, 0), 0.0 if learning else self._untried(children[pos])
                )
            elif known is not None:
                if pos not in known:
                    continue  # not startable in this state
                v = known[pos]
            else:
                child = children[pos]
                blocked = start_blocked[child]
                if blocked is not None and blocked(state):
                    continue
                leaf = plain_leaf[child] if learning else None
                if leaf is not None and blocked is terminated_of[child]:
                    # ``value`` of a plain leaf (navigation) that has not terminated (its
                    # start check is its termination), read directly.
                    v = _leaf_best(leaf, state)
                else:
                    if memo is None:
                        memo = {}
                    v = self.value(child, state, memo)
                if fill is not None:
                    fill[pos] = v
            k = key(state, pos) if per_child else own
            if cooperative:
                c = get((k * size + codes[pos]) * n_children + pos)
                if c is None:
                    c = (
                        unseen[pos]
                        if learning or not self.settings.frozen_joint_backoff
                        else self._joint_backoff(task_id, k * n_children + pos, unseen[pos])
                    )
                qs[pos] = v + c
            else:
                qs[pos] = v + get(k * n_children + pos, unseen[pos])
        if fill is not None:
            self._child_values[task_id] = (version, state, fill)
        if reuse:
            self._task_qs[task_id] = (self.tables.version, state, qs)
        return qs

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

    def q(self, task_id: int, state: State, pos: int) -> float:
        """Q(i, s, a) for the child at ``pos`` (it must be choosable in ``state``)."""
        return self._qs(task_id, state)[pos]

    # --------------------------------------------------------------- execution

    def step(self, state: State, reward: float, now: float) -> int:
        """Learn from the last primitive's outcome and return the next primitive's code."""
        stack = self.stack
        pending = self.pending
        looped = -1  # the child whose last run left the state unchanged (frozen agents)
        loop_discount = 0.0
        if pending >= 0:
            learning = self.settings.learning
            frames = len(stack)
            if learning:
                table = self.tables.v[pending]
                if self._constant_key[pending]:
                    key = 0
                else:
                    key = self.tasks[pending].key(self.states[-1], 0)
                old = table.get(key)
                if self._alpha_from <= now < self._alpha_until:
                    alpha = self._alpha
                else:
                    alpha = self._alpha_now(now)
                if old is None:
                    table[key] = reward if self._replace_first and alpha > 0.0 else alpha * reward
                else:
                    table[key] = old + alpha * (reward - old)
                if not self._root_level[pending]:
                    self.tables.version += 1
                if frames == 1 and self._plain_root:
                    return self._root_step(state, now, alpha)
            # The lowest subtask on the stack (nearest the root) that has terminated: it and
            # everything above it end now; the rest go on.
            ended = frames
            terminated_of = self._terminated
            for depth in range(1, frames):
                terminated = terminated_of[stack[depth][0]]
                if terminated is not None and terminated(state):
                    ended = depth
                    break
            top_task = stack[-1][0]
            goes_on = learning and ended == frames and self._leafy[top_task]
            if goes_on:
                plain = self._plain_leaf[top_task]
                if plain is not None:
                    # The hot path (navigation): the primitive's parent goes on and chooses
                    # another primitive. Equation 9 for one state (in the parent and in every
                    # subtask it shares its transitions with), then the choice, inline.
                    return self._plain_leaf_step(state, now, alpha, plain)
            if learning and self._shared[top_task]:
                self._share_transition(stack[-1], state, now)
            if goes_on:
                return self._leaf_step(state, now)
            if learning:
                top = len(stack) - 1
                # A frame above the one that terminated is aborted, not completed: unless its
                # own termination holds too, its completion values learn nothing from this
                # end (a target of its pseudo-reward would teach it that the goal was
                # reached: navigation cut short when its DMi ends would learn that the
                # station is nearer than it is).
                # The primitive was the child of the top frame.
                # (``_aborted`` holds only for a frame above the one that terminated.)
                if not (top > ended and self._aborted(top, ended, state)):
                    self._complete(top, len(self.states) - 1, state, now, top >= ended)
                for depth in range(top, ended - 1, -1):
                    if not (depth - 1 > ended and self._aborted(depth - 1, ended, state)):
                        self._complete(depth - 1, stack[depth][2], state, now, depth - 1 >= ended)
            elif (
                ended == len(stack)
                and self.settings.frozen_self_loops
                and self.states
                and state == self.states[-1]
            ):
                # Frozen, and the primitive changed nothing: see _choose.
                looped = stack[-1][1]
                if self.settings.discount == "time":
                    loop_discount = self.settings.gamma ** (now - self.times[-1])
                else:
                    loop_discount = self.settings.gamma
            if self.team is not None:
                epoch = self.team.epoch
                watching = self._watching
                for depth in range(ended, len(stack)):
                    if watching[depth]:
                        self._bump_own(depth)  # keeps this agent's view of its teammates
                    else:
                        epoch[depth] += 1
            del stack[ended:]
            if len(stack) == 1:
                # Root keeps nothing older than its current child: trim the trajectory.
                self.states.clear()
                self.times.clear()
                for values in self.contexts.values():
                    values.clear()
            self.pending = -1
        return self._descend(state, now, -1, looped, loop_discount)

    def _root_step(self, state: State, now: float, alpha: float) -> int:
        """``step`` after a primitive child of the root (an idle at Root): nothing below the
        root terminates or aborts, the root goes on.

        ``_complete`` at the root for the one state the primitive started in, then the
        root's choice (``_choose``), written out: the same update, draws and choice.
        ``alpha`` is the learning rate at ``now`` (``step`` has just read it).
        """
        frame = self.stack[0]
        root, pos = frame[0], frame[1]
        (
            children,
            n_children,
            table,
            key_of,
            per_child,
            cooperative,
            options_of,
            available,
            primitive,
            child_key,
            v_tables,
        ) = self._qs_info[root]
        states = self.states
        if cooperative:
            size = self._context_sizes[root]
            # What the teammates run now (``_context``, its kept view read here): the same
            # before and after this agent's own choice.
            view = self._context_cache.get(root)
            team = self.team
            assert team is not None
            if view is not None and view[0] == team.epoch[self._joint_depths[root]]:
                others = view[1]
            else:
                others = self._context(root)
            by_context = self._codes_cache[root]
            codes = by_context.get(others) or self._codes(root, others)
        else:
            size = 1
            others = ()
        cached = self._child_values[root]
        if (
            self._child_values_cacheable[root]
            and not per_child
            and cached is not None
            and cached[0] == self.tables.version
            and cached[1] == state
        ):
            # ``_qs`` with the composite children's values known (the usual case: an
            # agent that idles at Root sees the same state again and again).
            known = cached[2]
            if options_of is not None:
                positions: Sequence[int] = options_of(state)
            elif available is not None:
                positions = [p for p in range(n_children) if available(state, p)]
            else:
                positions = range(n_children)
            base = key_of(state, 0) * size
            get = table.get
            qs: dict[int, float] = {}
            for p in positions:
                if primitive[p]:
                    v = v_tables[p].get(child_key[p](state, 0), 0.0)  # untried: 0
                elif p in known:
                    v = known[p]
                else:
                    continue  # not startable in this state
                k = base + codes[p] if cooperative else base
                qs[p] = v + get(k * n_children + p, 0.0)  # unseen: 0
            own_key = ((base + codes[pos]) if cooperative else base) * n_children + pos
        else:
            qs = self._qs(root, state)
            own_key = key_of(state, pos if per_child else 0)
            if cooperative:
                own_key = own_key * size + codes[pos]
            own_key = own_key * n_children + pos
        target = max(qs.values()) if qs else 0.0
        settings = self.settings
        if settings.discount == "time":
            discount = settings.gamma ** (now - self.times[-1])
        else:
            discount = settings.gamma
        # Only the state the primitive started in is on the trajectory (the root keeps
        # nothing older than its current child).
        key = key_of(states[-1], pos if per_child else 0)
        if cooperative:
            visited = self.contexts[0][-1]
            if visited is others:  # runs of steps share one context object
                key = key * size + codes[pos]
            else:
                key = key * size + (by_context.get(visited) or self._codes(root, visited))[pos]
        key = key * n_children + pos
        old = table.get(key)
        if old is None:
            table[key] = (1.0 if self._replace_first and alpha > 0.0 else alpha) * discount * target
        else:
            table[key] = old + alpha * (discount * target - old)
        if key == own_key and len(qs) > 1 and pos in qs:
            # Refresh the one Q value that read the changed entry, before choosing (a lone
            # choice needs no values); the child's V is as ``value`` reads it while
            # learning (the update left it as it was).
            if primitive[pos]:
                v = v_tables[pos].get(child_key[pos](state, 0), 0.0)
            else:
                v = self.value(children[pos], state)
            qs[pos] = v + table[own_key]
        self._fresh_qs = None
        if not qs:
            name = self.tasks[root].name
            raise RuntimeError(f"subtask {name} has no child to choose in state {state!r}")
        choice = next(iter(qs)) if len(qs) == 1 else self._pick(root, qs, now)
        child = children[choice]
        root_contexts = self._root_contexts
        if root_contexts is None or not self._is_primitive[child]:
            states.clear()
            self.times.clear()
            for values in self._context_lists:
                values.clear()
            self.pending = -1
            return self._descend(state, now, choice)
        # ``_descend`` for a primitive child where only the root is cooperative. The
        # trajectory holds the one state the last child started in (the root keeps nothing
        # older than its current child): the new child's state, time and context replace
        # it in place.
        frame[1] = choice
        if choice != pos and 1 in self._watched_depths:
            # ``_bump_own(1)``: what teammates see at that depth, this agent's view kept.
            # The same child again changes nothing they see (``Team.others`` reads this
            # frame's choice), so their kept views of this agent stay true without one.
            epoch = self.team.epoch  # type: ignore[union-attr]
            before = epoch[1]
            epoch[1] = before + 1
            cache = self._context_cache
            for task_id in self._watching[1]:
                view = cache.get(task_id)
                if view is not None and view[0] == before:
                    cache[task_id] = (before + 1, view[1])
        states[0] = state
        self.times[0] = now
        root_contexts[0] = others
        self.pending = child
        self.primitive_steps += 1
        return self._actions[child]

    def _descend(
        self,
        state: State,
        now: float,
        pos: int = -1,
        looped: int = -1,
        loop_discount: float = 0.0,
    ) -> int:
        """Choose children from the top of the stack down to a primitive; its action code.

        ``pos``, if not -1, is the choice already made at the top of the stack; ``looped``
        and ``loop_discount`` go to the first ``_choose`` (a frozen agent's self-loop).
        """
        tasks = self.tasks
        stack = self.stack
        team = self.team
        is_primitive = self._is_primitive
        while True:
            frame = stack[-1]
            task_id = frame[0]
            if pos < 0:
                pos = self._choose(task_id, state, now, looped, loop_discount)
            looped = -1
            frame[1] = pos
            child = tasks[task_id].children[pos]
            if is_primitive[child]:
                if team is not None and len(stack) in self._watched_depths:
                    self._bump_own(len(stack))  # what teammates see at that depth
                self.states.append(state)
                self.times.append(now)
                if self.contexts:
                    self._record_contexts()
                self.pending = child
                self.primitive_steps += 1
                return self._actions[child]
            if team is not None:
                if self._watching[len(stack)]:
                    self._bump_own(len(stack))  # keeps this agent's view of its teammates
                else:
                    team.epoch[len(stack)] += 1
            stack.append([child, -1, len(self.states)])
            pos = -1

    def _use_general_path(self) -> None:
        """Turn every fast path and kept value off: the agent then learns and chooses
        through the general path alone (``_complete``, ``_choose``, ``_qs``, ``value``),
        which the tests compare the fast paths with."""
        n = len(self.tasks)
        self._plain_root = False
        self._plain_leaf = [None] * n
        self._leafy = [False] * n
        self._cacheable = [False] * n
        self._child_values_cacheable = [False] * n
        self._watching = [()] * len(self._watching)
        self._root_contexts = None

    def _bump_own(self, depth: int) -> None:
        """Tell the teammates that this agent's subtask at ``depth`` changed.

        An agent's view of its teammates (``Team.others``) never reads its own stack, so a
        context it cached before the bump stays true after it.
        """
        team = self.team
        assert team is not None
        epoch = team.epoch
        before = epoch[depth]
        epoch[depth] = before + 1
        cache = self._context_cache
        for task_id in self._watching[depth]:
            known = cache.get(task_id)
            if known is not None and known[0] == before:
                cache[task_id] = (before + 1, known[1])

    def finish(self, state: State, reward: float, now: float, terminal: bool) -> None:
        """End an episode: learn from the last primitive and, if ``state`` is terminal,
        end every subtask on the stack there (a cut-off episode updates nothing more).
        Then start afresh at the root."""
        if self.pending >= 0 and self.settings.learning:
            primitive = self.tasks[self.pending]
            table = self.tables.v[self.pending]
            key = primitive.key(self.states[-1], 0)
            old = table.get(key)
            alpha = self._alpha_now(now)
            if old is None:
                table[key] = reward if self._replace_first and alpha > 0.0 else alpha * reward
            else:
                table[key] = old + alpha * (reward - old)
            self.tables.version += 1
            if terminal:
                top = len(self.stack) - 1
                self._complete(top, len(self.states) - 1, state, now, True)
                for depth in range(top, 0, -1):
                    self._complete(depth - 1, self.stack[depth][2], state, now, True)
        if self.team is not None:
            # Every frame above the root goes, and the root's choice with them: teammates
            # see that at depth 1 even when the root alone is on the stack (a primitive
            # child of the root), and agents keep their view until an epoch moves.
            for depth in range(1, max(len(self.stack), 2)):
                self.team.epoch[depth] += 1
        del self.stack[1:]
        self.stack[0][1] = -1
        self.states.clear()
        self.times.clear()
        for values in self.contexts.values():
            values.clear()
        self.pending = -1
        self._fresh_qs = None

    def _share_transition(self, frame: list[int], state: State, now: float) -> None:
        """Equation 9 for the last primitive, in every subtask ``frame``'s shares with.

        For each such subtask g the target is g's pseudo-reward if ``state`` ends g,
        else gamma times g's best Q in ``state``; the entry updated is g's completion value
        of the state the primitive started in.
        """
        task_id, last = frame[0], frame[1]
        task = self.tasks[task_id]
        children = task.children
        n_children = len(children)
        v_tables = self.tables.v
        child_key = self._child_key[task_id]
        constant = self._child_constant_key[task_id]
        if task.options is not None:
            options: Sequence[int] = task.options(state)
        elif task.available is not None:
            available = task.available
            options = [pos for pos in range(n_children) if available(state, pos)]
        else:
            options = range(n_children)
        child_v = [
            v_tables[children[pos]].get(0 if constant[pos] else child_key[pos](state, 0), 0.0)
            for pos in range(n_children)
        ]
        base = task.key(state, 0) * n_children
        key = task.key(self.states[-1], 0) * n_children + last
        settings = self.settings
        if settings.discount == "time":
            discount = settings.gamma ** (now - self.times[-1])
        else:
            discount = settings.gamma
        fresh = self._alpha_from <= now < self._alpha_until
        alpha = self._alpha if fresh else self._alpha_now(now)
        replace = self._replace_first
        model = self.tables.model
        for other, table, other_id in self._shared[task_id]:
            if other.terminated is not None and other.terminated(state):
                pseudo = other.pseudo_reward
                target = pseudo(state) if pseudo is not None else 0.0
            else:
                get = table.get
                target = _LOWEST
                for pos in options:
                    q = child_v[pos] + get(base + pos, 0.0)
                    if q > target:
                        target = q
                if target == _LOWEST:
                    target = 0.0  # no option: as max(..., default=0.0)
            old = table.get(key)
            if old is None:
                table[key] = (1.0 if replace and alpha > 0.0 else alpha) * discount * target
            else:
                table[key] = old + alpha * (discount * target - old)
            if model is not None:
                model[other_id][key] = (state, discount)

    def _aborted(self, depth: int, ended: int, state: State) -> bool:
        """Whether the frame at ``depth`` ends only because the frame at ``ended`` (below
        it, nearer the root) terminated: it did not reach its own termination in ``state``."""
        if depth <= ended or not self.settings.abort_without_update:
            return False
        terminated = self._terminated[self.stack[depth][0]]
        return terminated is None or not terminated(state)

    def _plain_leaf_step(
        self, state: State, now: float, alpha: float, plain: tuple[Any, ...]
    ) -> int:
        """``_leaf_step`` for a non-cooperative leaf whose children's V have one key each
        (navigation): the same updates and choice, with nothing the case does not need, and
        the all-goals updates of ``_share_transition``. ``alpha`` is the learning rate at
        ``now`` (``step`` has just read it), ``plain`` the leaf's ``_plain_leaf`` entry."""
        frame = self.stack[-1]
        last = frame[1]
        n_children, child_values, options_of, key_of, table, actions, children, task_id, shared = (
            plain
        )
        options = options_of(state)
        base = key_of(state, 0) * n_children
        # Every child's V has the one key 0; no update below changes a V. (A loop, not a
        # comprehension: Python 3.11 runs a comprehension as a call of its own.)
        values = []
        for v in child_values:
            values.append(v.get(0, 0.0))
        states = self.states
        key = key_of(states[-1], 0) * n_children + last
        settings = self.settings
        if settings.discount == "time":
            discount = settings.gamma ** (now - self.times[-1])
        else:
            discount = settings.gamma
        replace = self._replace_first
        # ``_share_transition``, written out: equation 9 in every subtask this one shares
        # its transitions with, before its own.
        model = self.tables.model
        for terminated, pseudo, other, other_get, other_id in shared:
            if terminated is not None and terminated(state):
                target = pseudo(state) if pseudo is not None else 0.0
            elif options:
                target = _LOWEST
                for pos in options:
                    q = values[pos] + other_get(base + pos, 0.0)
                    if q > target:
                        target = q
            else:
                target = 0.0  # no option: as max(..., default=0.0)
            old = other_get(key)
            if old is None:
                other[key] = (1.0 if replace and alpha > 0.0 else alpha) * discount * target
            else:
                other[key] = old + alpha * (discount * target - old)
            if model is not None:
                model[other_id][key] = (state, discount)
        if not options:
            name = self.tasks[task_id].name
            raise RuntimeError(f"subtask {name} has no child to choose in state {state!r}")
        get = table.get
        best = _LOWEST
        best_pos = -1
        ties = 0
        for pos in options:
            q = values[pos] + get(base + pos, 0.0)
            if q > best:
                best, best_pos, ties = q, pos, 1
            elif q == best:
                ties += 1
        # Equation 9 for the one state visited during the primitive.
        old = get(key)
        if old is None:
            table[key] = discount * best if replace and alpha > 0.0 else alpha * discount * best
        else:
            table[key] = old + alpha * (discount * best - old)
        if model is not None:
            model[task_id][key] = (state, discount)
        self.tables.version += 1
        if key == base + last and last in options:
            # The update changed an entry s' reads: choose from fresh values.
            best, best_pos, ties = _LOWEST, -1, 0
            for pos in options:
                q = values[pos] + get(base + pos, 0.0)
                if q > best:
                    best, best_pos, ties = q, pos, 1
                elif q == best:
                    ties += 1
        if len(options) == 1:
            pos = options[0]
        elif settings.exploration == "epsilon-greedy":
            if settings.exploring:
                known = self._epsilon_cache.get(task_id)
                if known is not None and known[1] <= now < known[2]:
                    epsilon = known[0]
                else:
                    epsilon = self._epsilon(task_id, now)
            else:
                epsilon = settings.evaluation_epsilon
            uniforms = self._uniforms
            if len(uniforms) < 2:
                uniforms.extend(self.rng.random(1024).tolist())
            if epsilon > 0.0 and uniforms.pop() < epsilon:
                pos = options[int(uniforms.pop() * len(options))]
            elif ties == 1:
                pos = best_pos
            else:
                tied = [p for p in options if values[p] + get(base + p, 0.0) == best]
                pos = tied[int(uniforms.pop() * len(tied))]
        else:
            self.pending = -1
            pos = self._choose(task_id, state, now)
        if pos != last and len(self.stack) in self._watched_depths:
            self.team.epoch[len(self.stack)] += 1  # type: ignore[union-attr]
        frame[1] = pos
        states.append(state)
        self.times.append(now)
        if self.contexts:
            self._record_contexts()
        self.pending = children[pos]
        self.primitive_steps += 1
        return actions[pos]

    def _record_contexts(self) -> None:
        """Append, per cooperative depth, the joint context of the state just visited
        (``_context``, its kept view read here)."""
        root_contexts = self._root_contexts
        if root_contexts is not None:
            # Cooperative HRL's usual case: only the root is cooperative.
            view = self._context_cache.get(self._root)
            if view is not None and view[0] == self._epochs[self._root_joint_depth]:
                root_contexts.append(view[1])
            else:
                root_contexts.append(self._context(self._root))
            return
        stack = self.stack
        tasks = self.tasks
        team = self.team
        context_cache = self._context_cache
        epochs = team.epoch if team is not None else None
        for depth, values in self.contexts.items():
            owner = stack[depth][0] if depth < len(stack) else -1
            if owner < 0 or not tasks[owner].cooperative:
                values.append(())
                continue
            known = context_cache.get(owner)
            fresh = known is not None and epochs is not None
            if fresh and known[0] == epochs[self._joint_depths[owner]]:  # type: ignore[index]
                values.append(known[1])  # type: ignore[index]
                continue
            values.append(self._context(owner))

    def _leaf_step(self, state: State, now: float) -> int:
        """``step`` for a frame whose children are all primitives and that goes on.

        The same updates and choice as the general path (``_complete`` then ``_choose``),
        written out for the subtask where agents spend most of their steps.
        """
        frame = self.stack[-1]
        task_id, last = frame[0], frame[1]
        task = self.tasks[task_id]
        children = task.children
        n_children = len(children)
        child_key = self._child_key[task_id]
        constant = self._child_constant_key[task_id]
        v_tables = self.tables.v
        table = self.tables.c[task_id]
        team = self.team
        cooperative = task.cooperative
        key_of = task.key
        own = key_of(state, 0)
        if task.options is not None:
            options = task.options(state)
        elif task.available is not None:
            available = task.available
            options = [pos for pos in range(n_children) if available(state, pos)]
        else:
            options = range(n_children)
        if not options:
            raise RuntimeError(f"subtask {task.name} has no child to choose in state {state!r}")
        if cooperative:
            assert team is not None
            size = team.context_size(task_id)
            others = self._context(task_id)
            keys = [
                (own * size + team.code(task_id, p, others)) * n_children + p
                for p in range(n_children)
            ]
        else:
            base = own * n_children
            keys = None

        def q_of(pos: int) -> float:
            child = children[pos]
            v = v_tables[child].get(0 if constant[pos] else child_key[pos](state, 0), 0.0)
            return v + table.get(keys[pos] if keys is not None else base + pos, 0.0)

        best = -math.inf
        best_pos = -1
        ties = 0
        get = table.get
        for pos in options:
            v_key = 0 if constant[pos] else child_key[pos](state, 0)
            q = v_tables[children[pos]].get(v_key, 0.0) + get(
                keys[pos] if keys is not None else base + pos, 0.0
            )
            if q > best:
                best, best_pos, ties = q, pos, 1
            elif q == best:
                ties += 1
        # Equation 9 for the one state visited during the primitive.
        previous = self.states[-1]
        if cooperative:
            assert team is not None
            visited = self.contexts[len(self.stack) - 1][-1]
            key = (key_of(previous, 0) * size + team.code(task_id, last, visited)) * n_children
            key += last
            own_entry = keys[last]  # type: ignore[index]
        else:
            key = key_of(previous, 0) * n_children + last
            own_entry = base + last
        settings = self.settings
        if settings.discount == "time":
            discount = settings.gamma ** (now - self.times[-1])
        else:
            discount = settings.gamma
        old = table.get(key)
        fresh = self._alpha_from <= now < self._alpha_until
        alpha = self._alpha if fresh else self._alpha_now(now)
        if old is None:
            table[key] = (
                discount * best if self._replace_first and alpha > 0.0 else alpha * discount * best
            )
        else:
            table[key] = old + alpha * (discount * best - old)
        model = self.tables.model
        if model is not None and not task.cooperative:
            model[task_id][key] = (state, discount)
        self.tables.version += 1  # a leaf is never the root
        if key == own_entry and last in options:
            # The update changed an entry s' reads: choose from fresh values.
            best, best_pos, ties = -math.inf, -1, 0
            for pos in options:
                q = q_of(pos)
                if q > best:
                    best, best_pos, ties = q, pos, 1
                elif q == best:
                    ties += 1
        self.pending = -1
        # Choose the next primitive (epsilon-greedy or softmax, as in _choose).
        if len(options) == 1:
            pos = options[0]
        elif settings.exploration == "epsilon-greedy":
            epsilon = (
                self._epsilon(task_id, now) if settings.exploring else settings.evaluation_epsilon
            )
            uniforms = self._uniforms
            if len(uniforms) < 2:
                uniforms.extend(self.rng.random(1024).tolist())
            if epsilon > 0.0 and uniforms.pop() < epsilon:
                pos = options[int(uniforms.pop() * len(options))]
            elif ties == 1:
                pos = best_pos
            else:
                tied = [p for p in options if q_of(p) == best]
                pos = tied[int(uniforms.pop() * len(tied))]
        else:
            pos = self._choose(task_id, state, now)
        if pos != last and len(self.stack) in self._watched_depths:
            self.team.epoch[len(self.stack)] += 1  # type: ignore[union-attr]
        frame[1] = pos
        child = children[pos]
        self.states.append(state)
        self.times.append(now)
        if self.contexts:
            self._record_contexts()
        self.pending = child
        self.primitive_steps += 1
        return self._actions[child]

    def _choose(
        self,
        task_id: int,
        state: State,
        now: float,
        looped: int = -1,
        loop_discount: float = 0.0,
    ) -> int:
        """The child position to run next at ``task_id`` in ``state``.

        ``looped``: the child whose last run (a primitive, by a frozen agent) left the state
        exactly as it was, with that run's discount. Run again, it would leave it so again
        unless something else changes, so its Q is what it is under that model: its value
        once, then the best other choice; repeated for ever it is worth its value / (1 -
        discount), so another choice is taken whenever that is worth more. A frozen table
        can hold an optimistic value for such a choice (an idle learned in a run's first
        minutes, when every value read 0), and with nothing to correct it a greedy agent
        would repeat it for ever.
        """
        if task_id in self._com_tasks:
            if self._com_decided != task_id:
                self._communicate(task_id, state, now)  # the first choice, no update before
            self._com_decided = -1
        cached = self._fresh_qs
        if cached is not None and cached[0] == task_id and cached[1] is state:
            qs = cached[2]
        else:
            qs = self._qs(task_id, state)
        self._fresh_qs = None
        if not qs:
            name = self.tasks[task_id].name
            raise RuntimeError(f"subtask {name} has no child to choose in state {state!r}")
        if len(qs) == 1:
            return next(iter(qs))  # as ``_pick``: a lone choice
        if looped in qs and loop_discount < 1.0:
            best_other = max(q for pos, q in qs.items() if pos != looped)
            once = self.value(self.tasks[task_id].children[looped], state)
            if best_other > once / (1.0 - loop_discount):
                qs = dict(qs)
                qs[looped] = once + loop_discount * best_other
        return self._pick(task_id, qs, now)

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
            best = -math.inf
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

    def _complete(self, depth: int, start: int, state: State, now: float, ended: bool) -> None:
        """The child of the frame at ``depth`` has ended in ``state``: update equation 9/11.

        Every state visited during the child (trajectory from ``start``) gets
        C(i, s_k, a) <- (1 - alpha) C + alpha gamma^k [C(i, s', a*) + V(a*, s')], the k-th most
        recent discounted by gamma^k (or by gamma^elapsed in continuous time). If the frame
        itself has ended (terminated or aborted), its value after s' is its pseudo-reward.
        """
        frame = self.stack[depth]
        task_id, pos = frame[0], frame[1]
        if task_id in self._com_tasks:
            self._complete_com(depth, start, state, now, ended)
            return
        pseudo, table, children, key_of, per_child, cooperative, records = self._complete_info[
            task_id
        ]
        if ended:
            target = pseudo(state) if pseudo is not None else 0.0
            qs = None
        else:
            # The frame goes on: it will choose its next child from these same Q values.
            qs = self._qs(task_id, state)
            target = max(qs.values()) if qs else 0.0
        settings = self.settings
        fresh = self._alpha_from <= now < self._alpha_until
        alpha = self._alpha if fresh else self._alpha_now(now)
        gamma = settings.gamma
        n_children = len(children)
        contexts = self.contexts.get(depth) if cooperative else None
        size = self._context_sizes[task_id] if contexts is not None else 1
        states = self.states
        by_time = settings.discount == "time"
        discount = 1.0
        key_pos = pos if per_child else 0
        own_key = -1
        if qs is not None:
            own_key = key_of(state, key_pos)
            if contexts is not None:
                others = self._context(task_id)
                codes = self._codes_cache[task_id].get(others) or self._codes(task_id, others)
                own_key = own_key * size + codes[pos]
            own_key = own_key * n_children + pos
        replace = self._replace_first
        stale = False
        get = table.get
        model = self.tables.model
        # Planning (consolidate) leaves the root and cooperative subtasks alone: their
        # successors are not recorded.
        task_model = model[task_id] if model is not None and records else None
        if contexts is None and not by_time:
            # The common case, written out: step discounting, no joint context.
            for k in range(len(states) - 1, start - 1, -1):
                discount *= gamma
                key = key_of(states[k], key_pos) * n_children + pos
                old = get(key)
                if old is None:
                    table[key] = (1.0 if replace and alpha > 0.0 else alpha) * discount * target
                else:
                    table[key] = old + alpha * (discount * target - old)
                if task_model is not None:
                    task_model[key] = (state, discount)
                if key == own_key:
                    stale = True
        elif not by_time:
            # Step discounting with joint contexts (a cooperative subtask).
            assert contexts is not None
            codes_of = self._codes_cache[task_id]
            last_others: tuple[int, ...] | None = None
            last_code = 0
            for k in range(len(states) - 1, start - 1, -1):
                discount *= gamma
                others = contexts[k]
                if others is not last_others:  # runs of states share one context object
                    last_others = others
                    last_code = (codes_of.get(others) or self._codes(task_id, others))[pos]
                key = (key_of(states[k], key_pos) * size + last_code) * n_children + pos
                old = get(key)
                if old is None:
                    table[key] = (1.0 if replace and alpha > 0.0 else alpha) * discount * target
                else:
                    table[key] = old + alpha * (discount * target - old)
                if key == own_key:
                    stale = True  # an entry s' reads has changed
        else:
            times = self.times
            last_others = None
            last_code = 0
            for k in range(len(states) - 1, start - 1, -1):
                if by_time:
                    discount = gamma ** (now - times[k])
                else:
                    discount *= gamma
                key = key_of(states[k], key_pos)
                if contexts is not None:
                    others = contexts[k]
                    if others is not last_others:  # runs of states share one context object
                        last_others = others
                        last_code = self._codes(task_id, others)[pos]
                    key = key * size + last_code
                key = key * n_children + pos
                old = get(key)
                if old is None:
                    table[key] = (1.0 if replace and alpha > 0.0 else alpha) * discount * target
                else:
                    table[key] = old + alpha * (discount * target - old)
                if task_model is not None:
                    task_model[key] = (state, discount)
                if key == own_key:
                    stale = True  # an entry s' reads has changed
        if stale and qs is not None and pos in qs:
            # Refresh the one Q value that read the changed entry, before choosing.
            qs[pos] = self.value(children[pos], state) + table[own_key]
        if not self._root_level[task_id]:
            self.tables.version += 1
        self._fresh_qs = (task_id, state, qs) if qs is not None else None

    def consolidate(self, *, sweeps: int = 200, tolerance: float = 1e-6) -> int:
        """Plan on the recorded model (Dyna-Q) until the values below the root stop moving.

        Every completion entry of a non-cooperative subtask below the root whose last
        successor the agent recorded (``Tables.model``, with ``Settings.planning = "end"``)
        is set to its Bellman target under the present tables: the pseudo-reward if the
        successor ends the subtask, else the recorded discount times the successor's best
        Q. Sweeps go from the leaves up, until no entry moves by more than ``tolerance`` or
        ``sweeps`` sweeps have run. Call it while the agent learns (unseen values read as
        in learning).

        Why: online learning updates an entry only when it is visited, so entries of rarely
        visited states (the start of a run, a detour) keep targets from early in training,
        and a frozen greedy policy follows them into loops (docs/model.md section 9.7).
        Below the root the successors are nearly deterministic (a move's next location, the
        station a navigation ends at), so the last one seen is a sound model. The root's
        are not: what follows a child of the root is random (which request comes next,
        what the buffers hold after an idle), and planning on one sample of it made the
        frozen policies worse (measured), so the root is left as learned, as is every
        cooperative subtask (its successor depends on what the teammates do). Returns the
        number of sweeps run.
        """
        model = self.tables.model
        if model is None:
            raise RuntimeError("consolidate() needs a recorded model (Tables.model)")
        height: dict[int, int] = {}

        def height_of(task_id: int) -> int:
            if task_id not in height:
                children = self.tasks[task_id].children
                height[task_id] = 1 + max(map(height_of, children)) if children else 0
            return height[task_id]

        # Leaves first, so that a parent's targets read its children's new values.
        order = sorted((task_id for task_id, entries in enumerate(model) if entries), key=height_of)
        done = 0
        while done < sweeps:
            done += 1
            moved = 0.0
            for task_id in order:
                task = self.tasks[task_id]
                table = self.tables.c[task_id]
                terminated = task.terminated
                pseudo = task.pseudo_reward
                for key, (successor, discount) in model[task_id].items():
                    if terminated is not None and terminated(successor):
                        target = pseudo(successor) if pseudo is not None else 0.0
                    else:
                        qs = self._qs(task_id, successor)
                        target = max(qs.values()) if qs else 0.0
                    new = discount * target
                    change = abs(new - table.get(key, new))
                    if change > moved:
                        moved = change
                    table[key] = new
                    self.tables.version += 1
            if moved <= tolerance:
                break
        return done

    # --------------------------------------------------------------- communication

    def belief(self, task_id: int) -> tuple[int, ...]:
        """What this agent believes its teammates run in U_l of COM-cooperative ``task_id``.

        A Communicate decision asks every teammate (Ask), each answers with its current
        subtask (Tell), and the agent chooses with the joint values of those answers; while
        the subtask it chose runs, the teammates keep it told (its trajectory's joint
        contexts are the live ones, as in Cooperative HRL). After that, and through every
        Not-Communicate decision, the belief is what they last told: it changes only when the
        agent asks again. A teammate never asked reads -1 (unknown).
        """
        return self._belief[task_id]

    def _communicate(self, task_id: int, state: State, now: float) -> bool:
        """The communication level: decide whether to ask before choosing at ``task_id``.

        ``"learned"`` compares Q(Com) - comm_cost, with the joint values read for the
        belief (what the teammates last told), with Q(NotCom) from the own values; an
        epsilon-greedy choice with the subtask's exploration, ties broken at random.
        """
        settings = self.settings
        mode = settings.communication
        if mode == "always":
            com = True
        elif mode == "never":
            com = False
        else:
            joint_qs = self._qs(task_id, state, joint=True, others=self._belief[task_id])
            own_qs = self._qs(task_id, state, joint=False)
            q_com = max(joint_qs.values()) - settings.comm_cost
            q_not = max(own_qs.values())
            epsilon = (
                self._epsilon(task_id, now) if settings.exploring else settings.evaluation_epsilon
            )
            if (epsilon > 0.0 and self._uniform() < epsilon) or q_com == q_not:
                com = self._uniform() < 0.5
            else:
                com = q_com > q_not
        self._communicated[task_id] = com
        self._com_decided = task_id
        self.com_decisions += 1
        if com:
            team = self.team
            assert team is not None
            self.communications += 1
            self.messages += 2 * (team.n_agents - 1)  # an Ask and a Tell per teammate
            self._belief[task_id] = self._context(task_id)
        return com

    def _com_value(self, task_id: int, state: State) -> tuple[float, dict[int, float]]:
        """V(i, s) under the communication level, and the Q values the next choice reads.

        Called after the decision at ``state``: the choice's Q values are those of the
        decision made (joint ones for the told context, or own ones). The backed-up value
        is the best of Q(Com) - comm_cost and Q(NotCom) when the decision is learned, the
        forced one's otherwise.
        """
        settings = self.settings
        qs = self._qs(task_id, state)
        cost = settings.comm_cost
        if settings.communication == "always":
            return (max(qs.values()) - cost if qs else 0.0), qs
        if settings.communication == "never":
            return (max(qs.values()) if qs else 0.0), qs
        if self._communicated[task_id]:
            joint_qs, own_qs = qs, self._qs(task_id, state, joint=False)
        else:
            belief = self._belief[task_id]
            joint_qs, own_qs = self._qs(task_id, state, joint=True, others=belief), qs
        if not qs:
            return 0.0, qs
        return max(max(joint_qs.values()) - cost, max(own_qs.values())), qs

    def _complete_com(self, depth: int, start: int, state: State, now: float, ended: bool) -> None:
        """``_complete`` at a COM-cooperative subtask.

        The child chosen after a Communicate decision updates the joint values, with the
        teammates' subtasks at every state of its trajectory; one chosen without updates
        the own values. If the subtask goes on, the communication decision for the next
        choice is made first (so a Communicate answer is known to the value backed up).
        """
        frame = self.stack[depth]
        task_id, pos = frame[0], frame[1]
        task = self.tasks[task_id]
        team = self.team
        assert team is not None
        joint = self._communicated[task_id]
        contexts = self.contexts.get(depth) if joint else None
        if contexts:
            # The teammates kept it told while the child ran: their last answer stays.
            self._belief[task_id] = contexts[-1]
        qs: dict[int, float] | None = None
        if ended:
            target = task.pseudo_reward(state) if task.pseudo_reward is not None else 0.0
        else:
            self._communicate(task_id, state, now)
            target, qs = self._com_value(task_id, state)
        table = self.tables.c[task_id] if joint else self.tables.n[task_id]
        alpha = self._alpha_now(now)
        gamma = self.settings.gamma
        by_time = self.settings.discount == "time"
        n_children = len(task.children)
        size = team.context_size(task_id)
        key_of = task.key
        key_pos = pos if task.key_per_child else 0
        replace = self._replace_first
        states = self.states
        times = self.times
        discount = 1.0
        for k in range(len(states) - 1, start - 1, -1):
            if by_time:
                discount = gamma ** (now - times[k])
            else:
                discount *= gamma
            key = key_of(states[k], key_pos)
            if contexts is not None:
                key = key * size + self._codes(task_id, contexts[k])[pos]
            key = key * n_children + pos
            old = table.get(key)
            if old is None:
                table[key] = (1.0 if replace and alpha > 0.0 else alpha) * discount * target
            else:
                table[key] = old + alpha * (discount * target - old)
        if qs is not None and pos in qs:
            # Refresh the one Q value that may read a changed entry, before choosing.
            qs = self._qs(task_id, state)
        if not self._root_level[task_id]:
            self.tables.version += 1
        self._fresh_qs = (task_id, state, qs) if qs is not None else None


def communication_stats(agents: Sequence[HierarchicalAgent], settings: Settings) -> dict[str, Any]:
    """What a team of COM-Cooperative agents communicated, for a run's summary (empty under
    free communication): decisions at a communication level, communications, messages, the
    share of decisions that communicated and the cost paid."""
    if settings.communication == "free":
        return {}
    decisions = sum(agent.com_decisions for agent in agents)
    communications = sum(agent.communications for agent in agents)
    return {
        "communication_decisions": decisions,
        "communications": communications,
        "messages": sum(agent.messages for agent in agents),
        "communication_share": communications / decisions if decisions else None,
        "communication_cost_paid": communications * settings.comm_cost,
    }
