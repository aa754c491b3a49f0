"""The task graph: subtasks, their predicates and state abstractions, and the graph's levels.

A ``TaskGraph`` of ``Subtask``s (the paper's sections 2-3, on Dietterich's MAXQ): composite
subtasks with children, termination predicates, initiation predicates, pseudo-rewards and a
state abstraction (a projection of the domain state to an ``int`` key); primitive subtasks
carry the domain's action code. A cooperative subtask's joint context is the set of subtasks
one level down (U_l) that its teammates are seen running; the graph fixes its members.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

State = Any
"""A domain state, opaque to the core; the graph's functions read it."""


@dataclass(frozen=True)
class Subtask:
    """One node of a task graph.

    Attributes:
        name: unique name, e.g. ``"DM1"`` or ``"left"``.
        children: ids of the child subtasks; empty for a primitive.
        action: a primitive's action code in the domain.
        key: the state abstraction. For a composite subtask ``key(s, child_position)`` is the
            int key of C(i, s, child); for a primitive ``key(s, 0)`` is the key of V(a, s).
        key_size: the number of distinct keys ``key`` can return (for counts and checks);
            keys lie in ``range(key_size)``, so a primitive of one key has key 0, which the
            fast paths read without calling ``key``.
        terminated: a composite subtask's termination predicate (goal or abort).
        initiable: whether a parent may start it in s (default: not terminated).
        available: for a composite subtask, ``available(s, child_position)`` masks children
            that cannot act at all in s (e.g. a move with no branch); default: all available.
        options: the same mask as one call, ``options(s)`` -> the available positions in
            increasing order (faster where the domain can tabulate it); overrides
            ``available``.
        pseudo_reward: reward given to the subtask's own completion values when it ends in s
            (default 0).
        cooperative: store joint completion values over the other agents' current subtasks.
        joint_depth: the stack depth whose subtasks of the other agents form the joint
            context of a cooperative subtask (the depth of its children by default).
        joint_key: an abstraction of the joint context: ``joint_key(child_position,
            others)`` maps the other agents' current subtasks (indices in U_l, -1 for none)
            to an int below ``joint_size``. Default: the full ordered tuple of the others'
            subtasks, the paper's C(i, s, a^1..a^n).
        joint_size: the number of values ``joint_key`` returns.
        key_per_child: ``key`` depends on the child position (otherwise it is computed once
            per state, with position 0).
        joint_members: the subtasks that form a cooperative subtask's U_l, the set whose
            members the teammates are seen running (default: every subtask at
            ``joint_depth``). A teammate running none of them counts as running none.
        terminated_by_key: ``terminated(s)`` depends on ``key(s, 0)`` alone (navigation:
            whether the agent stands at the goal, its location part of the key), so a
            subtask that shares transitions with this one may keep the answer per key
            rather than ask it at every move (``learners.maxq.plain.SharedWith``).
        shares_with: ids of subtasks that differ from this one only in their termination
            (the same primitive children, the same ``key``, neither cooperative): every
            primitive transition made under this subtask also updates their completion
            values, as if they had made it (all-goals updating, Kaelbling 1993; intra-option
            learning, Sutton, Precup & Singh 1999). Navigation to each station is the case:
            the moves do not depend on where the agent is going, so one trip teaches every
            destination. The transitions are off-policy for the others, which Q-learning's
            max target allows.
    """

    name: str
    children: tuple[int, ...] = ()
    action: int = -1
    key: Callable[[State, int], int] = lambda s, pos: 0
    key_size: int = 1
    terminated: Callable[[State], bool] | None = None
    initiable: Callable[[State], bool] | None = None
    available: Callable[[State, int], bool] | None = None
    options: Callable[[State], Sequence[int]] | None = None
    pseudo_reward: Callable[[State], float] | None = None
    cooperative: bool = False
    joint_depth: int | None = None
    joint_key: Callable[[int, tuple[int, ...]], int] | None = None
    joint_size: int = 0
    key_per_child: bool = False
    shares_with: tuple[int, ...] = ()
    joint_members: tuple[int, ...] | None = None
    terminated_by_key: bool = False

    @property
    def primitive(self) -> bool:
        """A primitive subtask has no children."""
        return not self.children


class TaskGraph:
    """A directed acyclic graph of subtasks, rooted at ``subtasks[root]``.

    Args:
        subtasks: every subtask; children refer to positions in this list.
        root: the id of the root subtask.

    Attributes:
        depth: per subtask, its depth below the root (root 0); a subtask reachable at several
            depths is rejected, so every level is well defined.
        joint_values: per cooperative subtask id, the ids of the subtasks that form its joint
            context (U_l) and their index in it.
    """

    def __init__(self, subtasks: Sequence[Subtask], *, root: int = 0) -> None:
        self.subtasks = tuple(subtasks)
        self.root = root
        names = [task.name for task in self.subtasks]
        if len(set(names)) != len(names):
            raise ValueError(f"subtask names repeat: {names}")
        depth: dict[int, int] = {root: 0}
        frontier = [root]
        while frontier:
            task_id = frontier.pop()
            for child in self.subtasks[task_id].children:
                if not 0 <= child < len(self.subtasks):
                    raise ValueError(f"{names[task_id]} has an unknown child id {child}")
                if child in depth and depth[child] != depth[task_id] + 1:
                    raise ValueError(f"{names[child]} sits at two depths of the graph")
                if child not in depth:
                    depth[child] = depth[task_id] + 1
                    frontier.append(child)
        if self.subtasks[root].primitive:
            raise ValueError("the root must be a composite subtask")
        self.depth = [depth.get(i, -1) for i in range(len(self.subtasks))]
        for task in self.subtasks:
            for other_id in task.shares_with:
                other = self.subtasks[other_id]
                if (
                    other.children != task.children
                    or other.key is not task.key
                    or task.cooperative
                    or other.cooperative
                    or not all(self.subtasks[c].primitive for c in task.children)
                ):
                    raise ValueError(
                        f"{task.name} shares its transitions with {other.name}: both need the "
                        "same primitive children and key, and neither may be cooperative"
                    )
        self.joint_values: dict[int, dict[int, int]] = {}
        for task_id, task in enumerate(self.subtasks):
            if task.cooperative:
                level = task.joint_depth if task.joint_depth is not None else depth[task_id] + 1
                if task.joint_members is not None:
                    if any(self.depth[i] != level for i in task.joint_members):
                        raise ValueError(f"{task.name}'s joint members must sit at depth {level}")
                    members = sorted(task.joint_members)
                else:
                    members = sorted(i for i, d in enumerate(self.depth) if d == level)
                self.joint_values[task_id] = {member: n for n, member in enumerate(members)}

    def __len__(self) -> int:
        return len(self.subtasks)

    def index(self, name: str) -> int:
        """The id of the subtask called ``name``."""
        for task_id, task in enumerate(self.subtasks):
            if task.name == name:
                return task_id
        raise KeyError(name)

    def joint_depth(self, task_id: int) -> int:
        """The depth whose subtasks form the joint context of cooperative ``task_id``."""
        task = self.subtasks[task_id]
        return task.joint_depth if task.joint_depth is not None else self.depth[task_id] + 1
