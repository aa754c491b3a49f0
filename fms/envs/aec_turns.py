"""The AEC environment's hot path, compiled (setup.py compiles this module).

* ``Turns``: one step's work: answer the selected AGV, run to the next decision, and settle
  every agent's reward and the new agent's info.
* ``AecSteps``, ``OrderedSteps`` and ``TurnIterator``: ``step``, ``last`` and ``__next__`` of
  ``fms.envs.aec.FmsAecEnv``, of its order-enforcing wrapper and of the wrapper's
  ``agent_iter`` iterator. Those classes derive from PettingZoo's, which mypyc cannot
  compile a subclass of, so each takes these as its first base (compiled classes that allow
  interpreted subclasses): a user's loop over ``agent_iter()``, ``last()`` and ``step()``
  then runs no interpreted frame of ours (measured by ``python -m fms.envs.bench
  --instructions``; docs/rl-environments.md, "Speed").

The dictionaries are the environment's own: ``reset`` builds a new ``Turns`` over the new
ones.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from mypy_extensions import mypyc_attr
from pettingzoo.utils.env_logger import EnvLogger

from fms.control import Level
from fms.envs.core import Observer, info_of
from fms.plant import Plant
from fms.run import Stepper

Observation = dict[str, np.ndarray]
"""An observation: ``{"observation": int64 vector, "action_mask": int8 vector}``."""

StepResult = tuple[Observation | None, float, bool, bool, dict[str, Any]]
"""What ``last()`` returns: observation, reward, termination, truncation, info."""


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
        # The reward last written for each agent: a reward equal to it is not written again
        # (most agents earn the same, often nothing, from one step to the next).
        self.written = [rewards[name] for name in names]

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
        written = self.written
        rewards = self.rewards
        names = self.names
        for i in range(len(names)):
            total = totals[i]
            reward = total - seen[i]
            seen[i] = total
            if reward != written[i]:
                written[i] = reward
                rewards[names[i]] = reward
            if reward:
                cumulative[names[i]] += reward
        return self._select(k)

    def _select(self, k: int | None) -> str | None:
        if k is None:
            return None
        name = self.names[k]
        self.infos[name] = info_of(self.stepper.plant)
        return name


@mypyc_attr(allow_interpreted_subclasses=True)
class AecSteps:
    """``step``, ``last`` and ``observe`` of ``fms.envs.aec.FmsAecEnv``, its first base.

    The attributes are the environment's (``FmsAecEnv`` sets them); PettingZoo's own code
    reads and writes the shared ones (``agents``, ``rewards`` and the rest) as before.
    """

    agents: list[str]
    possible_agents: list[str]
    agent_selection: str
    rewards: dict[str, float]
    _cumulative_rewards: dict[str, float]
    terminations: dict[str, bool]
    truncations: dict[str, bool]
    infos: dict[str, dict[str, Any]]
    observer: Observer
    level: Level
    _index: dict[str, int]
    _turns: Turns | None
    _n_actions: int
    _done: bool

    def step(self, action: int | np.integer | None) -> None:
        """Answer the selected AGV's decision and run on to the next decision.

        Args:
            action: an action of the environment's level; None for an agent that is
                already truncated (PettingZoo's convention).
        """
        aec_step(self, action)

    def last(self, observe: bool = True) -> StepResult:
        """Observation, reward since its last step, termination, truncation, info of the agent
        to act now (``AECEnv.last``, without its detour through ``observe``'s checks)."""
        return aec_last(self, observe)

    def observe(self, agent: str) -> Observation:
        """``agent``'s observation now: its view of the plant and its action mask."""
        k = self._index.get(agent)
        if k is None:
            raise ValueError(
                f"unknown agent {agent!r}; agents: {', '.join(self.possible_agents)}"
            )
        return self.observer.observation(k)

    def _truncate(self, plant: Plant) -> None:
        """The horizon is reached: truncate everyone."""
        self._done = True
        self.truncations = dict.fromkeys(self.agents, True)
        self.infos = {agent: info_of(plant) for agent in self.agents}
        self.agent_selection = self.agents[0]

    def _dead_step(self, action: object) -> None:
        """``step`` of an agent already truncated: PettingZoo's ``_was_dead_step``."""
        raise NotImplementedError  # FmsAecEnv: AECEnv._was_dead_step


@mypyc_attr(allow_interpreted_subclasses=True)
class OrderedSteps:
    """``step`` and ``last`` of ``fms.envs.aec.OrderEnforcing``, its first base: PettingZoo's
    order checks, then straight to the environment."""

    _raw: AecSteps
    _has_reset: bool
    _has_updated: bool
    # Whether the environment's step and last are AecSteps' own (not a subclass's override),
    # so that they can be called as functions: set by the wrapper when it wraps.
    _direct: bool

    def step(self, action: int | np.integer | None) -> None:
        """Answer the selected agent's decision (``FmsAecEnv.step``)."""
        if not self._has_reset:
            EnvLogger.error_step_before_reset()
        env = self._raw
        self._has_updated = True
        if not env.agents:
            EnvLogger.warn_step_after_terminated_truncated()
            return
        if self._direct:
            aec_step(env, action)
        else:
            env.step(action)

    def last(self, observe: bool = True) -> StepResult:
        """Observation, reward since its last step, termination, truncation, info of the agent
        to act now."""
        if not self._has_reset:
            raise AttributeError("agent_selection cannot be accessed before reset")
        return aec_last(self._raw, observe) if self._direct else self._raw.last(observe)


@mypyc_attr(allow_interpreted_subclasses=True)
class TurnIterator:
    """``__next__`` of the wrapper's ``agent_iter`` iterator (``fms.envs.aec``), its first
    base: ``AECOrderEnforcingIterator``'s, reading the unwrapped environment directly."""

    env: OrderedSteps
    iters_til_term: int

    def __next__(self) -> str:
        wrapper = self.env
        raw = wrapper._raw
        if not raw.agents or self.iters_til_term <= 0:
            raise StopIteration
        self.iters_til_term -= 1
        assert wrapper._has_updated, "need to call step() or reset() in a loop over `agent_iter`"
        wrapper._has_updated = False
        return raw.agent_selection


# The work of AecSteps.step and .last, as functions: OrderedSteps calls them directly, where a
# call of the method would go through Python's attribute look-up (AecSteps allows
# interpreted subclasses, so mypyc cannot bind the method at compile time).


def aec_step(env: AecSteps, action: int | np.integer | None) -> None:
    """``env.step(action)`` (``AecSteps.step``)."""
    if env._done:
        env._dead_step(action)
        return
    agent = env.agent_selection
    if action.__class__ is int:
        a: int = action
    elif action is None or isinstance(action, bool) or not isinstance(action, np.integer):
        raise ValueError(f"{agent} is not truncated: its action must be an int, not {action!r}")
    else:
        a = int(action)
    if not 0 <= a < env._n_actions:
        raise ValueError(
            f"action {action!r} for {agent} is outside its action space: allowed "
            f"0..{env._n_actions - 1} ({env.level.value} level)"
        )
    turns = env._turns
    assert turns is not None
    selected = turns.step(agent, a)
    if selected is not None:
        env.agent_selection = selected
    else:
        env._truncate(turns.stepper.plant)


def aec_last(env: AecSteps, observe: bool) -> StepResult:
    """``env.last(observe)`` (``AecSteps.last``)."""
    agent = env.agent_selection
    observation: Observation | None = None
    if observe:
        k = env._index.get(agent)
        observation = env.observer.observation(k) if k is not None else env.observe(agent)
    return (
        observation,
        env._cumulative_rewards[agent],
        env.terminations[agent],
        env.truncations[agent],
        env.infos[agent],
    )
