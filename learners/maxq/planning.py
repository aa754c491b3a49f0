"""Planning: Dyna-Q sweeps on the successors the agent recorded.

With ``Settings.planning`` on, a learning agent records the last successor of every
completion entry of a non-cooperative subtask below the root (``Tables.model``);
``consolidate`` (when training ends, and as often before as the domain's learner chooses)
sets each such entry to its Bellman target under the present tables, leaves first, until
the values stop moving (Dyna-Q's deterministic model, Sutton and Barto section 8.2).
"""

from __future__ import annotations

from learners.maxq.values import Values


class Planning(Values):
    """An agent's planning on its recorded model."""

    def consolidate(self, *, sweeps: int = 200, tolerance: float = 1e-6) -> int:
        """Plan on the recorded model (Dyna-Q) until the values below the root stop moving.

        Every completion entry of a non-cooperative subtask below the root whose last
        successor the agent recorded (``Tables.model``, with ``Settings.planning`` on)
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
