"""The agent the learners run: the reference agent with kept values and the fast steps.

``HierarchicalAgent`` makes exactly the updates, draws and choices of ``ReferenceAgent``
(``learners.maxq.agent``), faster: its ``step`` hands the steps agents spend most of their
time in to ``learners.maxq.fast_steps``, its completions are written out
(``learners.maxq.fast_updates``), so is its planning (``learners.maxq.fast_planning``), and
it keeps values it has read until the tables or the
teammates change (``value``, ``_qs``) and its own view of the teammates across its own
choices (``_bump_own``). ``tests/learners/test_fast_paths.py`` runs the two agents side
by side and requires the same actions and tables, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from learners.maxq.agent import ReferenceAgent
from learners.maxq.dense import DenseTable
from learners.maxq.fast_planning import consolidate as planned
from learners.maxq.fast_steps import leaf_best, leaf_step, plain_leaf_step, root_step
from learners.maxq.fast_updates import complete, share_transition
from learners.maxq.graph import State, TaskGraph
from learners.maxq.plain import PlainLeaf, SharedWith
from learners.maxq.settings import Settings
from learners.maxq.tables import Tables
from learners.maxq.team import Team


class HierarchicalAgent(ReferenceAgent):
    """One agent executing a task graph with MAXQ-Q / Cooperative HRL updates.

    Call ``step(state, reward, now)`` at each of the agent's decision epochs: ``reward`` is
    what the agent's last primitive earned (ignored at the first call), ``now`` the domain's
    clock. It returns the next primitive's action code.

    The reference agent's general path (``ReferenceAgent``) is written out for the steps
    agents spend most of their time in, with the same updates, draws and choices: a
    primitive child of the root that ends (``fast_steps.root_step``: an idle at Root, the
    taxi's Wait), navigation that goes on (``fast_steps.plain_leaf_step``, with its
    all-goals updates), a leaf that goes on (``fast_steps.leaf_step``), a navigation child's
    value read directly where a parent values its children (``fast_steps.leaf_best``), and
    values kept until the tables or the teammates change (the Q values of a subtask with no
    cooperative subtask below, the values of the root's children, the teammates' joint
    context, which an agent's own repeated choice leaves as it was).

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
        super().__init__(graph, tables, settings, rng, team=team, index=index)
        tasks = self.tasks
        n_tasks = len(tasks)
        # Primitives whose V has a single key (key_size 1) need no key call on the hot path.
        self._constant_key = [task.primitive and task.key_size == 1 for task in tasks]
        self._child_constant_key = [
            tuple(self._constant_key[c] for c in task.children) for task in tasks
        ]
        # Per subtask, the test a parent runs before starting it: true where it may not
        # start (None: always startable). Its termination itself where it has no
        # initiation predicate, not a wrapper around it: a call less per child valued.
        self._start_blocked: list[Callable[[State], bool] | None] = []
        for task in tasks:
            if task.primitive:
                self._start_blocked.append(None)
            elif task.initiable is not None:
                self._start_blocked.append(_negation(task.initiable))
            else:
                self._start_blocked.append(task.terminated)
        # A subtask's value may be cached by state alone unless it or a descendant is
        # cooperative (then it depends on what the teammates do now) or it is the root.
        self._cacheable = [
            task_id != graph.root and not self._cooperative_below(task_id)
            for task_id in range(n_tasks)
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
            for task_id, (task, flags) in enumerate(zip(tasks, self._child_primitive, strict=True))
        ]
        self._child_values: list[tuple[int, State, dict[int, float]] | None] = [None] * n_tasks
        self._task_qs: list[tuple[int, State, dict[int, float]] | None] = [None] * n_tasks
        # A frozen agent's values of cacheable subtasks, for every state (its tables never
        # change; kept while ``tables.version`` stays).
        self._value_cache: dict[tuple[int, State], float] = {}
        self._value_cache_version = -1
        self._context_lists = list(self.contexts.values())
        # Where only Root is cooperative, its contexts list, recorded on the hot path.
        root_only = set(self.contexts) == {0} and tasks[graph.root].cooperative
        self._root_contexts = self.contexts[0] if root_only else None
        self._root_joint_depth = graph.joint_depth(graph.root) if root_only else -1
        self._root = graph.root
        # The team's epochs (``Team.epoch``, one list for the team's life), for kept views.
        self._epochs: list[int] = team.epoch if team is not None else []
        # Per stack depth, the cooperative subtasks whose joint context is read there.
        self._watching: list[tuple[int, ...]] = [
            tuple(t for t, d in self._joint_depths.items() if d == depth)
            for depth in range(max(graph.depth) + 2)
        ]
        self._leafy = [
            bool(task.children) and all(flags)
            for task, flags in zip(tasks, self._child_primitive, strict=True)
        ]
        # A primitive child of the root ends where nothing below the root can terminate:
        # ``step`` completes the root at once (a root of primitives only is a leaf, and
        # the COM level has its own path).
        self._plain_root = graph.root not in self._com_tasks and not self._leafy[graph.root]
        self._plain_leaf: list[PlainLeaf | None] = [
            self._plain_leaf_entry(task_id) for task_id in range(n_tasks)
        ]
        # What planning keeps of each subtask's recorded entries between its calls
        # (``fast_planning.Kept``).
        self._planned: dict[int, Any] = {}

    def _cooperative_below(self, task_id: int) -> bool:
        """Whether ``task_id`` or any subtask below it is cooperative."""
        task = self.tasks[task_id]
        return task.cooperative or any(self._cooperative_below(c) for c in task.children)

    def _plain_leaf_entry(self, task_id: int) -> PlainLeaf | None:
        """What ``plain_leaf_step`` and ``leaf_best`` read of a plain leaf: a
        non-cooperative subtask of primitives with one V key each and an ``options``
        function, whose key does not depend on the child (navigation). None otherwise."""
        task = self.tasks[task_id]
        options = task.options
        plain = (
            self._leafy[task_id]
            and not task.cooperative
            and not task.key_per_child
            and all(self._child_constant_key[task_id])
        )
        if not plain or options is None:
            return None
        tables = self.tables
        return PlainLeaf(
            task_id,
            [tables.v[c] for c in task.children],
            options,
            task.key,
            tables.c[task_id],
            [self.tasks[c].action for c in task.children],
            task.children,
            [
                SharedWith(
                    o,
                    self.tasks[o].terminated,
                    self.tasks[o].pseudo_reward,
                    _dense(tables, o),
                    # Keys of the leaf's own abstraction, which the shared subtask has too.
                    task.key_size if self.tasks[o].terminated_by_key else 0,
                )
                for o in task.shares_with
            ],
        )

    # --------------------------------------------------------------- execution

    def step(self, state: State, reward: float, now: float) -> int:
        """Learn from the last primitive's outcome and return the next primitive's code."""
        stack = self.stack
        pending = self.pending
        if pending < 0:
            return self._descend(state, now)
        learning = self.settings.learning
        frames = len(stack)
        if learning:
            table = self.tables.v[pending]
            key = 0 if self._constant_key[pending] else self.tasks[pending].key(self.states[-1], 0)
            old = table.get(key)  # ``learn``, written out (``learners.maxq.fast_steps``)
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
                return root_step(self, state, now, alpha)
        # ``_ended``, written out.
        ended = frames
        terminated_of = self._terminated
        for depth in range(1, frames):
            terminated = terminated_of[stack[depth][0]]
            if terminated is not None and terminated(state):
                ended = depth
                break
        top_task = stack[-1][0]
        if learning and ended == frames and self._leafy[top_task]:
            plain = self._plain_leaf[top_task]
            if plain is not None:
                # The hot path (navigation): the primitive's parent goes on and chooses
                # another primitive.
                return plain_leaf_step(self, state, now, alpha, plain)
            if self._shared[top_task]:
                self._share_transition(stack[-1], state, now)
            return leaf_step(self, state, now)
        return self._end_frames(state, now, ended)

    # The general path's updates, written out (``learners.maxq.fast_updates``), and its
    # planning (``learners.maxq.fast_planning``). Methods that call them, not the functions
    # assigned as class attributes: a compiled function (mypyc, setup.py) binds no ``self``.
    def _complete(self, depth: int, start: int, state: State, now: float, ended: bool) -> None:
        complete(self, depth, start, state, now, ended)

    def _share_transition(self, frame: list[int], state: State, now: float) -> None:
        share_transition(self, frame, state, now)

    def consolidate(self, *, sweeps: int = 200, tolerance: float = 1e-6) -> int:
        return planned(self, sweeps=sweeps, tolerance=tolerance)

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

    def _record_contexts(self) -> None:
        """Append, per cooperative depth, the joint context of the state just visited
        (``_context``, its kept view read here)."""
        root_contexts = self._root_contexts
        if root_contexts is None:
            super()._record_contexts()
            return
        # Cooperative HRL's usual case: only the root is cooperative.
        view = self._context_cache.get(self._root)
        if view is not None and view[0] == self._epochs[self._root_joint_depth]:
            root_contexts.append(view[1])
        else:
            root_contexts.append(self._context(self._root))

    # --------------------------------------------------------------- kept values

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
                best = leaf_best(plain, state)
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
            base = plain.key(state, 0) * plain.n_children
            child_values = plain.child_values
            dense = plain.dense
            if dense is not None:
                cells = dense.slots  # unseen entries read 0.0 (``learners.maxq.dense``)
                return {
                    pos: child_values[pos].get(0, 0.0) + cells[base + pos]
                    for pos in plain.options(state)
                }
            plain_table = plain.table
            return {
                pos: child_values[pos].get(0, 0.0) + plain_table.get(base + pos, 0.0)
                for pos in plain.options(state)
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
                    v = leaf_best(leaf, state)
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


def _negation(predicate: Callable[[State], bool]) -> Callable[[State], bool]:
    """The negation of ``predicate``."""

    def negated(state: State) -> bool:
        return not predicate(state)

    return negated


def _dense(tables: Tables, task_id: int) -> DenseTable:
    """The completion table of a subtask that a plain leaf shares its transitions with: dense,
    as ``Tables`` makes every such subtask's."""
    table = tables.c[task_id]
    assert isinstance(table, DenseTable), "a shared subtask's completion table is dense"
    return table
