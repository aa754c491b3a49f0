"""The AGV's action vocabularies: primitive actions and Root-level tasks.

Both are plain ``int`` codes so that the simulation's hot loop compares small integers, never
objects. Names and helpers here are the only place that knows the encoding.

Primitive actions (what an AGV does for one primitive duration)::

    0 LEFT, 1 FORWARD, 2 RIGHT   move along the outgoing branch in that direction
    3 UNLOAD                     put the carried part into Di, or the assembly at Unload
    4 IDLE                       wait one idle duration
    5 + (i - 1)                  LOAD item of type i: part i at the warehouse Load point,
                                 or the assembly waiting at Pi

Tasks (the children of the paper's Root: what a task-level dispatcher chooses)::

    0                            idle (one idle action, then decide again)
    i        (1 <= i <= n)       DMi: deliver material i from the warehouse to Di
    n + i    (1 <= i <= n)       DAi: deliver the assembly from Pi to Unload
"""

from __future__ import annotations

from enum import IntEnum


class Primitive(IntEnum):
    """Primitive action codes; ``LOAD`` is the first of ``n`` typed load codes."""

    LEFT = 0
    FORWARD = 1
    RIGHT = 2
    UNLOAD = 3
    IDLE = 4
    LOAD = 5


IDLE_TASK = 0
"""The task code for "do nothing now": one idle action."""


def load_action(part_type: int) -> int:
    """Primitive code that loads an item of ``part_type`` (1-based)."""
    return Primitive.LOAD + part_type - 1


def n_primitive_actions(n_types: int) -> int:
    """Size of the primitive action space for a plant with ``n_types`` part types."""
    return Primitive.LOAD + n_types


def primitive_name(action: int) -> str:
    """Human-readable name of a primitive code, e.g. ``"load-3"``."""
    if action >= Primitive.LOAD:
        return f"load-{action - Primitive.LOAD + 1}"
    return Primitive(action).name.lower()


def deliver_material(part_type: int) -> int:
    """Task code of DMi for ``part_type`` i (1-based)."""
    return part_type


def deliver_assembly(part_type: int, n_types: int) -> int:
    """Task code of DAi for ``part_type`` i (1-based)."""
    return n_types + part_type


def n_tasks(n_types: int) -> int:
    """Size of the task action space: idle, DM1..DMn, DA1..DAn."""
    return 1 + 2 * n_types


def task_name(task: int, n_types: int) -> str:
    """Human-readable name of a task code: ``"idle"``, ``"DM2"``, ``"DA4"``."""
    if task == IDLE_TASK:
        return "idle"
    if 1 <= task <= n_types:
        return f"DM{task}"
    if n_types < task <= 2 * n_types:
        return f"DA{task - n_types}"
    raise ValueError(f"task code {task} is not in 0..{2 * n_types}")


# Load status of an AGV (the paper's 9 values for n = 4): 0 empty, i carrying part i,
# n + i carrying assembly i. Request ids use the same layout minus one: request r < n is the
# material request for type r + 1, request n + j the assembly request at P(j + 1); the task
# that serves request r is r + 1.
EMPTY = 0
"""Load status of an empty AGV."""
