"""The deep-RL baselines: a tiny MaskablePPO training through ``fms-bench train``, its policy
file's provenance refusals, the frozen NumPy network against SB3's own, and bringing your own
policy."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from testkit import one_line_exit_2, run_example

from dispatchers import make
from dispatchers.policy import FleetPolicyDispatcher, import_policy
from fms.envs import FleetDispatchEnv
from fms.envs.fleet_policies import nearest_station
from fms.run import simulate
from fms.scenario import load_scenario
from fms_bench.cli import main
from learners.ppo import MlpPolicy, check_hyperparameters

pytest.importorskip("sb3_contrib")

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--steps", "1024", "--set", "n_steps=256", "--set", "batch_size=128"]
TINY += ["--set", "warm_start_decisions=1500", "--set", "warm_start_epochs=2"]
TINY += ["--set", "validation_seeds=2"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny training of ppo-v0 on paper-fleet (a few thousand decisions in all)."""
    out = tmp_path_factory.mktemp("ppo") / "train"
    argv = ["train", "--dispatcher", "ppo", "--scenario", "paper-fleet", *TINY]
    assert main([*argv, "--horizon", "3000", "--seeds", "1", "--out", str(out), "--quiet"]) == 0
    return out


def test_a_tiny_training_writes_a_policy_its_curve_and_a_frozen_run(trained: Path) -> None:
    run = trained / "paper-fleet" / "ppo-v0" / "seed-1"
    summary = json.loads((run / "summary.json").read_text(encoding="utf-8"))
    assert summary["dispatcher"] == "ppo-v0" and summary["seed"] == 1
    assert summary["dispatcher_stats"]["decisions"] > 100
    curve = (run / "training.csv").read_text(encoding="utf-8").splitlines()
    assert curve[0] == "decisions,episode,env,score,return,warm_start_agreement,selection"
    rows = list(csv.DictReader(curve))
    assert rows[0]["episode"] == "0" and float(rows[0]["warm_start_agreement"]) > 0.9
    selection = json.loads(rows[-1]["selection"])
    # The teacher is chosen on validation seeds from the training seed, never held-out ones.
    assert selection["validation_seeds"] == [18_000, 18_001]
    # Anchored (the default), the request space's teacher is its hint, MOD STTF.
    assert set(selection["teachers"]) == {"mod-sttf-v0"}
    assert float(rows[0]["warm_start_agreement"]) == 1.0
    assert selection["kept"] in ("ppo", "warm start")
    with np.load(run / "policy.npz", allow_pickle=False) as archive:
        meta = json.loads(str(archive["__meta__"]))
        assert archive["output/weight"].shape == (9, 64)
    assert meta["learner"] == "maskable-ppo" and meta["action_space"] == "request"
    assert meta["trained_on"]["dispatcher"] == "ppo-v0"
    assert meta["trained_on"]["settings"]["steps"] == 1024


def test_rules_tied_on_validation_keep_the_hint_as_teacher(tmp_path: Path) -> None:
    # On paper-fleet the reassigning rules make the same decisions, so they tie exactly on
    # validation; the rule space then keeps MOD STTF (the hint), not the first rule listed.
    out = tmp_path / "train"
    argv = ["train", "--dispatcher", "ppo-rule", "--scenario", "paper-fleet", *TINY]
    assert main([*argv, "--horizon", "3000", "--seeds", "1", "--out", str(out), "--quiet"]) == 0
    run = out / "paper-fleet" / "ppo-rule-v0" / "seed-1"
    rows = list(csv.DictReader((run / "training.csv").read_text(encoding="utf-8").splitlines()))
    selection = json.loads(rows[-1]["selection"])
    teachers = selection["teachers"]
    assert teachers["nv-v0"] == teachers["mod-sttf-v0"] == max(teachers.values())
    assert selection["teacher"] == "mod-sttf-v0"


def test_evaluate_runs_the_trained_policy_frozen_on_held_out_seeds(trained: Path) -> None:
    argv = ["evaluate", str(trained), "--rule", "nsf", "--horizon", "3000", "--quiet"]
    assert main(argv) == 0
    held_out = trained / "eval" / "paper-fleet" / "ppo-v0" / "seed-1001" / "summary.json"
    summary = json.loads(held_out.read_text(encoding="utf-8"))
    assert summary["seed"] == 1001 and summary["policy_trained_on"]["seeds"] == [1]


