"""The deep-RL baselines: MaskablePPO on ``FleetDispatch-v0``, as ``ppo-v0`` and ``ppo-rule-v0``.

``ppo-v0`` chooses a request slot at each decision, ``ppo-rule-v0`` one of the mixed rules
(``dispatchers.mixed``). ``fms-bench train --dispatcher ppo --steps N`` trains one per
scenario and seed with sb3-contrib's MaskablePPO (``pip install torch==2.13.0``, then
``pip install '.[deep]'``), ``steps`` decisions in all; the hyperparameters are the settings
``learners/data/ppo.toml`` gives (docs/fleet-dispatch.md, "Deep-RL baselines").

The trained policy network is saved as a learners' policy file (``learners.policy``: numpy
arrays and JSON, never pickle), beside the provenance every policy file carries, and runs
frozen in NumPy: ``evaluate`` and ``suite`` need neither torch nor Stable-Baselines3. A
frozen policy takes the most probable action the mask allows.
"""

from __future__ import annotations

import csv
import json
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from dispatchers.mixed import MIXED_RULES, mixed_rules
from dispatchers.policy import FleetPolicyDispatcher
from fms.envs.fleet import FleetView
from fms.envs.fleet_policies import modified_sttf, nearest_station
from fms.metrics import HIGHER_IS_BETTER
from fms.scenario import Scenario
from learners.policy import PolicyError, policy_meta, read_policy, write_policy

LEARNER = "maskable-ppo"
"""The ``learner`` of a PPO policy file's metadata."""

TRAINING_CURVE = "training.csv"
"""The file a training run writes beside its policy: one row per finished episode."""


