"""Train a tabular Q-learner on the task-level PettingZoo environment, then compare it with NSF.

Every AGV is an agent of ``fms.envs.aec_env(level="task")``; all share one Q-table (parameter
sharing: the agents are alike and each observation is written from its own AGV's view). A
decision is a semi-Markov step: the reward ``last()`` returns is what the AGV earned since its
previous decision, over the simulated seconds ``info["time_s"]`` says have passed. The learner
is SMART, average-reward SMDP Q-learning (Das, Gosavi, Mahadevan & Marchalleck 1999, "Solving
semi-Markov decision problems using average reward reinforcement learning", Management
Science 45(4)): the target of a step is ``r - rho * elapsed + max Q(next)``, with ``rho`` the
reward per second of the greedy steps so far. (With a discount instead, the scenario's reward,
-1 per primitive, makes deferring a long task look better than doing it, and a greedy policy
idles.) Illegal tasks are masked out of the choice and the bootstrap. The state is the AGV's
location and the open requests, read from the observation by field name
(``observer.observation_fields``).

It prints its learning curve (throughput after warm-up, per window of training episodes), then
the greedy policy against the NSF rule (``fms-bench run --dispatcher nsf``) on the same seeds.
Run from the repository root::

    python examples/train_q_task_level.py             # under a minute
    python examples/train_q_task_level.py --quick     # a smoke test of a few seconds
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from dispatchers import make
from fms.envs import aec_env
from fms.metrics import ceiling
from fms.run import simulate

State = tuple[int, ...]


class SharedQTable:
    """Average-reward Q-values over (location, open requests), with masked epsilon-greedy choice.

    Args:
        n_actions: size of the task action space.
        fields: the observation's (name, size) fields, to find the entries the state uses.
        alpha: learning rate.
        rng: the generator of exploration and tie-breaking.

    Attributes:
        rho: the estimated reward per simulated second of the greedy policy.
    """

    def __init__(
        self,
        n_actions: int,
        fields: Sequence[tuple[str, int]],
        *,
        alpha: float,
        rng: np.random.Generator,
    ) -> None:
        names = [name for name, _ in fields]
        self.entries = [names.index("location")] + [
            i for i, name in enumerate(names) if name.startswith("open")
        ]
        self.n_actions = n_actions
        self.alpha = alpha
        self.rng = rng
        self.q: dict[State, np.ndarray] = {}
        self.rho = 0.0
        self._greedy_reward = 0.0
        self._greedy_time = 0.0

    def state(self, observation: np.ndarray) -> State:
        """The table's key for an observation vector."""
        return tuple(observation[self.entries].tolist())

    def values(self, state: State) -> np.ndarray:
        """The action values of ``state`` (zeros when first seen)."""
        row = self.q.get(state)
        if row is None:
            row = self.q[state] = np.zeros(self.n_actions)
        return row

    def choose(self, state: State, mask: np.ndarray, epsilon: float) -> tuple[int, bool]:
        """A random legal action with probability ``epsilon``, else a best legal one (ties
        broken at random); and whether the choice was greedy."""
        legal = np.flatnonzero(mask)
        if self.rng.random() < epsilon:
            return int(legal[self.rng.integers(len(legal))]), False
        values = self.values(state)[legal]
        best = legal[values == values.max()]
        return int(best[self.rng.integers(len(best))]), True

    def update(
        self,
        state: State,
        action: int,
        reward: float,
        elapsed_s: float,
        next_state: State,
        next_mask: np.ndarray,
        *,
        greedy: bool,
        final: bool,
    ) -> None:
        """One SMART update of (state, action); a greedy step also updates ``rho``."""
        target = reward - self.rho * elapsed_s
        if not final:
            target += float(self.values(next_state)[np.flatnonzero(next_mask)].max())
        row = self.values(state)
        row[action] += self.alpha * (target - row[action])
        if greedy:
            self._greedy_reward += reward
            self._greedy_time += elapsed_s
            if self._greedy_time > 0.0:
                self.rho = self._greedy_reward / self._greedy_time