def test_a_policy_file_loads_only_into_what_trained_it(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    policy = str(trained / "paper-fleet" / "ppo-v0" / "seed-1" / "policy.npz")
    run = ["run", "--horizon", "500", "--out", str(tmp_path / "r"), "--load-policy", policy]
    line = one_line_exit_2([*run, "--dispatcher", "ppo-rule", "--scenario", "paper-fleet"], capsys)
    assert "policy trained by ppo-v0, not ppo-rule-v0" in line
    line = one_line_exit_2([*run, "--dispatcher", "ppo", "--scenario", "paper-breakdowns"], capsys)
    assert "trained on scenario 'paper-fleet'" in line and "--allow-other-scenario" in line
    line = one_line_exit_2([*run, "--dispatcher", "ppo", "--scenario", "plant8"], capsys)
    assert "policy trained with 6 AGV(s), scenario 'plant8' has" in line


def test_a_ppo_dispatcher_without_a_policy_is_refused_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "--dispatcher", "ppo", "--out", str(tmp_path / "r")]
    assert "runs a trained policy: train one" in one_line_exit_2(argv, capsys)
    argv = ["train", "--dispatcher", "coop-hrl", "--steps", "10", "--out", str(tmp_path / "t")]
    assert "--steps is the training budget of the deep-RL baselines" in one_line_exit_2(
        argv, capsys
    )
    argv = ["train", "--dispatcher", "ppo", "--set", "gamma=2", "--out", str(tmp_path / "t")]
    assert "gamma must be in (0, 1]" in one_line_exit_2(argv, capsys)
    argv = ["train", "--dispatcher", "ppo", "--set", "hint=''", "--out", str(tmp_path / "t")]
    assert "anchor in the request space copies the hint" in one_line_exit_2(argv, capsys)


def test_the_numpy_network_chooses_what_sb3s_deterministic_predict_chooses() -> None:
    from sb3_contrib import MaskablePPO

    from learners.ppo import network_of

    env = FleetDispatchEnv(scenario="paper-fleet", horizon_s=3000.0)
    model = MaskablePPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=3)
    network = network_of(model)
    observation, _ = env.reset(seed=2)
    rng = np.random.default_rng(0)
    compared = 0
    while env.decision is not None and compared < 300:
        mask = env.action_masks()
        theirs, _ = model.predict(observation, action_masks=mask, deterministic=True)
        assert network(observation, mask) == int(theirs)
        compared += 1
        observation, _, _, _, _ = env.step(int(rng.choice(np.flatnonzero(mask))))
    assert compared == 300


def test_the_network_taken_from_a_model_is_a_copy_that_training_does_not_change() -> None:
    """The model selection compares the warm start with PPO's result: it needs the warm
    start as it was, not a view of the parameters PPO goes on updating."""
    import torch
    from sb3_contrib import MaskablePPO

    from learners.ppo import network_of

    env = FleetDispatchEnv(scenario="paper-fleet", horizon_s=2000.0)
    model = MaskablePPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=3)
    before = network_of(model)
    kept = {k: v.copy() for k, v in before.arrays().items()}
    with torch.no_grad():
        for parameter in model.policy.parameters():
            parameter.add_(1.0)
    assert all(np.array_equal(kept[k], v) for k, v in before.arrays().items())
    assert not np.array_equal(network_of(model).output[1], before.output[1])


