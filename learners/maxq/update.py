"""The value update: one entry of a V or C table moved toward its target (equations 9 and 11).

Every update the agents make, of a primitive's V after its reward or of a composite
subtask's C after a child ends, is the same blend: the entry moves a fraction alpha of the
way to its discounted target. ``learn`` is its one definition, which the reference agent
calls; the fast agent's paths (``learners.maxq.fast_steps``, ``learners.maxq.fast_updates``)
write it out, where calling it was measured to cost (their docstrings give the figures).
"""

from __future__ import annotations

from learners.maxq.tables import Table


def learn(
    table: Table,
    key: int,
    target: float,
    discount: float,
    alpha: float,
    replace_first: bool,
) -> None:
    """Move ``table[key]`` toward ``discount * target``: V or C <- (1 - alpha) V + alpha y.

    An entry never updated holds the initial 0: its first update is ``alpha * discount *
    target`` (the paper's blend), or the target itself with ``replace_first`` (and alpha > 0),
    as a sample average would (``Settings.first_update``). A primitive's V after its reward
    r is the update with target r and discount 1.

    Args:
        table: the V or C table (a sparse dict, only visited entries stored, or a
            ``DenseTable``).
        key: the entry.
        target: the value after s': the reward, a pseudo-reward, or a best Q.
        discount: gamma^k, or gamma^elapsed under continuous-time discounting.
        alpha: the learning rate now.
        replace_first: ``Settings.first_update == "target"``.
    """
    # The products keep their order, (alpha * discount) * target: the bits of every value
    # the learners have ever written depend on it.
    old = table.get(key)
    if old is None:
        table[key] = (1.0 if replace_first and alpha > 0.0 else alpha) * discount * target
    else:
        table[key] = old + alpha * (discount * target - old)
