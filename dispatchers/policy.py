"""Any policy over the fleet-dispatch observation, run in process as a dispatcher.

``FleetPolicyDispatcher(policy)`` asks ``policy(observation, mask) -> action`` at every
decision of ``fms.envs.fleet`` (a vehicle is free; a request has opened while vehicles idle
or travel empty) and carries the answer out as ``FleetDispatch-v0`` does, so a policy scores
the same here as in the environment, at the in-process run's speed. ``policy-v0`` is that
dispatcher for a policy named in settings: a Python callable (``policy =
"package.module:function"``) or a Stable-Baselines3 model file (``model = "ppo.zip"``), so
a CleanRL, RLlib or SB3 user scores their own policy with ``fms-bench evaluate`` and
``fms-bench suite`` (docs/fleet-dispatch.md, "Bring your own policy").
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dispatchers.mixed import MIXED_RULES, mixed_rules
from fms.actions import IDLE_TASK
from fms.control import Level
from fms.envs.fleet import FREE, OPENING, Decision, FleetView
from fms.plant import Controller, Plant

Policy = Callable[[np.ndarray, np.ndarray], Any]
"""A policy: (observation float32 vector, boolean action mask) -> action (an int)."""

ACTION_SPACES = ("request", "rule")
"""What a policy's actions mean: request slots, or the rules of ``rules``."""


class FleetPolicyDispatcher:
    """A task-level dispatcher that asks ``policy`` at every fleet-dispatch decision.

    Args:
        policy: observation and mask to action (``Policy``); None until ``set_policy``.
        action_space: ``"request"`` (0 or a request slot) or ``"rule"`` (an index into
            ``rules``), as ``FleetDispatch-v0``'s ``action_space``.
        rules: the rule ids of the ``"rule"`` space (``dispatchers.mixed.MIXED_RULES``).
        openings: decide when a request opens, as the environment's ``openings``.
    """

    level = Level.TASK

    def __init__(
        self,
        policy: Policy | None = None,
        *,
        action_space: str = "request",
        rules: Sequence[str] = MIXED_RULES,
        openings: bool = True,
    ) -> None:
        if action_space not in ACTION_SPACES:
            allowed = ", ".join(repr(a) for a in ACTION_SPACES)
            raise ValueError(f"action_space must be one of {allowed} (got {action_space!r})")
        if not isinstance(openings, bool):
            raise ValueError(f"openings must be true or false (got {openings!r})")
        if isinstance(rules, str) or not all(isinstance(r, str) for r in rules):
            raise ValueError(f"rules must be a list of rule ids (got {rules!r})")
        self.policy = policy
        self.action_space = action_space
        self.rule_ids = tuple(rules)
        self._factories = mixed_rules(self.rule_ids) if action_space == "rule" else ()
        self.openings = openings
        self.plant: Plant | None = None
        self.view: FleetView | None = None
        self._rules: list[Controller] = []
        self.decisions = 0
        if not openings:
            # The plant looks the hook up once: without it, it sends no openings at all.
            self.request_opened = None  # type: ignore[assignment]

    def set_policy(self, policy: Policy) -> None:
        """Decide with ``policy`` from now on."""
        self.policy = policy

    @property
    def n_actions(self) -> int:
        """The size of the policy's action space on the bound plant."""
        if self.action_space == "rule":
            return len(self.rule_ids)
        assert self.view is not None, "bind() first"
        return self.view.n_actions

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """Attach to a new run (and bind the rules of the ``"rule"`` space to it)."""
        self.plant = plant
        self.view = FleetView(plant.scenario, plant.layout)
        self.view.bind(plant)
        self._rules = [factory() for factory in self._factories]
        for rule in self._rules:
            rule.bind(plant, rng)

    def decide(self, agv: int) -> int:
        """The task of a free vehicle: what the policy chooses."""
        view = self.view
        assert view is not None, "bind() first"
        decision = Decision(FREE, agv)
        holders = view.holders(agv)
        mask = view.mask(decision, holders)
        action = self._ask(decision, mask, holders)
        if self.action_space == "rule":
            task = self._rules[action].decide(agv)
            assert isinstance(task, int)
            return task
        holder = view.relieve(decision, action, holders)
        if holder >= 0:
            assert self.plant is not None
            self.plant.divert(holder, None)
        return action if action else IDLE_TASK

    def request_opened(self, request: int) -> None:
        """Offer a request that has just opened, as ``FleetDispatch-v0`` does."""
        view, plant = self.view, self.plant
        assert view is not None and plant is not None, "bind() first"
        candidates = view.candidates(request)
        if self.action_space == "rule":
            if candidates:
                decision = Decision(OPENING, candidates[0], request)
                action = self._ask(decision, view.mask(decision))
                opened = getattr(self._rules[action], "request_opened", None)
                if opened is not None:
                    opened(request)
            return
        since = plant.request_since
        for agv in candidates:
            if since[request] < 0.0 or not plant.divertible(agv):
                continue
            decision = Decision(OPENING, agv, request)
            action = self._ask(decision, view.mask(decision))
            view.apply_opening(decision, action)
            if action == request + 1:
                return

    def _ask(
        self, decision: Decision, mask: list[bool], holders: list[int] | None = None
    ) -> int:
        view = self.view
        assert view is not None, "bind() first"
        if self.policy is None:
            raise ValueError(f"{type(self).__name__} has no policy to decide with")
        observation = view.observation(decision, mask, holders)
        actions = [True] * len(self.rule_ids) if self.action_space == "rule" else mask
        answer = self.policy(observation, np.array(actions, dtype=bool))
        try:
            action = int(answer)
        except (TypeError, ValueError):
            raise ValueError(f"the policy answered {answer!r}, not an action (an int)") from None
        if not (0 <= action < len(actions) and actions[action]):
            allowed = [j for j, ok in enumerate(actions) if ok]
            raise ValueError(
                f"the policy answered action {action}, which the mask rules out "
                f"(allowed: {allowed})"
            )
        self.decisions += 1
        return action

    def stats(self) -> dict[str, int]:
        """The run's decisions and diversions (``summary.json``'s ``dispatcher_stats``)."""
        plant = self.plant
        return {
            "decisions": self.decisions,
            "diversions": plant.diversions if plant is not None else 0,
        }


