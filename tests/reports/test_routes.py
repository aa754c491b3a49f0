"""Routes on a floor plan, drawn from what a run's summary carries."""

from __future__ import annotations

from typing import Any

from reports.routes import routes_figure
from testbeds.trash.world import floor_plan, served_labels


def _record(dispatcher: str, seed: int, labels: list[str]) -> dict[str, Any]:
    return {
        "dispatcher": dispatcher,
        "seed": seed,
        "routes": {
            "title": "38 steps",
            "caption": "What the agents did.",
            "plan": floor_plan(),
            "paths": [[[6, 3], [6, 2]], [[6, 7], [6, 8]]],
            "labels": labels,
        },
    }


def test_each_dispatchers_lowest_seed_is_drawn_and_the_seeds_counted() -> None:
    paper = served_labels((2, 1), 2)
    assert paper == ["A1: T2", "A2: T1"]
    records = [
        _record("coop", 2, paper),
        _record("coop", 1, paper),
        _record("selfish", 1, served_labels((1, 2), 2)),
        _record("selfish", 2, paper),
        {"dispatcher": "rule", "seed": 1},  # no routes: not drawn
    ]
    drawn = routes_figure(records)
    assert drawn is not None
    figure, caption = drawn
    assert len([ax for ax in figure.axes if ax.get_visible()]) == 2
    assert caption == (
        "What the agents did. Per dispatcher its lowest seed; the seeds whose agents served as "
        "in the drawn one: coop: 2 of 2 seeds; selfish: 1 of 2 seeds."
    )
    assert routes_figure([{"dispatcher": "rule", "seed": 1}]) is None


def test_the_floor_plan_is_the_layouts() -> None:
    plan = floor_plan()
    assert [room["label"] for room in plan["rooms"]] == ["Room 1", "Room 2", "Room 3", ""]
    assert plan["marks"][-1] == {"x": 12, "y": 10, "label": "Dump"}
    assert served_labels((1, 1), 1) == ["A1: T1, T2"]
    assert served_labels((0, 0), 2) == ["A1: none", "A2: none"]
