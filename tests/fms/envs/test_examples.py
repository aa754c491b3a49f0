"""The example training script runs end to end (its --quick smoke test)."""

from __future__ import annotations

from testkit import run_example


def test_train_q_task_level_quick() -> None:
    out = run_example("train_q_task_level.py", "--quick").stdout
    assert "throughput/min" in out  # the learning curve's header
    assert "greedy policy against NSF on the same seeds" in out
    assert out.strip().splitlines()[-1].split()[0] == "mean"