@pytest.mark.parametrize(
    ("action_space", "teacher"), [("request", "mod-sttf-v0"), ("rule", "nsf-v0")]
)
def test_an_anchored_warm_start_is_its_teacher_exactly_on_a_zone_plant(
    action_space: str, teacher: str
) -> None:
    """Imitation alone is not exact, and under zone control a few wrong choices jam the
    plant; anchored, the warm-started network is the rule itself. At learning rate 0 PPO
    leaves it as it is, so the network returned is the warm start."""
    from dispatchers.mixed import MIXED_RULES
    from learners.ppo import Hinted, train_maskable_ppo

    scenario = load_scenario("plant8-zones")
    settings = {"steps": 256, "n_steps": 64, "batch_size": 64, "learning_rate": 0.0}
    settings |= {"warm_start": teacher, "warm_start_decisions": 600, "warm_start_epochs": 1}
    settings |= {"validation_seeds": 1, "anchor": 3.0}
    network, curve = train_maskable_ppo(
        scenario,
        seed=1,
        horizon_s=1500.0,
        action_space=action_space,
        rules=MIXED_RULES,
        openings=True,
        hyperparameters=check_hyperparameters(settings),
    )
    assert curve[0]["warm_start_agreement"] == 1.0
    hint = "mod-sttf-v0" if action_space == "request" else ""
    hinted = Hinted(hint, FleetDispatchEnv(scenario=scenario).view)
    margins = []

    def policy(observation: np.ndarray, mask: np.ndarray) -> int:
        logits = np.sort(network.logits(hinted(observation, mask))[mask])
        margins.append(logits[-1] - logits[-2] if len(logits) > 1 else 3.0)
        return network(hinted(observation, mask), mask)

    dispatcher = FleetPolicyDispatcher(policy, action_space=action_space, rules=MIXED_RULES)
    ran = simulate(scenario, dispatcher, seed=5, horizon_s=5000.0).summary
    reference = simulate(scenario, make(teacher), seed=5, horizon_s=5000.0).summary
    assert ran["score"] == reference["score"]
    assert ran["assemblies_delivered"] == reference["assemblies_delivered"]
    assert min(margins) == pytest.approx(3.0, abs=1e-5) and len(margins) > 500


def test_training_is_deterministic_for_a_seed(tmp_path: Path) -> None:
    arrays = []
    for name in ("a", "b"):
        out = tmp_path / name
        argv = ["train", "--dispatcher", "ppo-rule", "--scenario", "paper-fleet", *TINY]
        assert main([*argv, "--horizon", "2000", "--out", str(out), "--quiet", "--no-report"]) == 0
        with np.load(out / "paper-fleet" / "ppo-rule-v0" / "seed-1" / "policy.npz") as archive:
            arrays.append({k: archive[k] for k in archive.files if k != "__meta__"})
    assert arrays[0].keys() == arrays[1].keys()
    assert all(np.array_equal(arrays[0][k], arrays[1][k]) for k in arrays[0])


def test_hyperparameters_are_checked_by_name() -> None:
    with pytest.raises(ValueError, match="unknown PPO setting 'lr'"):
        check_hyperparameters({"lr": 0.1})
    with pytest.raises(ValueError, match="warm_start must be one of"):
        check_hyperparameters({"warm_start": "fcfs-v0"})
    with pytest.raises(ValueError, match="batch_size 4096 is larger than a rollout"):
        check_hyperparameters({"batch_size": 4096})
    with pytest.raises(ValueError, match="net_arch must be a list"):
        check_hyperparameters({"net_arch": 64})
    with pytest.raises(ValueError, match="anchor needs a warm start"):
        check_hyperparameters({"anchor": 2.0, "warm_start": ""})


def test_an_mlp_policy_never_picks_a_masked_action() -> None:
    rng = np.random.default_rng(1)
    network = MlpPolicy(
        hidden=((rng.normal(size=(4, 3)).astype(np.float32), np.zeros(4, np.float32)),),
        output=(rng.normal(size=(5, 4)).astype(np.float32), np.zeros(5, np.float32)),
    )
    for _ in range(50):
        mask = rng.random(5) < 0.5
        mask[0] = True
        assert mask[network(rng.random(3).astype(np.float32), mask)]


