"""The registered rules as the actions of the mixed-rule formulation.

``FleetDispatchEnv(action_space="rule", rules=mixed_rules())`` (``fms.envs.fleet_env``) lets
a policy choose, at each decision, which rule decides it (Hu et al. 2020's "mixed rule"
formulation); a policy that always picks one rule is that rule, bit for bit. The plant
cannot import the dispatchers, so the rules reach it through this module.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial

from dispatchers.base import Dispatcher
from dispatchers.registry import make, resolve

MIXED_RULES = (
    "fcfs-v0",
    "hqf-v0",
    "nsf-v0",
    "mroqs-v0",
    "nv-v0",
    "sttf-reassign-v0",
    "mod-sttf-v0",
    "multi-attribute-v0",
)
"""The rules ``mixed_rules`` offers by default: every registered rule of the plant but the
random one (a random choice is the policy's to make)."""


def mixed_rules(ids: Sequence[str] = MIXED_RULES) -> tuple[Callable[[], Dispatcher], ...]:
    """Factories of the rules ``ids`` (ids or bare names, resolved now), in that order.

    Raises:
        UnknownDispatcherError: an id is not registered.
        ValueError: an id names a learner, or the list is empty.
    """
    if not ids:
        raise ValueError("the mixed-rule action space needs at least one rule")
    specs = [resolve(name) for name in ids]
    for spec in specs:
        if spec.family == "learner":
            raise ValueError(f"{spec.id} is a learner, not a rule; the mixed rules are rules")
    return tuple(partial(make, spec.id) for spec in specs)
