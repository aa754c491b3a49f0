"""A learner's settings as typed data: one frozen dataclass per learner, checked once.

Every learner states its settings in one place, a keyword-only frozen dataclass whose fields
carry the defaults and a docstring each (as CleanRL's ``Args``). The learner's constructor
takes those fields as keywords (``signature_of`` gives the learner the dataclass's
signature, which is what the command line reads to name a learner's settings); the dataclass
checks them in ``__post_init__`` with the functions below, so that every learner words the
same mistake the same way; and ``recorded`` is what a saved policy keeps of them.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Collection, Sequence
from typing import Any

from learners.maxq import COMMUNICATION, Settings
from learners.schedules import Schedule, make_schedule


def signature_of(config_class: type) -> inspect.Signature:
    """The keyword-only signature of a learner built from ``config_class``'s fields.

    A learner class sets ``__signature__ = signature_of(ItsConfig)`` and takes
    ``**settings``: ``inspect.signature`` (the command line's list of a learner's settings,
    ``help()``) then shows the fields and their defaults, stated once in the dataclass.
    """
    return inspect.signature(config_class).replace(return_annotation=None)


def recorded(config: Any, omit: Collection[str] = ()) -> dict[str, Any]:
    """The settings a saved policy records: every field as given, but those in ``omit``."""
    return {
        field.name: getattr(config, field.name)
        for field in dataclasses.fields(config)
        if field.name not in omit
    }


def number(name: str, value: Any, low: float, high: float) -> float:
    """``value`` as a float, refused unless it is a number (not a boolean) in [low, high]."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} must be a number in [{low}, {high}] (got {value!r})")
    if not low <= value <= high:
        raise ValueError(f"{name} must be in [{low}, {high}] (got {value})")
    return float(value)


def flag(name: str, value: Any) -> bool:
    """``value``, refused unless it is a boolean (a string such as ``"false"`` is not)."""
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be true or false (got {value!r})")
    return value


def choice(name: str, value: Any, allowed: Sequence[str]) -> str:
    """``value``, refused unless it is one of ``allowed``."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(allowed)} (got {value!r})")
    return str(value)


def schedule(name: str, spec: Any, low: float, high: float | None) -> Schedule:
    """The schedule ``spec`` describes (``learners.schedules.make_schedule``), refused unless
    it starts in [low, high] (``high`` None: no upper bound)."""
    try:
        made = make_schedule(spec)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}: {error}") from None
    start = made.value(0.0)
    if not (start >= low and (high is None or start <= high)):
        bounds = f"in [{low}, {high}]" if high is not None else f">= {low}"
        raise ValueError(f"{name} must be {bounds} (got {start})")
    return made


def communication(mode: str, comm_cost: Any, communicate: Any) -> str:
    """The core's ``Settings.communicate`` for a hierarchical learner in ``mode``.

    ``comm_cost`` and ``communicate`` are settings of the COM-Cooperative learner alone
    (mode ``"com-coop"``), refused elsewhere unless left at their defaults; every other mode
    learns what its teammates do for free (``"free"``), or has no teammates to ask.
    """
    cost = number("comm_cost", comm_cost, 0.0, float("inf"))
    if mode != "com-coop" and (cost != 0.0 or communicate != "learned"):
        raise ValueError(f"comm_cost and communicate are settings of com-coop-hrl, not {mode}-hrl")
    choice("communicate", communicate, COMMUNICATION[1:])
    return str(communicate) if mode == "com-coop" else "free"


def hierarchical_settings(options: Any, epsilon: Any = None, **extra: Any) -> Settings:
    """A fresh copy of the MAXQ core's settings from a hierarchical learner's config.

    Every domain's hierarchical config has ``mode``, ``alpha``, ``epsilon``, ``gamma``,
    ``first_update``, ``evaluation_epsilon``, ``comm_cost`` and ``communicate``; ``epsilon``
    overrides the one schedule built from ``options.epsilon`` (a table per subtask, say), and
    ``extra`` passes the core settings a domain adds. A learner owns and toggles its copy's
    ``learning`` and ``exploring``.
    """
    return Settings(
        alpha=schedule("alpha", options.alpha, 0.0, 1.0),
        epsilon=schedule("epsilon", options.epsilon, 0.0, None) if epsilon is None else epsilon,
        gamma=number("gamma", options.gamma, 0.0, 1.0),
        first_update=options.first_update,
        evaluation_epsilon=number("evaluation_epsilon", options.evaluation_epsilon, 0.0, 1.0),
        communicate=communication(options.mode, options.comm_cost, options.communicate),
        comm_cost=number("comm_cost", options.comm_cost, 0.0, float("inf")),
        **extra,
    )


def flat_q_schedules(options: Any) -> tuple[Schedule, Schedule, float]:
    """The learning rate and exploration schedules and the discount of a flat Q-learner's
    config (fields ``alpha``, ``epsilon``, ``gamma``), each checked: what its config
    checks once and its learner runs with."""
    return (
        schedule("alpha", options.alpha, 0.0, 1.0),
        schedule("epsilon", options.epsilon, 0.0, None),
        number("gamma", options.gamma, 0.0, 1.0),
    )
