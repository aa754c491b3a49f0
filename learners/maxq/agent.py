"""The agent: hierarchical execution with MAXQ-Q / Cooperative HRL updates, the general path.

``ReferenceAgent`` executes a task graph with a stack (the paper's section 2.4): after every
primitive, if any subtask on the stack has terminated, everything above it is aborted and
control returns to the subtask that invoked it. Values are updated by Algorithm 1: when a
child ends after N steps in state s', the completion value of every state visited during the
child is updated, the k-th most recent discounted by gamma^k (equation 9); a cooperative
subtask's with the teammates' subtasks at each state (equation 11).

It is the reference: every step takes the one general path, as the algorithm reads.
``HierarchicalAgent`` (``learners.maxq.fast``), the agent the learners run, makes the same
updates, draws and choices faster, and the tests run the two side by side.
"""

from __future__ import annotations

from learners.maxq.communication import Communication
from learners.maxq.graph import State
from learners.maxq.update import learn


class ReferenceAgent(Communication):
    """One agent executing a task graph with MAXQ-Q / Cooperative HRL updates, through the
    general path alone.

    Call ``step(state, reward, now)`` at each of the agent's decision epochs: ``reward`` is
    what the agent's last primitive earned (ignored at the first call), ``now`` the domain's
    clock. It returns the next primitive's action code. Under tau_continue each agent decides
    at its own epochs; a ``Team`` lets agents see each other's current subtasks (the
    Cooperative HRL broadcast).

    Args:
        graph: the task graph.
        tables: the agent's value tables (agents may share one object).
        settings: learning settings.
        rng: the agent's own random stream (exploration, ties).
        team: the team, for cooperative subtasks; None for a lone or selfish agent.
        index: the agent's index in its team.
    """

    # --------------------------------------------------------------- execution

    def step(self, state: State, reward: float, now: float) -> int:
        """Learn from the last primitive's outcome and return the next primitive's code."""
        if self.pending < 0:
            return self._descend(state, now)
        if self.settings.learning:
            self._learn_primitive(reward, now)
        return self._end_frames(state, now, self._ended(state))

    def _learn_primitive(self, reward: float, now: float) -> None:
        """V(a, s) <- (1 - alpha) V + alpha r for the primitive that has just ended."""
        pending = self.pending
        key = self.tasks[pending].key(self.states[-1], 0)
        alpha = self._alpha_now(now)
        learn(self.tables.v[pending], key, reward, 1.0, alpha, self._replace_first)
        if not self._root_level[pending]:
            self.tables.version += 1

    def _ended(self, state: State) -> int:
        """The depth of the lowest subtask on the stack (nearest the root) that has
        terminated in ``state``: it and everything above it end now. The stack's height if
        none has."""
        stack = self.stack
        for depth in range(1, len(stack)):
            terminated = self._terminated[stack[depth][0]]
            if terminated is not None and terminated(state):
                return depth
        return len(stack)

    def _end_frames(self, state: State, now: float, ended: int) -> int:
        """After a primitive that ended in ``state``: its parent frame and every frame from
        ``ended`` up complete their child (equation 9/11), those from ``ended`` up leave the
        stack; then the choices down to the next primitive, its action code."""
        stack = self.stack
        looped = -1  # the child whose last run left the state unchanged (frozen agents)
        loop_discount = 0.0
        if self.settings.learning:
            if self._shared[stack[-1][0]]:
                self._share_transition(stack[-1], state, now)
            # A frame above the one that terminated is aborted, not completed: unless its
            # own termination holds too, its completion values learn nothing from this end
            # (a target of its pseudo-reward would teach it that the goal was reached:
            # navigation cut short when its DMi ends would learn that the station is nearer
            # than it is). The primitive was the child of the top frame. (Only a frame above
            # the one that terminated can be aborted: ``_aborted`` is asked of no other.)
            top = len(stack) - 1
            if not (top > ended and self._aborted(top, ended, state)):
                self._complete(top, len(self.states) - 1, state, now, top >= ended)
            for depth in range(top, ended - 1, -1):
                if not (depth - 1 > ended and self._aborted(depth - 1, ended, state)):
                    self._complete(depth - 1, stack[depth][2], state, now, depth - 1 >= ended)
        elif ended == len(stack):
            looped, loop_discount = self._self_loop(state, now)
        if self.team is not None:
            for depth in range(ended, len(stack)):
                self._bump_own(depth)
        del stack[ended:]
        if len(stack) == 1:
            # Root keeps nothing older than its current child: trim the trajectory.
            self.states.clear()
            self.times.clear()
            for values in self.contexts.values():
                values.clear()
        self.pending = -1
        return self._descend(state, now, -1, looped, loop_discount)

    def _aborted(self, depth: int, ended: int, state: State) -> bool:
        """Whether the frame at ``depth`` ends only because the frame at ``ended`` (below
        it, nearer the root) terminated: it did not reach its own termination in ``state``."""
        if depth <= ended or not self.settings.abort_without_update:
            return False
        terminated = self._terminated[self.stack[depth][0]]
        return terminated is None or not terminated(state)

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
                self._bump_own(len(stack))
            stack.append([child, -1, len(self.states)])
            pos = -1

    def _record_contexts(self) -> None:
        """Append, per cooperative depth, the joint context of the state just visited."""
        stack = self.stack
        for depth, values in self.contexts.items():
            owner = stack[depth][0] if depth < len(stack) else -1
            if owner < 0 or not self.tasks[owner].cooperative:
                values.append(())
            else:
                values.append(self._context(owner))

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
        exactly as it was, with that run's discount (``FrozenRules._self_loop_qs``).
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
            qs = self._self_loop_qs(task_id, state, qs, looped, loop_discount)
        return self._pick(task_id, qs, now)

    def finish(self, state: State, reward: float, now: float, terminal: bool) -> None:
        """End an episode: learn from the last primitive and, if ``state`` is terminal,
        end every subtask on the stack there (a cut-off episode updates nothing more).
        Then start afresh at the root."""
        if self.pending >= 0 and self.settings.learning:
            key = self.tasks[self.pending].key(self.states[-1], 0)
            alpha = self._alpha_now(now)
            learn(self.tables.v[self.pending], key, reward, 1.0, alpha, self._replace_first)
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

    # --------------------------------------------------------------- updates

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
        qs: dict[int, float] | None = None
        if ended:
            target = pseudo(state) if pseudo is not None else 0.0
        else:
            # The frame goes on: it will choose its next child from these same Q values.
            qs = self._qs(task_id, state)
            target = max(qs.values()) if qs else 0.0
        alpha = self._alpha_now(now)
        gamma = self.settings.gamma
        by_time = self.settings.discount == "time"
        n_children = len(children)
        contexts = self.contexts.get(depth) if cooperative else None
        size = self._context_sizes[task_id] if contexts is not None else 1
        key_pos = pos if per_child else 0
        model = self.tables.model
        # Planning (consolidate) leaves the root and cooperative subtasks alone: their
        # successors are not recorded.
        task_model = model[task_id] if model is not None and records else None
        own_key = -1  # the entry the frame's next choice reads for ``pos``
        if qs is not None:
            own_key = key_of(state, key_pos)
            if contexts is not None:
                own_key = own_key * size + self._codes(task_id, self._context(task_id))[pos]
            own_key = own_key * n_children + pos
        stale = False
        states = self.states
        times = self.times
        discount = 1.0
        for k in range(len(states) - 1, start - 1, -1):
            discount = gamma ** (now - times[k]) if by_time else discount * gamma
            key = key_of(states[k], key_pos)
            if contexts is not None:
                key = key * size + self._codes(task_id, contexts[k])[pos]
            key = key * n_children + pos
            learn(table, key, target, discount, alpha, self._replace_first)
            if task_model is not None:
                task_model[key] = (state, discount)
            stale = stale or key == own_key
        if stale and qs is not None and pos in qs:
            # Refresh the one Q value that read the changed entry, before choosing.
            qs[pos] = self.value(children[pos], state) + table[own_key]
        if not self._root_level[task_id]:
            self.tables.version += 1
        self._fresh_qs = (task_id, state, qs) if qs is not None else None

    def _share_transition(self, frame: list[int], state: State, now: float) -> None:
        """Equation 9 for the last primitive, in every subtask ``frame``'s shares with.

        For each such subtask g the target is g's pseudo-reward if ``state`` ends g,
        else gamma times g's best Q in ``state`` (the children ``frame``'s subtask may
        choose there); the entry updated is g's completion value of the state the primitive
        started in. (Sharing subtasks have the same primitive children and key.)
        """
        task_id, last = frame[0], frame[1]
        task = self.tasks[task_id]
        children = task.children
        n_children = len(children)
        if task.options is not None:
            options = list(task.options(state))
        else:
            options = [
                pos
                for pos in range(n_children)
                if task.available is None or task.available(state, pos)
            ]
        child_v = [self.value(child, state) for child in children]
        base = task.key(state, 0) * n_children
        key = task.key(self.states[-1], 0) * n_children + last
        discount = self._discount(now, -1)
        alpha = self._alpha_now(now)
        model = self.tables.model
        for other, table, other_id in self._shared[task_id]:
            if other.terminated is not None and other.terminated(state):
                target = other.pseudo_reward(state) if other.pseudo_reward is not None else 0.0
            else:
                target = max(
                    (child_v[pos] + table.get(base + pos, 0.0) for pos in options), default=0.0
                )
            learn(table, key, target, discount, alpha, self._replace_first)
            if model is not None:
                model[other_id][key] = (state, discount)
