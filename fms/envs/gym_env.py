"""The one-AGV plant as a Gymnasium environment, registered as ``AGV-v0``.

``gymnasium.make("fms.envs:AGV-v0", scenario="paper")`` works with nothing imported first:
Gymnasium imports ``fms.envs``, whose import registers the id.
"""

from __future__ import annotations

import os
from typing import Any, SupportsFloat

import gymnasium
import numpy as np

from fms.control import Level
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
    one_agv,
    resolve_level,
    resolve_scenario,
    rgb_frame,
)
from fms.layout import Layout, load_layout
from fms.plant import Plant
from fms.run import RunResult, Stepper
from fms.scenario import Scenario

Observation = dict[str, np.ndarray]
"""An observation: ``{"observation": int64 vector, "action_mask": int8 vector}``."""


class AgvEnv(gymnasium.Env[Observation, np.int64]):
    """One AGV in the plant, as a Gymnasium environment.

    A scenario with several AGVs is cut to its first (``fms.envs.core.one_agv``; the scenario
    is renamed ``<name>-1agv``). Actions, observations, masks and rewards are those of the AEC
    environment (``fms.envs.aec.FmsAecEnv``) for its only agent: ``step`` answers the AGV's
    decision, runs the plant to its next decision and returns the reward it earned meanwhile.
    ``terminated`` is always False (the plant runs on); ``truncated`` is True at ``horizon_s``.
    ``action_masks()`` returns the current mask (the method MaskablePPO of sb3-contrib calls).

    Args:
        scenario: a built-in scenario name, a path to a scenario TOML file, or a ``Scenario``.
        level: ``"task"`` or ``"primitive"``.
        horizon_s: simulated seconds per episode.
        render_mode: None, ``"ansi"`` or ``"rgb_array"``.
        count_cap: cap of the warehouse counts in the observation.
        layout: the scenario's layout if already loaded.
        debug: check the plant's invariants after every simulation event (slow).
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 4}  # noqa: RUF012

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
        self.scenario = one_agv(resolve_scenario(scenario))
        self.level = resolve_level(level)
        self.horizon_s = check_horizon(horizon_s)
        self.render_mode = check_render_mode(render_mode)
        self.layout = layout if layout is not None else load_layout(self.scenario.layout)
        self.debug = debug
        self.observer = Observer(self.scenario, self.layout, level=self.level, count_cap=count_cap)
        self.observation_space = self.observer.observation_space  # type: ignore[assignment]
        self.action_space = self.observer.action_space
        self.episode_seed: int | None = None
        self._stepper: Stepper | None = None
        self._seen_reward = 0.0
        self._truncated = False

    @property
    def plant(self) -> Plant:
        """The current episode's plant."""
        if self._stepper is None:
            raise RuntimeError("reset() the environment first")
        return self._stepper.plant

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        """Start an episode: a fresh plant at time 0, seeded as ``fms-bench run --seed``.

        Args:
            seed: the plant's seed; without one it is drawn from ``np_random``.
            options: accepted for the API's sake; no options are defined.
        """
        seed = check_seed(seed)
        super().reset(seed=seed)
        self.episode_seed = seed if seed is not None else episode_seed(self.np_random)
        stepper = self._stepper = Stepper(
            self.scenario,
            seed=self.episode_seed,
            horizon_s=self.horizon_s,
            level=self.level,
            layout=self.layout,
            debug=self.debug,
        )
        self.observer.bind(stepper.plant)
        self._seen_reward = 0.0
        self._truncated = stepper.next_agent() is None
        return self.observer.observation(0), info_of(stepper.plant)

    def step(
        self, action: np.int64 | int
    ) -> tuple[Observation, SupportsFloat, bool, bool, dict[str, Any]]:
        """Answer the AGV's decision and run the plant to its next decision (or the horizon)."""
        stepper = self._stepper
        if stepper is None:
            raise RuntimeError("reset() the environment before step()")
        if isinstance(action, bool) or not isinstance(action, int | np.integer):
            raise ValueError(
                f"an action is an int in 0..{self.observer.n_actions - 1}, not {action!r}"
            )
        a = int(action)
        if not 0 <= a < self.observer.n_actions:
            raise ValueError(
                f"action {a} is outside the action space: allowed "
                f"0..{self.observer.n_actions - 1} ({self.level.value} level)"
            )
        if self._truncated:
            raise RuntimeError("the episode is over (truncated at the horizon): reset() first")
        stepper.act(a)
        truncated = self._truncated = stepper.next_agent() is None
        total = stepper.plant.reward_total[0]
        reward = total - self._seen_reward
        self._seen_reward = total
        return self.observer.observation(0), reward, False, truncated, info_of(stepper.plant)

    def action_masks(self) -> np.ndarray:
        """The current action mask as booleans (sb3-contrib's MaskablePPO convention)."""
        return np.array(self.observer.mask_values(0), dtype=bool)

    def result(self) -> RunResult:
        """The episode's run figures, as ``fms.run.simulate`` reports them."""
        if self._stepper is None:
            raise RuntimeError("reset() the environment first")
        return self._stepper.result()

    def render(self) -> str | np.ndarray | None:
        """The plant now: text (``"ansi"``) or an RGB array (``"rgb_array"``)."""
        if self.render_mode is None:
            return None
        if self.render_mode == "ansi":
            return ansi_text(self.observer, self.plant, {0: "agv_0"})
        return rgb_frame(self.observer, self.plant)
