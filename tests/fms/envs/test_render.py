"""Tests for the environments' render modes: the text view and the drawing."""

from __future__ import annotations

import numpy as np
import pytest

from fms.envs import AgvEnv, aec_env


def test_ansi_shows_time_agvs_buffers_warehouse_and_throughput() -> None:
    env = aec_env(level="task", horizon_s=200, render_mode="ansi")
    env.reset(seed=2)
    for _ in env.agent_iter(600):
        observation, _, _, truncated, _ = env.last()
        if truncated:
            break
        env.step(int(np.flatnonzero(observation["action_mask"])[-1]))
    text = env.render()
    assert isinstance(text, str)
    lines = text.splitlines()
    assert lines[0].startswith("t = ") and "delivered" in lines[0] and "/min" in lines[0]
    for k in range(4):
        assert any(line.strip().startswith(f"agv_{k} ") and " at x" in line for line in lines)
    assert any("D1" in line and "P4" in line for line in lines)
    assert any(line.strip().startswith("warehouse") for line in lines)
    assert any("open requests" in line for line in lines)


@pytest.mark.parametrize("level", ["task", "primitive"])
def test_rgb_array_draws_the_plant(level: str) -> None:
    env = AgvEnv(level=level, horizon_s=100, render_mode="rgb_array")
    env.reset(seed=3)
    for _ in range(20):
        env.step(int(np.flatnonzero(env.action_masks())[-1]))
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] > 100 and frame.shape[1] > 100
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10  # a drawing, not a blank


def test_no_render_mode_renders_nothing() -> None:
    env = aec_env(level="task", horizon_s=10)
    env.reset(seed=1)
    assert env.render() is None
