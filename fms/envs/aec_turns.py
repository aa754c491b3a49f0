"""The AEC environment's turn, compiled: answer the selected AGV, run to the next decision,
and settle every agent's reward and the new agent's info (``fms.envs.aec.FmsAecEnv.step``).

``FmsAecEnv`` derives from PettingZoo's ``AECEnv``, which mypyc cannot compile a subclass of,
so the work of a step that does not need to be a method of it lives here (setup.py compiles
this module). The dictionaries are the environment's own: ``reset`` builds a new ``Turns``
over the new ones.
"""

from __future__ import annotations

from typing import Any

from fms.envs.core import info_of
from fms.run import Stepper


class Turns:
    """One episode's turns: the stepper and the environment's reward and info dictionaries.

    Args:
        stepper: the episode's stepper, with no decision answered yet.
        names: the agents' names, by AGV index (``possible_agents``).
        rewards: the environment's ``rewards``, written at every step.
        cumulative: the environment's ``_cumulative_rewards``.
        infos: the environment's ``infos``.
    """

    def __init__(
        self,
        stepper: Stepper,
        names: list[str],
        rewards: dict[str, float],
        cumulative: dict[str, float],
        infos: dict[str, dict[str, Any]],
    ) -> None:
        self.stepper = stepper
        self.names = names
        self.rewards = rewards
        self.cumulative = cumulative
        self.infos = infos
        self.seen = [0.0] * len(names)

    def first(self) -> str | None:
        """Run to the first decision: the agent to act (its info written), or None (the
        horizon)."""
        return self._select(self.stepper.next_agent())

    def step(self, agent: str, action: int) -> str | None:
        """Answer ``agent``'s decision with ``action``, in range, and run to the next one.

        Returns the agent to act next, its info written, or None once the horizon is reached.
        Every agent's reward is what its reward total gained while the plant ran.
        """
        cumulative = self.cumulative
        cumulative[agent] = 0.0
        stepper = self.stepper
        stepper.act(action)
        k = stepper.next_agent()
        totals = stepper.plant.reward_total
        seen = self.seen
        rewards = self.rewards
        names = self.names
        for i in range(len(names)):
            total = totals[i]
            reward = total - seen[i]
            seen[i] = total
            name = names[i]
            rewards[name] = reward
            if reward:
                cumulative[name] += reward
        return self._select(k)

    def _select(self, k: int | None) -> str | None:
        if k is None:
            return None
        name = self.names[k]
        self.infos[name] = info_of(self.stepper.plant)
        return name