def default_hyperparameters() -> dict[str, Any]:
    """The settings of ``learners/data/ppo.toml``."""
    text = resources.files("learners").joinpath("data/ppo.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


HYPERPARAMETERS: Mapping[str, Any] = default_hyperparameters()
"""The committed hyperparameters (``learners/data/ppo.toml``)."""

_INTEGERS = (
    "steps",
    "n_envs",
    "n_steps",
    "batch_size",
    "n_epochs",
    "warm_start_decisions",
    "warm_start_epochs",
    "validation_seeds",
)

TEACHERS = ("mod-sttf-v0", "nsf-v0")
"""The rules written over the observation (``fms.envs.fleet_policies``): the request
space's teachers and hints."""

WARM_STARTS = ("best", *TEACHERS, "")
"""What a PPO policy imitates before training (``warm_start``): ``"best"``, the candidate
rule that scores best on the validation seeds (``validation_seeds``: training seeds only);
one rule; or "" for none."""
_FLOATS = (
    "learning_rate",
    "warm_start_learning_rate",
    "gamma",
    "gae_lambda",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "anchor",
)


def check_hyperparameters(values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` over the defaults, each checked; ValueError naming the key otherwise."""
    merged = dict(HYPERPARAMETERS)
    for key, value in values.items():
        if key not in merged:
            allowed = ", ".join(sorted(merged))
            raise ValueError(f"unknown PPO setting {key!r} (allowed: {allowed})")
        merged[key] = value
    for key in _INTEGERS:
        value = merged[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{key} must be an integer >= 1 (got {value!r})")
    for key in _FLOATS:
        value = merged[key]
        if isinstance(value, bool) or not isinstance(value, int | float) or not value >= 0:
            raise ValueError(f"{key} must be a number >= 0 (got {value!r})")
        merged[key] = float(value)
    if not 0.0 < merged["gamma"] <= 1.0:
        raise ValueError(f"gamma must be in (0, 1] (got {merged['gamma']!r})")
    arch = merged["net_arch"]
    if (
        not isinstance(arch, list)
        or not arch
        or not all(isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in arch)
    ):
        raise ValueError(f"net_arch must be a list of layer widths >= 1 (got {arch!r})")
    if merged["hint"] not in (*TEACHERS, ""):
        allowed = ", ".join(repr(w) for w in (*TEACHERS, ""))
        raise ValueError(f"hint must be one of {allowed} (got {merged['hint']!r})")
    if merged["warm_start"] not in WARM_STARTS:
        allowed = ", ".join(repr(w) for w in WARM_STARTS)
        raise ValueError(f"warm_start must be one of {allowed} (got {merged['warm_start']!r})")
    if merged["anchor"] and not merged["warm_start"]:
        raise ValueError("anchor needs a warm start (a teacher to anchor on); warm_start is ''")
    if merged["batch_size"] > merged["n_steps"] * merged["n_envs"]:
        raise ValueError(
            f"batch_size {merged['batch_size']} is larger than a rollout "
            f"(n_steps x n_envs = {merged['n_steps'] * merged['n_envs']})"
        )
    return merged


@dataclass(frozen=True)
class MlpPolicy:
    """A trained policy network run in NumPy: tanh hidden layers, then the action logits.

    Attributes:
        hidden: (weights, bias) of each hidden layer, weights shaped (out, in).
        output: (weights, bias) of the logits layer.
    """

    hidden: tuple[tuple[np.ndarray, np.ndarray], ...]
    output: tuple[np.ndarray, np.ndarray]

    def logits(self, observation: np.ndarray) -> np.ndarray:
        """The action logits of ``observation``."""
        h = np.asarray(observation, dtype=np.float32)
        for weights, bias in self.hidden:
            h = np.tanh(weights @ h + bias)
        weights, bias = self.output
        return weights @ h + bias

    def __call__(self, observation: np.ndarray, mask: np.ndarray) -> int:
        """The most probable action the mask allows (the lowest index on a tie)."""
        logits = self.logits(observation)
        return int(np.argmax(np.where(mask, logits, -np.inf)))

    def arrays(self) -> dict[str, np.ndarray]:
        """The layers as named arrays, for a policy file."""
        out: dict[str, np.ndarray] = {}
        for j, (weights, bias) in enumerate(self.hidden):
            out[f"hidden{j}/weight"], out[f"hidden{j}/bias"] = weights, bias
        out["output/weight"], out["output/bias"] = self.output
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], path: Path | None = None) -> MlpPolicy:
        """The network ``arrays`` holds; ``PolicyError`` if a layer is missing or misshapen."""
        hidden = []
        j = 0
        try:
            while f"hidden{j}/weight" in arrays:
                hidden.append(
                    (
                        np.asarray(arrays[f"hidden{j}/weight"], np.float32),
                        np.asarray(arrays[f"hidden{j}/bias"], np.float32),
                    )
                )
                j += 1
            output = (
                np.asarray(arrays["output/weight"], np.float32),
                np.asarray(arrays["output/bias"], np.float32),
            )
        except KeyError as error:
            raise PolicyError(f"{path}: not a PPO policy (no layer {error})") from None
        width = None
        for weights, bias in (*hidden, output):
            if weights.ndim != 2 or bias.shape != (weights.shape[0],) or (
                width is not None and weights.shape[1] != width
            ):
                raise PolicyError(f"{path}: the PPO policy's layers do not fit together")
            width = weights.shape[0]
        return cls(hidden=tuple(hidden), output=output)

    @property
    def n_inputs(self) -> int:
        """The observation length the network takes."""
        first = self.hidden[0][0] if self.hidden else self.output[0]
        return int(first.shape[1])

    @property
    def n_outputs(self) -> int:
        """The number of actions."""
        return int(self.output[0].shape[0])


def teacher_policy(name: str, view: FleetView) -> Callable[[np.ndarray, np.ndarray], int]:
    """The rule ``name`` of ``WARM_STARTS`` written over the observation (request space)."""
    return modified_sttf(view) if name == "mod-sttf-v0" else nearest_station(view)


class Hinted:
    """The network's input: the observation, then the one-hot action ``hint`` would take.

    With ``hint`` a rule (``"mod-sttf-v0"``), the policy sees that rule's choice (computed
    from the observation alone, ``fms.envs.fleet_policies``) as ``n_actions`` more inputs,
    so copying the rule is a linear map and learning is about when to deviate from it. With
    ``hint = ""`` the observation goes in as it is.
    """

    def __init__(self, hint: str, view: FleetView) -> None:
        self.hint = hint
        self.size = view.size + (view.n_actions if hint else 0)
        self._rule = teacher_policy(hint, view) if hint else None
        self._eye = np.eye(view.n_actions, dtype=np.float32)

    def __call__(self, observation: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The network's input at this decision."""
        if self._rule is None:
            return observation
        return np.concatenate((observation, self._eye[self._rule(observation, mask)]))


class PPODispatcher(FleetPolicyDispatcher):
    """``ppo-v0`` / ``ppo-rule-v0``: a MaskablePPO policy over ``FleetDispatch-v0``.

    Settings: ``action_space``, ``rules`` and ``openings`` as ``FleetPolicyDispatcher``,
    and the training's hyperparameters (``learners/data/ppo.toml``). A run needs a trained
    policy: ``fms-bench train`` trains one (``train_offline``), ``--load-policy`` loads one.
    """

    needs_policy = True
    """A run needs a trained policy: ``fms-bench train`` or ``--load-policy`` gives it."""

    def __init__(
        self,
        *,
        action_space: str = "request",
        rules: Sequence[str] = MIXED_RULES,
        openings: bool = True,
        **hyperparameters: Any,
    ) -> None:
        super().__init__(None, action_space=action_space, rules=rules, openings=openings)
        self.hyperparameters = check_hyperparameters(hyperparameters)
        if action_space == "request" and self.hyperparameters["anchor"] and not self._hint():
            raise ValueError(
                "anchor in the request space copies the hint, and hint is '': "
                "set hint='mod-sttf-v0' or anchor=0"
            )
        self.network: MlpPolicy | None = None

    def bind(self, plant: Any, rng: np.random.Generator) -> None:
        """Attach to a run; refused with a trained policy of another shape."""
        super().bind(plant, rng)
        assert self.view is not None
        network = self.network
        if network is not None and (
            network.n_inputs != Hinted(self._hint(), self.view).size
            or network.n_outputs != self.n_actions
        ):
            raise ValueError(
                f"the PPO policy takes {network.n_inputs} observation entries and "
                f"{network.n_outputs} actions; scenario {plant.scenario.name!r} has "
                f"{Hinted(self._hint(), self.view).size} and {self.n_actions}"
            )

    def set_evaluation(self, evaluation: bool) -> None:
        """A no-op: a trained network is always run frozen."""

    def _meta(self) -> dict[str, Any]:
        return {
            "learner": LEARNER,
            "action_space": self.action_space,
            "rules": list(self.rule_ids) if self.action_space == "rule" else [],
            "openings": self.openings,
            "hint": self._hint(),
            "hyperparameters": self.hyperparameters,
        }

    def save_policy(self, path: Path) -> None:
        """Write the trained network to ``path`` (a learners' policy file)."""
        if self.network is None:
            raise ValueError("no trained PPO policy to save")
        write_policy(Path(path), self.network.arrays(), self._meta())

    def load_policy(self, path: Path) -> None:
        """Read a network ``save_policy`` wrote; ``PolicyError`` if it is another kind."""
        arrays = read_policy(Path(path))
        meta = policy_meta(arrays, Path(path))
        if meta.get("learner") != LEARNER:
            raise PolicyError(f"{path}: not a PPO policy (learner {meta.get('learner')!r})")
        mine = self._meta()
        for key in ("action_space", "rules", "openings", "hint"):
            if meta.get(key) != mine[key]:
                raise PolicyError(
                    f"{path}: policy trained with {key} {meta.get(key)!r}, "
                    f"this run has {mine[key]!r}"
                )
        self.network = MlpPolicy.from_arrays(arrays, Path(path))
        self._decide_with(self.network)

    def train_offline(
        self, *, scenario: Scenario, seed: int, horizon_s: float, directory: Path
    ) -> None:
        """Train on ``scenario`` with MaskablePPO for ``steps`` decisions, episodes of
        ``horizon_s``; write the curve to ``directory / TRAINING_CURVE``."""
        network, curve = train_maskable_ppo(
            scenario,
            seed=seed,
            horizon_s=horizon_s,
            action_space=self.action_space,
            rules=self.rule_ids,
            openings=self.openings,
            hyperparameters=self.hyperparameters,
        )
        self.network = network
        self._decide_with(network)
        write_curve(directory / TRAINING_CURVE, curve)

    def _hint(self) -> str:
        return str(self.hyperparameters["hint"]) if self.action_space == "request" else ""

    def _decide_with(self, network: MlpPolicy) -> None:
        hinted: list[Hinted] = []

        def policy(observation: np.ndarray, mask: np.ndarray) -> int:
            # The hint's view is made on the first decision, once the plant is bound.
            if not hinted:
                assert self.view is not None
                hinted.append(Hinted(self._hint(), self.view))
            return network(hinted[0](observation, mask), mask)

        self.set_policy(policy)


def write_curve(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """The training curve as CSV: decisions, episode, env, score, return; a first row
    (episode 0) with the warm start's agreement with its teacher, if there was one, and a
    last (episode -1) with the model selection on the validation seeds (JSON)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = (
        "decisions",
        "episode",
        "env",
        "score",
        "return",
        "warm_start_agreement",
        "selection",
    )
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({key: row.get(key, "") for key in columns})


def train_maskable_ppo(
    scenario: Scenario,
    *,
    seed: int,
    horizon_s: float,
    action_space: str,
    rules: Sequence[str],
    openings: bool,
    hyperparameters: Mapping[str, Any],
) -> tuple[MlpPolicy, list[dict[str, Any]]]:
    """MaskablePPO on ``FleetDispatch-v0`` for ``hyperparameters["steps"]`` decisions.

    ``n_envs`` environments step together in one process; environment i's first episode
    is seeded ``10_000 * seed + i`` and its later ones from its own generator, so no
    training episode uses the held-out seeds (1001 on) but by a chance of about 1e-15.
    Torch runs on one thread: the same seed gives the same network on one machine.

    Returns:
        the trained network, and one curve row per finished episode.

    Raises:
        ValueError: sb3-contrib or torch is not installed (how to install them).
    """
    try:
        import torch
        from sb3_contrib import MaskablePPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError:
        raise ValueError(
            "training a PPO dispatcher needs the deep extra: pip install torch==2.13.0, then "
            "pip install 'fms-bench[deep]'"
        ) from None
    import gymnasium

    from fms.envs import FleetDispatchEnv

    class HintedEnv(gymnasium.ObservationWrapper[np.ndarray, np.int64, np.ndarray]):
        """The environment as the network sees it (``Hinted``)."""

        def __init__(self, env: FleetDispatchEnv, hint: str) -> None:
            super().__init__(env)
            self.fleet = env
            self.hinted = Hinted(hint, env.view)
            self.observation_space = gymnasium.spaces.Box(0.0, 1.0, (self.hinted.size,), np.float32)

        def observation(self, observation: np.ndarray) -> np.ndarray:
            return self.hinted(observation, self.fleet.action_masks())

        def action_masks(self) -> np.ndarray:
            return self.fleet.action_masks()

    h = dict(hyperparameters)
    torch.set_num_threads(1)
    factories = mixed_rules(rules) if action_space == "rule" else ()

    hint = str(h["hint"]) if action_space == "request" else ""

    def make_env() -> gymnasium.Env[np.ndarray, np.int64]:
        env = FleetDispatchEnv(
            scenario=scenario,
            horizon_s=horizon_s,
            action_space=action_space,
            rules=factories,
            openings=openings,
        )
        return HintedEnv(env, hint) if hint else env

    env = DummyVecEnv([make_env for _ in range(h["n_envs"])])
    env.seed(10_000 * seed)
    curve: list[dict[str, Any]] = []

    class Curve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.returns = [0.0] * h["n_envs"]

        def _on_step(self) -> bool:
            rewards, dones = self.locals["rewards"], self.locals["dones"]
            infos = self.locals["infos"]
            for i, done in enumerate(dones):
                self.returns[i] += float(rewards[i])
                if done:
                    curve.append(
                        {
                            "decisions": self.num_timesteps,
                            "episode": len(curve) + 1,
                            "env": i,
                            "score": infos[i].get("episode_score", math.nan),
                            "return": self.returns[i],
                        }
                    )
                    self.returns[i] = 0.0
            return True

    model = MaskablePPO(
        "MlpPolicy",
        env,
        learning_rate=h["learning_rate"],
        n_steps=h["n_steps"],
        batch_size=h["batch_size"],
        n_epochs=h["n_epochs"],
        gamma=h["gamma"],
        gae_lambda=h["gae_lambda"],
        clip_range=h["clip_range"],
        ent_coef=h["ent_coef"],
        vf_coef=h["vf_coef"],
        max_grad_norm=h["max_grad_norm"],
        policy_kwargs={"net_arch": list(h["net_arch"]), "activation_fn": torch.nn.Tanh},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    validation = [10_000 * seed + 8_000 + j for j in range(h["validation_seeds"])]
    chosen = h["warm_start"]
    candidates: dict[str, float] = {}
    if chosen == "best":
        pool = list(rules) if action_space == "rule" else list(TEACHERS)
        if h["anchor"] and hint:
            pool = [hint]  # the anchor copies the hint: it is the only teacher it can keep
        # The hint's rule first, in either space: ``best_of`` keeps the first of equal
        # scores, and where rules tie exactly (paper-fleet's reassigning rules make the same
        # decisions there) the documented default teacher is kept, not whichever rule the
        # list happens to name first (NV, which is far worse on paper-rush).
        pool.sort(key=lambda rule: rule != h["hint"])
        candidates = {
            rule: validate_rule(scenario, rule, validation, horizon_s) for rule in pool
        }
        chosen = best_of(candidates, scenario)
    imitation: dict[str, float] = {}
    if chosen:
        imitation = warm_start(
            model,
            make_env(),
            teacher=chosen,
            action_space=action_space,
            rules=rules,
            seed=seed,
            decisions=h["warm_start_decisions"],
            epochs=h["warm_start_epochs"],
            batch_size=h["batch_size"],
            gamma=h["gamma"],
            learning_rate=h["warm_start_learning_rate"],
            anchor=h["anchor"],
            hint=hint,
        )
        curve.append(
            {
                "decisions": 0,
                "episode": 0,
                "env": -1,
                "score": math.nan,
                "return": math.nan,
                "warm_start_agreement": imitation["agreement"],
            }
        )
    started = network_of(model)
    model.learn(total_timesteps=h["steps"], callback=Curve())
    trained = network_of(model)
    # Model selection on the validation seeds: PPO's result, unless the warm start it began
    # from scores better there (PPO can drift from a good start).
    scored = {
        "warm start": validate_network(
            started, scenario, validation, horizon_s, action_space, rules, openings, hint
        ),
        "ppo": validate_network(
            trained, scenario, validation, horizon_s, action_space, rules, openings, hint
        ),
    }
    kept = "ppo" if best_of(scored, scenario) == "ppo" else "warm start"
    curve.append(
        {
            "decisions": h["steps"],
            "episode": -1,
            "env": -1,
            "score": math.nan,
            "return": math.nan,
            "selection": json.dumps(
                {
                    "validation_seeds": validation,
                    "teachers": candidates,
                    "teacher": chosen,
                    "scores": scored,
                    "kept": kept,
                },
                sort_keys=True,
            ),
        }
    )
    return (trained if kept == "ppo" else started), curve


def best_of(scores: Mapping[str, float], scenario: Scenario) -> str:
    """The key of the best of ``scores`` by the scenario's score (the first on a tie)."""
    higher = HIGHER_IS_BETTER[scenario.metrics.score]
    keys = list(scores)
    return max(keys, key=lambda k: (scores[k] if higher else -scores[k], -keys.index(k)))


def validate_rule(scenario: Scenario, rule: str, seeds: Sequence[int], horizon_s: float) -> float:
    """The rule's mean score over ``seeds`` (in process)."""
    from dispatchers.registry import make
    from fms.run import simulate

    scores = [
        _score(simulate(scenario, make(rule), seed=s, horizon_s=horizon_s).summary) for s in seeds
    ]
    return float(np.mean(scores))


def _score(summary: Mapping[str, object]) -> float:
    score = summary["score"]
    assert isinstance(score, int | float)
    return float(score)


def validate_network(
    network: MlpPolicy,
    scenario: Scenario,
    seeds: Sequence[int],
    horizon_s: float,
    action_space: str,
    rules: Sequence[str],
    openings: bool,
    hint: str,
) -> float:
    """The frozen network's mean score over ``seeds`` (in process, as a run scores it)."""
    from fms.layout import load_layout
    from fms.run import simulate

    hinted = Hinted(hint, FleetView(scenario, load_layout(scenario.layout)))

    def policy(observation: np.ndarray, mask: np.ndarray) -> int:
        return network(hinted(observation, mask), mask)

    scores = []
    for s in seeds:
        dispatcher = FleetPolicyDispatcher(
            policy, action_space=action_space, rules=rules, openings=openings
        )
        scores.append(_score(simulate(scenario, dispatcher, seed=s, horizon_s=horizon_s).summary))
    return float(np.mean(scores))


def warm_start(
    model: Any,
    env: Any,
    *,
    teacher: str,
    action_space: str,
    rules: Sequence[str],
    seed: int,
    decisions: int,
    epochs: int,
    batch_size: int,
    gamma: float,
    learning_rate: float,
    anchor: float = 0.0,
    hint: str = "",
) -> dict[str, float]:
    """Fit ``model``'s actor to ``teacher``'s decisions and its critic to their returns.

    The teacher plays episodes of ``env`` (seeded ``10_000 * seed + 9_000`` on, training
    seeds only) for ``decisions`` decisions: in the request space through its policy over
    the observation (``fms.envs.fleet_policies``, which chooses exactly what the rule
    chooses), in the rule space by always choosing the rule. The actor then minimises the
    teacher's actions' negative log-likelihood under the mask, and the critic the squared
    error to the discounted return that followed each decision (the episode's tail cut off
    at its horizon), for ``epochs`` passes in minibatches of ``batch_size`` at
    ``learning_rate``.

    With ``anchor`` > 0 the actor is then set to choose the teacher's action exactly, by
    ``anchor`` logits over every other (``anchor_actor``); in the request space the teacher
    must then be the ``hint``.

    Returns:
        the decisions imitated, their episodes, and the share of them on which the fitted
        actor's most probable action is the teacher's (``agreement``).
    """
    import torch

    if anchor and action_space == "request" and teacher != hint:
        raise ValueError(f"an anchored warm start copies the hint {hint!r}, not {teacher!r}")
    if action_space == "rule":
        index = list(rules).index(teacher) if teacher in rules else -1
        if index < 0:
            raise ValueError(f"warm_start {teacher!r} is not among the rules {list(rules)}")

        def constant(_observation: np.ndarray, _mask: np.ndarray) -> int:
            return index

        act: Callable[[np.ndarray, np.ndarray], int] = constant
    else:
        view = env.unwrapped.view
        rule = teacher_policy(teacher, view)

        def on_raw(observation: np.ndarray, mask: np.ndarray) -> int:
            # A hinted environment's observation starts with the plain one.
            return rule(observation[: view.size], mask)

        act = on_raw
    observations: list[np.ndarray] = []
    masks: list[np.ndarray] = []
    actions: list[int] = []
    rewards: list[float] = []
    ends: list[bool] = []
    episode = 0
    while len(actions) < decisions:
        observation, _ = env.reset(seed=10_000 * seed + 9_000 + episode)
        episode += 1
        done = False
        while not done and len(actions) < decisions:
            mask = env.action_masks()
            action = act(observation, mask)
            observations.append(observation)
            masks.append(mask)
            actions.append(action)
            observation, reward, _, done, _ = env.step(action)
            rewards.append(float(reward))
            ends.append(done or len(actions) == decisions)
    returns = np.zeros(len(rewards), dtype=np.float32)
    following = 0.0
    for j in range(len(rewards) - 1, -1, -1):
        following = rewards[j] + (0.0 if ends[j] else gamma * following)
        returns[j] = following
    policy = model.policy
    obs_t = torch.as_tensor(np.array(observations), dtype=torch.float32)
    mask_t = torch.as_tensor(np.array(masks), dtype=torch.bool)
    act_t = torch.as_tensor(np.array(actions), dtype=torch.int64)
    ret_t = torch.as_tensor(returns)
    generator = torch.Generator().manual_seed(seed)
    for group in policy.optimizer.param_groups:
        group["lr"] = learning_rate  # PPO sets its own rate again when it starts
    for _ in range(epochs):
        order = torch.randperm(len(actions), generator=generator)
        for start in range(0, len(actions), batch_size):
            batch = order[start : start + batch_size]
            values, log_prob, _ = policy.evaluate_actions(
                obs_t[batch], act_t[batch], action_masks=mask_t[batch]
            )
            loss = -log_prob.mean() + 0.5 * torch.mean((values.flatten() - ret_t[batch]) ** 2)
            policy.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
            policy.optimizer.step()
    if anchor:
        anchor_actor(policy, anchor, rule=index if action_space == "rule" else None)
    with torch.no_grad():
        chosen = [
            policy.get_distribution(obs_t[j : j + 4096], action_masks=mask_t[j : j + 4096])
            .distribution.probs.argmax(dim=1)
            for j in range(0, len(actions), 4096)
        ]
    agreement = float((torch.cat(chosen) == act_t).float().mean())
    return {"decisions": len(actions), "episodes": episode, "agreement": agreement}


def anchor_actor(policy: Any, margin: float, *, rule: int | None) -> None:
    """Set a MaskablePPO ``policy``'s actor to choose the teacher exactly, by ``margin``.

    Imitation alone is not exact, and a few wrong choices can jam a zone-controlled plant
    (docs/fleet-dispatch.md). Anchored, the actor starts as the teacher itself: the most
    probable action is the teacher's by ``margin`` logits at every decision, so a frozen
    policy is the rule until PPO has learnt to leave it, and a sampled one explores around
    it. The rest of the actor starts with zero output weights, the way a residual
    correction starts at zero.

    Args:
        policy: the model's ``MaskableActorCriticPolicy`` (an MLP actor, tanh).
        margin: the teacher's logit over every other action.
        rule: in the rule space, the teacher's index (the logits are then a constant);
            None in the request space, where the teacher is the hint, the network's last
            ``n_actions`` inputs (``Hinted``): hidden units 0..n_actions-1 of each layer
            carry the hint through to the logits.
    """
    import torch

    with torch.no_grad():
        head = policy.action_net
        n_actions = int(head.out_features)
        head.weight.zero_()
        head.bias.zero_()
        if rule is not None:
            head.bias[rule] = margin
            return
        layers = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
        if not layers or min(int(m.out_features) for m in layers) < n_actions:
            raise ValueError(
                f"an anchored request-space actor needs hidden layers of at least {n_actions} "
                f"units (the actions); net_arch has {[int(m.out_features) for m in layers]}"
            )
        eye = torch.eye(n_actions)
        level = math.tanh(2.0)  # a carried unit is +level for the hint's action, else -level
        first = layers[0]
        first.weight[:n_actions] = 0.0
        first.weight[:n_actions, int(first.in_features) - n_actions :] = 4.0 * eye
        first.bias[:n_actions] = -2.0
        for layer in layers[1:]:
            layer.weight[:n_actions] = 0.0
            layer.weight[:n_actions, :n_actions] = (2.0 / level) * eye
            layer.bias[:n_actions] = 0.0
        head.weight[:, :n_actions] = (margin / (2.0 * level)) * eye


def network_of(model: Any) -> MlpPolicy:
    """The actor of a MaskablePPO ``MlpPolicy`` as an ``MlpPolicy`` in NumPy."""
    # A copy: .numpy() shares the tensor's memory, and PPO goes on updating it in place.
    state = {
        key: value.detach().cpu().numpy().copy()
        for key, value in model.policy.state_dict().items()
    }
    hidden = []
    j = 0
    while f"mlp_extractor.policy_net.{j}.weight" in state:
        prefix = f"mlp_extractor.policy_net.{j}"
        hidden.append((state[f"{prefix}.weight"], state[f"{prefix}.bias"]))
        j += 2  # Linear, Tanh, Linear, Tanh, ...
    output = (state["action_net.weight"], state["action_net.bias"])
    return MlpPolicy(hidden=tuple(hidden), output=output)
