"""The plant as a PettingZoo AEC environment: the AGVs are the agents, one decision at a time.

``agent_iter()`` follows the simulation's decision epochs (the paper's tau_continue scheme):
the agent selected is the AGV whose last action has just ended, and ``step(action)`` answers its
decision and runs the simulation on to the next one, through ``fms.run.Stepper`` (no threads).
"""

from __future__ import annotations

import copy
import os
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from pettingzoo import AECEnv
from pettingzoo.utils import wrappers
from pettingzoo.utils.env_logger import EnvLogger
from pettingzoo.utils.wrappers.order_enforcing import (
    AECOrderEnforcingIterable,
    AECOrderEnforcingIterator,
)

from fms.control import Level
from fms.envs.aec_turns import AecSteps, Observation, OrderedSteps, TurnIterator, Turns
from fms.envs.core import (
    DEFAULT_HORIZON_S,
    RENDER_MODES,
    Observer,
    ansi_text,
    check_horizon,
    check_kwargs,
    check_render_mode,
    check_seed,
    episode_seed,
    info_of,
    resolve_level,
    resolve_scenario,
    rgb_frame,
)
from fms.layout import Layout, load_layout
from fms.plant import Plant
from fms.run import RunResult, Stepper
from fms.scenario import Scenario


class FmsAecEnv(AecSteps, AECEnv[str, Observation, int]):
    """The AGV plant as a PettingZoo AEC environment (use ``aec_env`` for the wrapped one).

    Agents are ``"agv_0"`` .. ``"agv_{n-1}"``. At ``level="task"`` an action is one of Root's
    children (``fms.actions``): 0 idle, i DMi, n + i DAi, carried out by the plant's router by
    shortest path; at ``level="primitive"`` one primitive: 0 left, 1 forward, 2 right,
    3 unload, 4 idle, 4 + i load an item of type i (part i at Load, the assembly at Pi: load
    is typed by part). Observations are dicts with the observation vector and the action mask
    (``fms.envs.core.Observer`` documents both); actions outside the mask are carried out as
    the plant defines them (a failed load or unload costs the failure reward).

    Rewards are the scenario's (``[reward]``): every agent's reward accrues as its primitive
    actions complete, so the reward ``last()`` returns is what that AGV earned since its last
    decision. ``infos`` carry ``time_s``, ``assemblies_delivered`` and ``throughput_per_min``
    (since the start); an agent's info is refreshed whenever it is selected, and everyone's at
    the horizon, where every agent is truncated. Nothing terminates: the plant runs on.

    Args:
        scenario: a built-in scenario name, a path to a scenario TOML file, or a ``Scenario``.
        level: ``"task"`` or ``"primitive"``.
        horizon_s: simulated seconds per episode.
        render_mode: None, ``"ansi"`` (text) or ``"rgb_array"`` (a drawing of the plant).
        count_cap: cap of the warehouse counts in the observation.
        layout: the scenario's layout if already loaded.
        debug: check the plant's invariants after every simulation event (slow).

    Attributes:
        scenario: the plant's scenario.
        layout: its layout.
        level: the action level.
        horizon_s: the episode length.
        observer: builds observations and masks; ``observer.observation_fields`` names the
            entries of the observation vector.
        episode_seed: the plant seed of the current episode: ``fms-bench run --seed`` with it
            (and the same scenario and horizon) runs on the same arrivals.
        plant: the current episode's plant (public state, for inspection and for binding a
            dispatcher to it).
    """

    metadata: dict[str, Any] = {  # noqa: RUF012  (PettingZoo's convention: a class attribute)
        "name": "fms_agv_v0",
        "render_modes": list(RENDER_MODES),
        "is_parallelizable": False,
        "render_fps": 4,
    }

    def __init__(
        self,
        *,
        scenario: Scenario | str | os.PathLike[str] = "paper",
        level: Level | str = "task",
        horizon_s: float = DEFAULT_HORIZON_S,
        render_mode: str | None = None,
        count_cap: int = 9,
        layout: Layout | None = None,
        debug: bool = False,
        **unknown: Any,
    ) -> None:
        check_kwargs(type(self), unknown)
        super().__init__()
        self.scenario = resolve_scenario(scenario)
        self.level = resolve_level(level)
        self.horizon_s = check_horizon(horizon_s)
        self.render_mode = check_render_mode(render_mode)
        self.layout = layout if layout is not None else load_layout(self.scenario.layout)
        self.debug = debug
        self.observer = Observer(self.scenario, self.layout, level=self.level, count_cap=count_cap)
        self.possible_agents = [f"agv_{k}" for k in range(self.scenario.agvs.count)]
        self._index = {name: k for k, name in enumerate(self.possible_agents)}
        # One space object per agent, so that seeding one agent's space leaves the others be.
        self.observation_spaces = {
            agent: copy.deepcopy(self.observer.observation_space) for agent in self.possible_agents
        }
        self.action_spaces = {
            agent: copy.deepcopy(self.observer.action_space) for agent in self.possible_agents
        }
        self.state_space = self.observer.state_space
        self.agents: list[str] = []
        self._np_random: np.random.Generator | None = None
        self.episode_seed: int | None = None
        self._stepper: Stepper | None = None
        self._turns: Turns | None = None
        self._n_actions = self.observer.n_actions
        self._done = False

    # ------------------------------------------------------------------ spaces

    def observation_space(self, agent: str) -> Any:
        """The observation space of ``agent`` (the same object every call)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> Any:
        """The action space of ``agent``: Discrete(1 + 2n) tasks or Discrete(5 + n) primitives."""
        return self.action_spaces[agent]

    @property
    def plant(self) -> Plant:
        """The current episode's plant."""
        if self._stepper is None:
            raise RuntimeError("reset() the environment first")
        return self._stepper.plant

    # ------------------------------------------------------------------ episode

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """Start an episode: a fresh plant at time 0, seeded as ``fms-bench run --seed``.

        Args:
            seed: the plant's seed. Without one, the plant seed is drawn from the
                environment's generator, itself seeded by the last seed given (or by fresh
                entropy if none was ever given), so an episode sequence is reproducible.
            options: accepted for the API's sake; no options are defined.
        """
        seed = check_seed(seed)
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
            self.episode_seed = seed
        else:
            if self._np_random is None:
                self._np_random, _ = seeding.np_random()
            self.episode_seed = episode_seed(self._np_random)
        stepper = self._stepper = Stepper(
            self.scenario,
            seed=self.episode_seed,
            horizon_s=self.horizon_s,
            level=self.level,
            layout=self.layout,
            debug=self.debug,
        )
        self.observer.bind(stepper.plant)
        self.agents = self.possible_agents[:]
        self.rewards = dict.fromkeys(self.agents, 0.0)
        self._cumulative_rewards = dict.fromkeys(self.agents, 0.0)
        self.terminations = dict.fromkeys(self.agents, False)
        self.truncations = dict.fromkeys(self.agents, False)
        self.infos = {agent: info_of(stepper.plant) for agent in self.agents}
        self._skip_agent_selection = None
        self._done = False
        self._turns = Turns(
            stepper, self.possible_agents, self.rewards, self._cumulative_rewards, self.infos
        )
        if (agent := self._turns.first()) is not None:
            self.agent_selection = agent
        else:
            self._truncate(stepper.plant)

    def _dead_step(self, action: object) -> None:
        """``step`` of an agent already truncated (``AecSteps.step``): PettingZoo's own."""
        self._was_dead_step(action)

    def state(self) -> np.ndarray:
        """The global state (``observer.state_fields``), for centralised training."""
        return self.observer.state()

    def result(self) -> RunResult:
        """The episode's run figures, as ``fms.run.simulate`` reports them."""
        if self._stepper is None:
            raise RuntimeError("reset() the environment first")
        return self._stepper.result()

    # ------------------------------------------------------------------ views

    def render(self) -> str | np.ndarray | None:
        """The plant now: text (``"ansi"``) or an RGB array (``"rgb_array"``)."""
        if self.render_mode is None:
            return None
        if self.render_mode == "ansi":
            names = dict(enumerate(self.possible_agents))
            return ansi_text(self.observer, self.plant, names)
        return rgb_frame(self.observer, self.plant)

    def close(self) -> None:
        """Nothing to release: a frame's figure is dropped once drawn."""


