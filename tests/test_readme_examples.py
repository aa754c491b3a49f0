"""The README's code examples run as printed: the plugin rule passes ``check_dispatcher``,
and the RL environments' loops run to their end."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path
from typing import Any

from dispatchers import check_dispatcher

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_block(containing: str) -> str:
    """The README's ```python block that holds ``containing``."""
    blocks = re.findall(r"^```python\n(.*?)^```", README.read_text(encoding="utf-8"), re.M | re.S)
    found = [block for block in blocks if containing in block]
    assert len(found) == 1, f"the README has {len(found)} python blocks holding {containing!r}"
    return found[0]


def _run(code: str) -> tuple[dict[str, Any], str]:
    namespace: dict[str, Any] = {}
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(code, "README.md", "exec"), namespace)
    return namespace, printed.getvalue()


def test_the_plugin_rule_passes_the_dispatcher_check() -> None:
    namespace, _ = _run(_python_block("class LongestWaiting"))
    summary = check_dispatcher(namespace["LongestWaiting"], scenario="paper", horizon_s=600.0)
    assert summary["assemblies_delivered"] > 0


def test_the_aec_loop_runs_the_plant_to_its_horizon() -> None:
    namespace, printed = _run(_python_block("aec_env("))
    assert namespace["env"].unwrapped.result().summary["horizon_s"] == 20_000
    assert float(printed.strip()) > 0  # the throughput it prints


def test_the_gymnasium_example_steps_one_agv() -> None:
    namespace, _ = _run(_python_block('gymnasium.make("fms.envs:AGV-v0"'))
    env, observation = namespace["env"], namespace["observation"]
    assert len(observation["action_mask"]) == env.action_space.n
    assert namespace["info"]["time_s"] > 0  # the idle took simulated time