def import_policy(name: str) -> Policy:
    """The callable ``"package.module:attribute"`` or ``"path/to/file.py:attribute"`` names.

    Raises:
        ValueError: one line naming ``name`` and what is wrong with it.
    """
    module_name, colon, attribute = name.rpartition(":")
    if not colon or not module_name or not attribute:
        raise ValueError(
            f"policy {name!r} is not of the form 'package.module:function' or "
            "'file.py:function'"
        )
    try:
        if module_name.endswith(".py"):
            target: Any = _module_from_file(Path(module_name))
        else:
            target = importlib.import_module(module_name)
        for part in attribute.split("."):
            target = getattr(target, part)
    except (ImportError, AttributeError) as error:
        raise ValueError(f"policy {name!r} cannot be loaded: {error}") from None
    except Exception as error:  # the user's module raised while it was imported
        raise ValueError(
            f"policy {name!r}: importing it raised {type(error).__name__}: {error}"
        ) from None
    if not callable(target):
        raise ValueError(f"policy {name!r} is not callable")
    return target


def _module_from_file(path: Path) -> Any:
    if not path.is_file():
        raise ImportError(f"{path}: no such file")
    spec = importlib.util.spec_from_file_location(f"fms_policy_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def sb3_policy(path: str | Path, algorithm: str = "MaskablePPO") -> Policy:
    """A Stable-Baselines3 model file as a deterministic policy.

    ``MaskablePPO`` (sb3-contrib) models are asked with the mask; any other algorithm of
    ``stable_baselines3`` (``"PPO"``, ``"DQN"``, ...) without it, and an answer the mask
    rules out is refused by the dispatcher. SB3 files are pickles: load only files you trust.

    The model is loaded at the first decision (so a sweep's parent process never starts
    torch before it forks its workers).

    Raises:
        ValueError: the file is missing; at the first decision, the library or the
            algorithm is not installed.
    """
    file = Path(path)
    if not file.is_file():
        raise ValueError(f"model {str(path)!r}: no such file")
    masked = algorithm == "MaskablePPO"
    loaded: list[Any] = []

    def load() -> Any:
        try:
            if masked:
                from sb3_contrib import MaskablePPO

                return MaskablePPO.load(file, device="cpu")
            module = importlib.import_module("stable_baselines3")
            return getattr(module, algorithm).load(file, device="cpu")
        except ImportError:
            raise ValueError(
                f"model {str(path)!r}: Stable-Baselines3 is not installed "
                "(pip install torch==2.13.0, then pip install 'fms-bench[deep]')"
            ) from None
        except AttributeError:
            raise ValueError(
                f"algorithm {algorithm!r} is not one of stable_baselines3's"
            ) from None

    def policy(observation: np.ndarray, mask: np.ndarray) -> int:
        # Loaded at the first decision, in the process that runs it: torch started in a
        # parent process does not survive the fork of a sweep's worker processes.
        if not loaded:
            loaded.append(load())
        model = loaded[0]
        if masked:
            action, _ = model.predict(observation, action_masks=mask, deterministic=True)
        else:
            action, _ = model.predict(observation, deterministic=True)
        return int(action)

    return policy


def policy_dispatcher(
    *,
    policy: str = "",
    model: str = "",
    algorithm: str = "MaskablePPO",
    action_space: str = "request",
    rules: Sequence[str] = MIXED_RULES,
    openings: bool = True,
) -> FleetPolicyDispatcher:
    """``policy-v0``: a policy named in settings, run as a dispatcher.

    Args:
        policy: ``"package.module:function"`` or ``"file.py:function"``, a callable
            (observation, mask) -> action.
        model: or a Stable-Baselines3 model file (``sb3_policy``).
        algorithm: the SB3 class that saved ``model``.
        action_space: as ``FleetPolicyDispatcher``.
        rules: as ``FleetPolicyDispatcher``.
        openings: as ``FleetPolicyDispatcher``.
    """
    if bool(policy) == bool(model):
        raise ValueError(
            "policy-v0 needs exactly one of policy = 'package.module:function' or "
            "model = 'file.zip'"
        )
    chosen = import_policy(policy) if policy else sb3_policy(model, algorithm)
    return FleetPolicyDispatcher(
        chosen, action_space=action_space, rules=rules, openings=openings
    )
