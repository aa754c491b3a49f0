"""The fleet-dispatch environment, registered as ``FleetDispatch-v0``.

One central dispatcher decides for the whole fleet at the plant's own events
(``fms.envs.fleet`` defines the decisions, actions, masks and observation):
``gymnasium.make("fms.envs:FleetDispatch-v0", scenario="paper-fleet")``. Two action spaces:

* ``action_space="request"`` (the default): 0, or one of the K = 2n request slots;
* ``action_space="rule"``: one of ``rules`` (task-level controllers such as the registered
  dispatching rules, ``dispatchers.mixed.mixed_rules()``) decides this decision, the "mixed
  rule" formulation; a policy that always picks one rule is that rule.

The reward is the progress of the scenario's score (docs/fleet-dispatch.md): with the
served-mix throughput score, the demanded-mix deliveries of the measured window made since
the last decision (``fms.metrics.WindowMeasures.mix_count``), so an episode's rewards add up
to the score times the measured minutes; with the flow-time score, minus the part-seconds
spent in the system over the window since the last decision, over the scenario's flow-time
bound, so they add up to minus the score times the window's arrivals over the bound.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any, SupportsFloat

import gymnasium
import numpy as np

from fms.actions import task_name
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
    resolve_scenario,
    rgb_frame,
)
from fms.envs.fleet import FREE, OPENING, Decision, FleetView
from fms.layout import Layout, load_layout
from fms.metrics import flow_time_bound, summarize, window_measures
from fms.plant import Controller, Plant
from fms.run import RunResult, Stepper
from fms.scenario import Scenario, check_layout

ACTION_SPACES = ("request", "rule")
"""The action spaces of ``FleetDispatchEnv``."""

MASKED_ACTIONS = ("idle", "raise")
"""What ``FleetDispatchEnv`` does with an action its mask rules out."""

RuleFactory = Callable[[], Controller]
"""What ``rules`` holds: a callable that builds a fresh task-level controller."""


class ScoreProgress:
    """The scenario's score so far, as a potential: rewards are its differences.

    Args:
        plant: the episode's plant.
        horizon_s: the episode's horizon (a warm-up not shorter than it is not measured,
            as in ``fms.metrics.summarize``).
    """

    def __init__(self, plant: Plant, horizon_s: float) -> None:
        scenario = plant.scenario
        self.plant = plant
        warmup = scenario.metrics.warmup_s
        self.warmup_s = warmup if warmup < horizon_s else 0.0
        self.throughput = scenario.metrics.score == "throughput"
        self.bound_s = flow_time_bound(scenario, plant.layout, window=(self.warmup_s, horizon_s))
        self.value = 0.0
        self._key: tuple[int, ...] = ()
        self._mix = 0.0

    def potential(self) -> float:
        """The score's progress now: demanded-mix deliveries, or minus the window's
        part-seconds over the flow-time bound (0 before the window starts)."""
        plant = self.plant
        if self.warmup_s > 0.0 and plant.at_warmup is None:
            return 0.0
        if self.throughput:
            # The counts it is made of move only with a level change, a delivery or an
            # arrival: most decisions reuse the last value.
            key = (
                plant.levels_version,
                plant.assemblies_delivered,
                plant.parts_arrived,
                plant.parts_rejected,
            )
            if key != self._key:
                self._key = key
                self._mix = window_measures(plant, warmup_s=self.warmup_s).mix_count()
            return self._mix
        start = plant.at_warmup.in_system_integral if plant.at_warmup is not None else 0.0
        if self.warmup_s == 0.0:
            start = 0.0
        return -(plant.in_system_integral() - start) / self.bound_s

    def reward(self) -> float:
        """The progress since the last call."""
        now = self.potential()
        reward, self.value = now - self.value, now
        return reward


class FleetDispatchEnv(gymnasium.Env[np.ndarray, np.int64]):
    """The plant's fleet, dispatched centrally, as a Gymnasium environment.

    ``step`` answers the current decision (``decision``), runs the plant to the next one and
    returns the reward earned meanwhile; ``terminated`` is always False (the plant runs on),
    ``truncated`` True at ``horizon_s``. ``action_masks()`` is the current mask (the method
    sb3-contrib's MaskablePPO calls); the observation carries the request slots' part of it
    too (the ``available`` columns). An action the mask rules out is carried out as 0
    (``masked_actions``).

    Args:
        scenario: a built-in scenario name, a path to a scenario TOML file, or a ``Scenario``
            (any plant scenario: the paper's, the suite's, a user's layout).
        horizon_s: simulated seconds per episode.
        action_space: one of ``ACTION_SPACES``.
        rules: with ``action_space="rule"``, the rules to choose from, as factories of
            task-level controllers (``dispatchers.mixed.mixed_rules()`` gives the registered
            rules').
        openings: also decide when a request opens while vehicles idle or travel empty
            (reassignment, ``fms.envs.fleet.OPENING``); False: only when a vehicle is free.
        masked_actions: what an action the mask rules out does: ``"idle"`` (the default)
            carries it out as 0 and says so in ``info["masked_action"]``; ``"raise"``
            raises ``ValueError``.
        render_mode: None, ``"ansi"`` or ``"rgb_array"``.
        layout: the scenario's layout if already loaded.
        debug: check the plant's invariants after every simulation event (slow).
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 4}  # noqa: RUF012

    def __init__(
        self,
        *,
        scenario: Scenario | str | os.PathLike[str] = "paper-fleet",
        horizon_s: float = DEFAULT_HORIZON_S,
        action_space: str = "request",
        rules: Sequence[RuleFactory] = (),
        openings: bool = True,
        masked_actions: str = "idle",
        render_mode: str | None = None,
        layout: Layout | None = None,
        debug: bool = False,
        **unknown: Any,
    ) -> None:
        check_kwargs(type(self), unknown)
        self.scenario = resolve_scenario(scenario)
        self.horizon_s = check_horizon(horizon_s)
        if action_space not in ACTION_SPACES:
            allowed = ", ".join(repr(a) for a in ACTION_SPACES)
            raise ValueError(f"action_space must be one of {allowed} (got {action_space!r})")
        self.mode = action_space
        if action_space == "rule":
            if not rules or not all(callable(rule) for rule in rules):
                raise ValueError(
                    "action_space='rule' needs rules: factories of task-level controllers, "
                    "e.g. dispatchers.mixed.mixed_rules()"
                )
        elif rules:
            raise ValueError("rules are the actions of action_space='rule' only")
        if not isinstance(openings, bool):
            raise ValueError(f"openings must be True or False (got {openings!r})")
        if masked_actions not in MASKED_ACTIONS:
            allowed = ", ".join(repr(a) for a in MASKED_ACTIONS)
            raise ValueError(f"masked_actions must be one of {allowed} (got {masked_actions!r})")
        self.masked_actions = masked_actions
        self.masked_taken = 0
        """Actions the mask ruled out, carried out as 0, since the environment was made."""
        self.rule_factories = tuple(rules)
        self.openings = openings
        self.render_mode = check_render_mode(render_mode)
        self.layout = layout if layout is not None else load_layout(self.scenario.layout)
        check_layout(self.scenario, self.layout, source=f"scenario {self.scenario.name!r}")
        self.debug = debug
        self.view = FleetView(self.scenario, self.layout)
        n_actions = len(rules) if action_space == "rule" else self.view.n_actions
        self.n_actions = n_actions
        self.observation_space = gymnasium.spaces.Box(0.0, 1.0, (self.view.size,), np.float32)
        self.action_space = gymnasium.spaces.Discrete(n_actions)
        self.episode_seed: int | None = None
        self.decision: Decision | None = None
        """The decision the next ``step`` answers; None once the episode is over."""
        self._stepper: Stepper | None = None
        self._score: ScoreProgress | None = None
        self._rules: list[Controller] = []
        self._mask: list[bool] = []
        self._holders: list[int] | None = None
        self._offer: list[int] = []
        self._offer_request = -1

    @property
    def plant(self) -> Plant:
        """The current episode's plant."""
        if self._stepper is None:
            raise RuntimeError("reset() the environment first")
        return self._stepper.plant

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: a fresh plant at time 0, seeded as ``fms-bench run --seed``."""
        seed = check_seed(seed)
        super().reset(seed=seed)
        self.episode_seed = seed if seed is not None else episode_seed(self.np_random)
        stepper = self._stepper = Stepper(
            self.scenario,
            seed=self.episode_seed,
            horizon_s=self.horizon_s,
            level=Level.TASK,
            layout=self.layout,
            debug=self.debug,
            openings=self.openings,
        )
        plant = stepper.plant
        self.view.bind(plant)
        self._score = ScoreProgress(plant, self.horizon_s)
        # The rules share the run's dispatcher stream, as the one rule of a run has it.
        self._rules = [factory() for factory in self.rule_factories]
        for rule in self._rules:
            rule.bind(plant, plant.streams.dispatcher)
        self._offer, self._offer_request = [], -1
        self.decision = self._next_decision()
        return self._observation(), self._info()

    def step(
        self, action: np.int64 | int
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Answer the current decision and run the plant to the next one (or the horizon)."""
        stepper, decision = self._stepper, self.decision
        if stepper is None:
            raise RuntimeError("reset() the environment before step()")
        if decision is None:
            raise RuntimeError("the episode is over (truncated at the horizon): reset() first")
        if isinstance(action, bool) or not isinstance(action, int | np.integer):
            raise ValueError(f"an action is an int in 0..{self.n_actions - 1}, not {action!r}")
        a = int(action)
        if not 0 <= a < self.n_actions:
            raise ValueError(f"action {a} is outside the action space 0..{self.n_actions - 1}")
        masked = not self._action_mask()[a]
        if masked:
            if self.masked_actions == "raise":
                raise ValueError(
                    f"action {a} is not allowed at this decision (allowed: "
                    f"{[j for j, ok in enumerate(self._action_mask()) if ok]})"
                )
            # Carried out as 0 (idle, or keep on), which is always allowed: an unmasked
            # sampler (Gymnasium's env checker, a plain PPO) still runs the plant.
            a = 0
            self.masked_taken += 1
        if self.mode == "request":
            self._answer_request(stepper, decision, a)
        else:
            self._answer_rule(stepper, decision, a)
        self.decision = self._next_decision()
        assert self._score is not None
        reward = self._score.reward()
        info = self._info()
        info["masked_action"] = masked
        if self.decision is None:
            # The episode's score, as summary.json would give it (the training curves).
            info["episode_score"] = summarize(stepper.plant, horizon_s=self.horizon_s)["score"]
        return self._observation(), reward, False, self.decision is None, info

    def action_masks(self) -> np.ndarray:
        """The current action mask as booleans (sb3-contrib's MaskablePPO convention)."""
        return np.array(self._action_mask(), dtype=bool)

    def result(self) -> RunResult:
        """The episode's run figures, as ``fms.run.simulate`` reports them."""
        if self._stepper is None:
            raise RuntimeError("reset() the environment first")
        return self._stepper.result()

    def render(self) -> str | np.ndarray | None:
        """The plant now: text (``"ansi"``) or an RGB array (``"rgb_array"``)."""
        if self.render_mode is None:
            return None
        plant = self.plant
        observer = Observer(self.scenario, self.layout, level=Level.TASK, count_cap=9)
        observer.bind(plant)
        if self.render_mode == "ansi":
            names = {k: f"agv_{k}" for k in range(plant.n_agvs)}
            text = ansi_text(observer, plant, names)
            decision = self.decision
            if decision is not None:
                what = (
                    "free"
                    if decision.kind == FREE
                    else (f"{task_name(decision.request + 1, plant.n_types)} opened")
                )
                text += f"  deciding: agv_{decision.agv} ({what})\n"
            return text
        return rgb_frame(observer, plant)

    # ------------------------------------------------------------------ decisions

    def _next_decision(self) -> Decision | None:
        stepper = self._stepper
        assert stepper is not None
        plant = stepper.plant
        since = plant.request_since
        while True:
            request = self._offer_request
            while self._offer:
                # The opening's offer, vehicle by vehicle, until one takes the request.
                offered = self._offer.pop(0)
                if since[request] >= 0.0 and plant.divertible(offered):
                    decision = Decision(OPENING, offered, request)
                    self._mask = self._decision_mask(decision)
                    return decision
            agv = stepper.next_agent()
            if agv is None:
                self._mask = [True] * self.n_actions
                return None
            if agv >= 0:
                decision = Decision(FREE, agv)
                self._mask = self._decision_mask(decision)
                return decision
            request = stepper.openings.popleft()
            if since[request] < 0.0:
                continue  # taken in between, as the plant's own delivery would skip it
            offer = self.view.candidates(request)
            # In the rule space one decision per opening: the chosen rule's own
            # request_opened picks the vehicle, so it is asked of the nearest candidate.
            self._offer = offer[:1] if self.mode == "rule" else offer
            self._offer_request = request

    def _decision_mask(self, decision: Decision) -> list[bool]:
        # The take-overs a free vehicle may make, found once for its mask, observation and
        # answer.
        self._holders = None if decision.kind == OPENING else self.view.holders(decision.agv)
        return self.view.mask(decision, self._holders)

    def _action_mask(self) -> list[bool]:
        if self.mode == "rule":
            return [True] * self.n_actions
        return self._mask

    def _answer_request(self, stepper: Stepper, decision: Decision, action: int) -> None:
        if decision.kind == OPENING:
            self.view.apply_opening(decision, action)
            if action == decision.request + 1:
                self._offer = []  # taken: the opening is answered
            return
        holder = self.view.relieve(decision, action, self._holders)
        plant = stepper.plant
        stepper.act(action, then=(lambda: plant.divert(holder, None)) if holder >= 0 else None)

    def _answer_rule(self, stepper: Stepper, decision: Decision, action: int) -> None:
        rule = self._rules[action]
        plant = stepper.plant
        if decision.kind == OPENING:
            opened = getattr(rule, "request_opened", None)
            if opened is not None:
                opened(decision.request)
            self._offer = []
            return
        diverted: list[tuple[int, int | None]] = []
        # A rule diverting another vehicle inside decide (MOD STTF's take-over) diverts it
        # before it answers; replayed after the answer is scheduled, the diversion keeps the
        # order of the in-process run (fms.run.Stepper.act).
        plant.held_diversions = diverted
        try:
            task = rule.decide(decision.agv)
        finally:
            plant.held_diversions = None
        if not isinstance(task, int):
            raise TypeError(f"rule {type(rule).__name__} answered {task!r}, not a task code")

        def replay() -> None:
            for agv, target in diverted:
                plant.divert(agv, target)

        stepper.act(task, then=replay if diverted else None)

    # ------------------------------------------------------------------ views

    def _observation(self) -> np.ndarray:
        decision = self.decision
        if decision is None:
            return np.zeros(self.view.size, dtype=np.float32)
        return self.view.observation(decision, self._mask, self._holders)

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = dict(info_of(self.plant))
        decision = self.decision
        info["decision"] = (
            "done" if decision is None else ("free" if decision.kind == FREE else "opening")
        )
        info["agv"] = -1 if decision is None else decision.agv
        return info