def test_your_own_callable_runs_as_a_dispatcher_and_scores_as_in_the_environment() -> None:
    policy = import_policy("examples/bring_your_own_policy.py:policy")
    scenario = load_scenario("paper-fleet")
    ran = simulate(scenario, FleetPolicyDispatcher(policy), seed=4, horizon_s=4000.0).summary
    env = FleetDispatchEnv(scenario=scenario, horizon_s=4000.0)
    observation, _ = env.reset(seed=4)
    done = False
    while not done:
        observation, _, _, done, _ = env.step(policy(observation, env.action_masks()))
    assert ran["score"] == env.result().summary["score"]
    assert ran["assemblies_delivered"] == env.result().summary["assemblies_delivered"]
    with pytest.raises(ValueError, match=r"not of the form 'package\.module:function'"):
        import_policy("nowhere")
    with pytest.raises(ValueError, match="cannot be loaded"):
        import_policy("examples/missing.py:policy")


def test_policy_v0_scores_your_callable_in_a_suite(tmp_path: Path) -> None:
    out = tmp_path / "suite"
    policy = 'policy:policy="examples/bring_your_own_policy.py:policy"'
    argv = ["suite", "--quick", "--scenario", "paper-fleet", "--dispatcher", "policy"]
    argv += ["--dispatcher", "nsf", "--set", policy, "--out", str(out), "--quiet", "--no-report"]
    assert main(argv) == 0
    board = (out / "leaderboard.md").read_text(encoding="utf-8")
    assert "`policy-v0`" in board and "`nsf-v0`" in board
    rows = (out / "leaderboard-runs.csv").read_text(encoding="utf-8").splitlines()
    assert sum(",policy-v0," in row and ",ok," in row for row in rows) == 2, rows


def test_the_example_runs_end_to_end() -> None:
    done = run_example("bring_your_own_policy.py", "--quick")
    assert "your policy: score" in done.stdout and "NSF, same seed: score" in done.stdout


def test_nearest_station_over_the_observation_is_a_valid_policy_for_policy_v0() -> None:
    view = FleetDispatchEnv(scenario="paper-fleet").view
    dispatcher = FleetPolicyDispatcher(nearest_station(view))
    ran = simulate(load_scenario("paper-fleet"), dispatcher, seed=2, horizon_s=3000.0)
    reference = simulate(load_scenario("paper-fleet"), make("nsf"), seed=2, horizon_s=3000.0)
    assert ran.summary["score"] == reference.summary["score"]


def test_the_report_draws_the_training_curves_of_runs_that_have_them(tmp_path: Path) -> None:
    from reports.figures import training_curves_of

    run = tmp_path / "paper-fleet" / "ppo-v0" / "seed-2"
    run.mkdir(parents=True)
    (run / "summary.json").write_text('{"dispatcher": "ppo-v0", "seed": 2}', encoding="utf-8")
    (run / "training.csv").write_text(
        "decisions,episode,env,score,return,warm_start_agreement\n"
        "0,0,-1,,,1.0\n4000,1,0,0.41,120.5,\n8000,2,1,0.45,130.0,\n",
        encoding="utf-8",
    )
    curves = training_curves_of([run, tmp_path / "elsewhere"])
    assert list(curves["decisions"]) == [4000, 8000]
    assert list(curves["score"]) == [0.41, 0.45]
    assert set(curves["dispatcher"]) == {"ppo-v0"} and set(curves["seed"]) == {2}


def test_an_sb3_model_file_is_scored_by_the_suite_as_policy_v0(tmp_path: Path) -> None:
    """The README's three lines: make the env, train MaskablePPO, score the model."""
    import gymnasium
    from sb3_contrib import MaskablePPO

    env = gymnasium.make("fms.envs:FleetDispatch-v0", scenario="paper-fleet", horizon_s=2000.0)
    model_file = tmp_path / "ppo-fleet.zip"
    MaskablePPO("MlpPolicy", env, n_steps=128, batch_size=64, seed=1).learn(256).save(model_file)
    out = tmp_path / "suite"
    argv = ["suite", "--quick", "--scenario", "paper-fleet", "--dispatcher", "policy"]
    argv += ["--set", f'policy:model="{model_file}"', "--out", str(out), "--quiet", "--no-report"]
    # In this process: torch, started here by the training above, does not survive a fork.
    argv += ["--workers", "1"]
    assert main(argv) == 0
    rows = (out / "leaderboard-runs.csv").read_text(encoding="utf-8").splitlines()
    assert sum(",policy-v0," in row and ",ok," in row for row in rows) == 2, rows