def raw_env(**kwargs: Any) -> FmsAecEnv:
    """The unwrapped AEC environment; ``kwargs`` as ``FmsAecEnv``."""
    return FmsAecEnv(**kwargs)


class OrderEnforcing(OrderedSteps, wrappers.OrderEnforcingWrapper[str, Observation, int]):
    """PettingZoo's ``OrderEnforcingWrapper`` with its hot paths made direct.

    The same checks (``reset`` before anything else, one ``step`` per ``agent_iter`` item, a
    warning for a ``step`` after every agent is done), but ``agent_iter``, ``last``, ``step``
    and the attributes read at every step go straight to the environment rather than through
    ``__getattr__``, which otherwise costs a good part of the plant's own step; ``last`` and
    ``step`` are compiled (``fms.envs.aec_turns.OrderedSteps``).

    Args:
        env: the environment to wrap.
    """

    def __init__(self, env: FmsAecEnv) -> None:
        super().__init__(env)
        self._raw = env
        # A subclass's own step or last is called as a method; AecSteps' as a function.
        kind = type(env)
        self._direct = kind.step is AecSteps.step and kind.last is AecSteps.last

    def _live(self, name: str) -> AecSteps:
        if not self._has_reset:
            raise AttributeError(f"{name} cannot be accessed before reset")
        return self._raw

    @property
    def agents(self) -> list[str]:
        """The agents still in the episode."""
        return self._live("agents").agents

    @property
    def agent_selection(self) -> str:
        """The agent to act now."""
        return self._live("agent_selection").agent_selection

    @property
    def rewards(self) -> dict[str, float]:
        """Each agent's reward from the last step."""
        return self._live("rewards").rewards

    @property
    def terminations(self) -> dict[str, bool]:
        """Whether each agent has terminated (never: the plant runs on)."""
        return self._live("terminations").terminations

    @property
    def truncations(self) -> dict[str, bool]:
        """Whether each agent has been truncated (all at the horizon)."""
        return self._live("truncations").truncations

    @property
    def infos(self) -> dict[str, dict[str, Any]]:
        """Each agent's info: time, deliveries, throughput."""
        return self._live("infos").infos

    @property
    def _cumulative_rewards(self) -> dict[str, float]:
        return self._live("_cumulative_rewards")._cumulative_rewards

    def agent_iter(self, max_iter: int = 2**63) -> _Iterable:
        """Yields the agent to act, once per ``step`` (see ``AECEnv.agent_iter``)."""
        if not self._has_reset:
            EnvLogger.error_agent_iter_before_reset()
        return _Iterable(self, max_iter)


class _Iterable(AECOrderEnforcingIterable[str, Observation, int]):
    def __iter__(self) -> _Iterator:
        return _Iterator(self.env, self.max_iter)


class _Iterator(TurnIterator, AECOrderEnforcingIterator[str, Observation, int]):
    """``AECOrderEnforcingIterator`` reading the unwrapped environment directly (its
    ``__next__`` compiled: ``fms.envs.aec_turns.TurnIterator``)."""


def aec_env(**kwargs: Any) -> AECEnv[str, Observation, int]:
    """The AEC environment wrapped as PettingZoo's own are (PettingZoo's ``env()``).

    The wrapper (``OrderEnforcing``) checks that the API is called in order: ``reset`` first,
    one ``step`` per ``agent_iter`` item. The environment itself rejects an action outside
    the action space with a ``ValueError`` naming the allowed range (what PettingZoo's
    ``AssertOutOfBoundsWrapper`` would assert). ``kwargs`` as ``FmsAecEnv``: ``scenario``,
    ``level``, ``horizon_s``, ``render_mode``, ``count_cap``, ``layout``, ``debug``.
    """
    return OrderEnforcing(raw_env(**kwargs))
