"""Whether a state-dependent mix of two rules beats each alone, in the mixed-rule space.

    python scripts/rule_mixes.py --scenario plant8-zones --seeds 20

``FleetDispatch-v0`` with ``action_space="rule"`` (``dispatchers.mixed``) lets a policy pick,
at each decision, which registered rule decides it. This script runs the rules that lead on
plant8-zones (NSF, MOD STTF, STTF with reassignment, multi-attribute) each alone, and mixes of
NSF and MOD STTF that switch on what the observation shows: at a free vehicle one rule and at
an opening the other; or one rule while more than N requests are open and the other below.
Seeds 170001 on (never a held-out seed). It asks whether a learner in the rule space has a
mix to find above the rules it mixes (docs/fleet-dispatch.md, "Results").
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import cast

import gymnasium
import numpy as np

import fms.envs  # noqa: F401  (registers FleetDispatch-v0)
from dispatchers.mixed import MIXED_RULES, mixed_rules
from fms.envs.fleet import OWN_FEATURES, SLOT_FEATURES, FleetView
from fms.envs.fleet_env import FleetDispatchEnv

FIRST_SEED = 170_001
"""The first seed the mixes run on: no held-out seed (1001 on) and no training seed."""

RULE = {name.removesuffix("-v0"): j for j, name in enumerate(MIXED_RULES)}
_F = len(SLOT_FEATURES)
_OWN = {name: j for j, name in enumerate(OWN_FEATURES)}
_OPEN = SLOT_FEATURES.index("open")

Policy = Callable[[np.ndarray], int]


def _open_requests(view: FleetView, observation: np.ndarray) -> int:
    return sum(observation[r * _F + _OPEN] > 0.5 for r in range(view.n_slots))


def policies(view: FleetView) -> dict[str, Policy]:
    """Each rule alone and the mixes of NSF and MOD STTF, by name."""
    own = view.n_slots * _F
    nsf, mod = RULE["nsf"], RULE["mod-sttf"]

    def alone(rule: int) -> Policy:
        return lambda observation: rule

    def on_opening(free: int, opening: int) -> Policy:
        return lambda o: opening if o[own + _OWN["opening"]] > 0.5 else free

    def on_queue(n: int, above: int, below: int) -> Policy:
        return lambda o: above if _open_requests(view, o) > n else below

    mixes = {name: alone(RULE[name]) for name in ("nsf", "mod-sttf", "sttf-reassign",
                                                  "multi-attribute")}  # fmt: skip
    mixes["nsf at a free vehicle, mod-sttf at an opening"] = on_opening(nsf, mod)
    mixes["mod-sttf at a free vehicle, nsf at an opening"] = on_opening(mod, nsf)
    for n in (2, 4, 6):
        mixes[f"mod-sttf above {n} open requests, else nsf"] = on_queue(n, mod, nsf)
        mixes[f"nsf above {n} open requests, else mod-sttf"] = on_queue(n, nsf, mod)
    return mixes


def make_env(scenario: str) -> gymnasium.Env[np.ndarray, np.int64]:
    """``FleetDispatch-v0`` of ``scenario`` in the mixed-rule space."""
    return gymnasium.make(
        "fms.envs:FleetDispatch-v0", scenario=scenario, action_space="rule", rules=mixed_rules()
    )


def score(scenario: str, seed: int, name: str) -> float:
    """The score of policy ``name`` on one episode of ``scenario``."""
    env = make_env(scenario)
    fleet = cast(FleetDispatchEnv, env.unwrapped)
    observation, _ = env.reset(seed=seed)
    policy = policies(fleet.view)[name]
    truncated = False
    while not truncated:
        observation, _, _, truncated, _ = env.step(np.int64(policy(observation)))
    return cast(float, fleet.result().summary["score"])


def main() -> None:
    """Print each policy's mean score and its standard error over the seeds."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="plant8-zones")
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    seeds = range(FIRST_SEED, FIRST_SEED + args.seeds)
    view = cast(FleetDispatchEnv, make_env(args.scenario).unwrapped).view
    for name in policies(view):
        scores = np.array([score(args.scenario, seed, name) for seed in seeds])
        se = scores.std(ddof=1) / np.sqrt(len(scores)) if len(scores) > 1 else float("nan")
        print(f"{name:48s} {scores.mean():.4f} (se {se:.4f})", flush=True)


if __name__ == "__main__":
    main()