def run_episode(
    env: Any, table: SharedQTable, *, seed: int | None, epsilon: float, learn: bool
) -> float:
    """One episode; returns its throughput per minute after warm-up."""
    env.reset(seed=seed)
    pending: dict[str, tuple[State, int, float, bool]] = {}
    for agent in env.agent_iter():
        observation, reward, terminated, truncated, info = env.last()
        state = table.state(observation["observation"])
        mask = observation["action_mask"]
        now = info["time_s"]
        done = terminated or truncated
        if learn and agent in pending:
            before, action, then, greedy = pending.pop(agent)
            table.update(before, action, reward, now - then, state, mask, greedy=greedy, final=done)
        if done:
            env.step(None)
            continue
        action, greedy = table.choose(state, mask, epsilon)
        pending[agent] = (state, action, now, greedy)
        env.step(action)
    return float(env.unwrapped.result().summary["throughput_per_min"])


def nsf_throughput(scenario: Any, *, seed: int, horizon_s: float) -> float:
    """Throughput per minute after warm-up of ``fms-bench run --dispatcher nsf``."""
    summary = simulate(scenario, make("nsf"), seed=seed, horizon_s=horizon_s).summary
    return float(summary["throughput_per_min"])  # type: ignore[arg-type]


def main(argv: Sequence[str] | None = None) -> int:
    """Train, print the learning curve, compare with NSF."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-slow", help="scenario name or TOML path")
    parser.add_argument("--episodes", type=int, default=200, help="training episodes")
    parser.add_argument("--horizon", type=float, default=3000.0, help="simulated s per episode")
    parser.add_argument("--window", type=int, default=20, help="episodes per curve point")
    parser.add_argument("--seed", type=int, default=1, help="first evaluation seed")
    parser.add_argument("--eval-seeds", type=int, default=3, help="evaluation seeds")
    parser.add_argument("--alpha", type=float, default=0.2)
    parser.add_argument("--epsilon", type=float, default=0.3, help="initial exploration")
    parser.add_argument("--quick", action="store_true", help="a few short episodes (smoke test)")
    args = parser.parse_args(argv)
    if args.quick:
        args.episodes, args.horizon, args.window, args.eval_seeds = 6, 1500.0, 2, 1
    if args.episodes < 1 or args.window < 1 or args.eval_seeds < 1:
        parser.error("--episodes, --window and --eval-seeds must be >= 1")

    env = aec_env(scenario=args.scenario, level="task", horizon_s=args.horizon)
    env.reset(seed=10_000 + args.seed)  # seeds the training episodes' sequence
    observer = env.unwrapped.observer
    table = SharedQTable(
        observer.n_actions,
        observer.observation_fields,
        alpha=args.alpha,
        rng=np.random.default_rng(args.seed),
    )
    scenario = env.unwrapped.scenario
    print(
        f"scenario {scenario.name}: {scenario.agvs.count} AGVs, {args.episodes} episodes of "
        f"{args.horizon:g} s, throughput after the {scenario.metrics.warmup_s:g} s warm-up"
    )
    print(f"{'episodes':>10}  {'epsilon':>7}  {'throughput/min':>14}  {'states':>6}  {'rho':>6}")
    start = time.perf_counter()
    window: list[float] = []
    decay_over = max(1, int(0.8 * args.episodes))
    for episode in range(args.episodes):
        epsilon = max(0.02, args.epsilon * (1.0 - episode / decay_over))
        # Training episodes draw their seeds from the environment's generator (reset()
        # without a seed), so they never reuse the evaluation seeds.
        window.append(run_episode(env, table, seed=None, epsilon=epsilon, learn=True))
        if len(window) == args.window or episode == args.episodes - 1:
            first = episode + 2 - len(window)
            print(
                f"{first:>4}-{episode + 1:<5}  {epsilon:>7.3f}  {np.mean(window):>14.2f}  "
                f"{len(table.q):>6}  {table.rho:>6.3f}"
            )
            window = []
    train_s = time.perf_counter() - start

    seeds = range(args.seed, args.seed + args.eval_seeds)
    learned = [run_episode(env, table, seed=s, epsilon=0.0, learn=False) for s in seeds]
    nsf = [nsf_throughput(scenario, seed=s, horizon_s=args.horizon) for s in seeds]
    bound = ceiling(scenario, env.unwrapped.layout).per_min
    print(f"\ntrained in {train_s:.1f} s; greedy policy against NSF on the same seeds:")
    print(f"{'seed':>6}  {'Q-learner':>9}  {'NSF':>6}")
    for s, q, r in zip(seeds, learned, nsf, strict=True):
        print(f"{s:>6}  {q:>9.2f}  {r:>6.2f}")
    print(
        f"{'mean':>6}  {np.mean(learned):>9.2f}  {np.mean(nsf):>6.2f}   (ceiling {bound:.2f}/min)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
