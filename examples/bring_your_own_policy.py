"""Bring your own policy: score any policy over FleetDispatch-v0 beside the rules.

A policy is a callable from the fleet-dispatch observation (a float32 vector, named by
``env.unwrapped.view.feature_names``) and the action mask (booleans) to an action. Train it
with anything (CleanRL, RLlib, Stable-Baselines3, your own loop) on
``gymnasium.make("fms.envs:FleetDispatch-v0", scenario=...)``, then wrap its forward pass in
such a function: ``fms-bench`` runs it in process as the dispatcher ``policy-v0`` and scores it
on the suite's held-out seeds like any rule::

    fms-bench suite --scenario paper-fleet --dispatcher policy --dispatcher mod-sttf \\
        --set 'policy:policy="examples/bring_your_own_policy.py:policy"'

(an SB3 model file instead: ``--set 'policy:model="ppo.zip"'``). The ``policy`` below stands for
your network: it prefers the available request with the nearest pick-up, reading the slots'
``travel`` and ``available`` columns, and keeps vehicles where they are when a request opens.
Run from the repository root, it plays one episode and compares the score with NSF's::

    python examples/bring_your_own_policy.py            # 20,000 s of paper-fleet
    python examples/bring_your_own_policy.py --quick    # a smoke test of a few seconds
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import gymnasium
import numpy as np

from fms.envs.fleet import OWN_FEATURES, SLOT_FEATURES

WIDTH = len(SLOT_FEATURES)
AVAILABLE, TRAVEL = SLOT_FEATURES.index("available"), SLOT_FEATURES.index("travel")
SLOTS = 8  # paper-fleet's 4 part types: a material and an assembly request each


def policy(observation: np.ndarray, mask: np.ndarray) -> int:
    """Your network's forward pass goes here: observation and mask to an action."""
    slots = observation[: SLOTS * WIDTH].reshape(SLOTS, WIDTH)
    if observation[SLOTS * WIDTH + OWN_FEATURES.index("opening")] > 0.5:
        return 0  # a request has opened: keep this vehicle on what it does
    travel = np.where(slots[:, AVAILABLE] > 0.5, slots[:, TRAVEL], np.inf)
    return 0 if np.isinf(travel).all() else int(np.argmin(travel)) + 1


def main(argv: Sequence[str] | None = None) -> int:
    """Play one episode with ``policy`` and compare its score with NSF's on the same seed."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a short episode")
    args = parser.parse_args(argv)
    horizon = 6_000.0 if args.quick else 20_000.0

    env = gymnasium.make("fms.envs:FleetDispatch-v0", scenario="paper-fleet", horizon_s=horizon)
    observation, _ = env.reset(seed=1)
    total, done = 0.0, False
    while not done:
        action = policy(observation, env.unwrapped.action_masks())  # type: ignore[attr-defined]
        observation, reward, _, done, _ = env.step(action)
        total += float(reward)
    mine = env.unwrapped.result().summary  # type: ignore[attr-defined]

    from dispatchers import make
    from fms.run import simulate

    nsf = simulate(env.unwrapped.scenario, make("nsf"), seed=1, horizon_s=horizon).summary  # type: ignore[attr-defined]
    print(f"your policy: score {mine['score']:.4f} ({mine['score_name']}), rewards {total:.2f}")
    print(f"NSF, same seed: score {nsf['score']:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
