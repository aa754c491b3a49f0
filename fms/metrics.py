"""What a run measured: the throughput ceiling, the time series, and the run summary.

Everything here reads the plant's counters after (or between) simulation steps; nothing runs
inside the AGV loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fms.control import ProcessGenerator
from fms.layout import Layout
from fms.plant import AgvActivity, MachineState, Plant, edge_means
from fms.scenario import Scenario


@dataclass(frozen=True, slots=True)
class Ceiling:
    """The best throughput any dispatcher could reach (docs/model.md section 8).

    Attributes:
        per_min: the ceiling, assemblies per minute.
        rate_limit_per_min: per type, min(arrival rate, machine rate), per minute.
        fleet_seconds: per type, the least AGV time one assembly costs, seconds.
        fleet_bound: whether the fleet, not the machines and arrivals, sets the ceiling.
    """

    per_min: float
    rate_limit_per_min: tuple[float, ...]
    fleet_seconds: tuple[float, ...]
    fleet_bound: bool


def travel_times(scenario: Scenario, layout: Layout) -> list[list[float]]:
    """Least mean travel time from every node to every other, in seconds (edge times of
    ``fms.plant.edge_means``, shortest paths by Dijkstra)."""
    from scipy.sparse import csr_matrix  # only timed scenarios need it
    from scipy.sparse.csgraph import dijkstra

    n = len(layout.node_ids)
    means = edge_means(scenario, layout)
    rows, cols = zip(*means, strict=True)
    graph = csr_matrix((list(means.values()), (rows, cols)), shape=(n, n))
    result: list[list[float]] = dijkstra(graph, directed=True).tolist()
    return result


def arrival_rates(scenario: Scenario, window: tuple[float, float] | None = None) -> list[float]:
    """Mean arrival rate of each part type, per second, over ``window`` (start, end).

    Without a demand schedule, or without a window, the ``[arrivals]`` rates; with both,
    each phase's rates weighted by the time it covers of the window (docs/model.md §3.4).
    """
    arrivals = scenario.arrivals
    base = [(1.0 / arrivals.interarrival_mean_s) * p for p in arrivals.part_mix]
    if not arrivals.schedule or window is None or not window[1] > window[0]:
        return base
    start, end = window
    phases = [(0.0, base)] + [
        (
            phase.from_s,
            [(1.0 / phase.interarrival_mean_s) * p for p in phase.part_mix or arrivals.part_mix],
        )
        for phase in arrivals.schedule
    ]
    total = [0.0] * len(base)
    for j, (since, rates) in enumerate(phases):
        until = phases[j + 1][0] if j + 1 < len(phases) else math.inf
        covered = max(0.0, min(until, end) - max(since, start))
        for i, rate in enumerate(rates):
            total[i] += rate * covered
    return [x / (end - start) for x in total]


def ceiling(
    scenario: Scenario,
    layout: Layout,
    *,
    agvs: int | None = None,
    window: tuple[float, float] | None = None,
) -> Ceiling:
    """The throughput ceiling: a small linear programme solved greedily.

    Maximise sum x_i subject to x_i <= min(arrival rate i, 1 / mean assembly time i) and
    sum x_i t_i <= N, where t_i is the least AGV time an assembly of type i costs: the loaded
    legs Load -> Di and Pi -> Unload, after each drop an empty leg to the nearest pick-up
    point (Load or any Pj), and four load/unload actions, every one at its mean time. With a
    single resource constraint, filling the cheapest t_i first is optimal.

    Args:
        scenario: the plant.
        layout: its layout.
        agvs: the AGVs that work (default: the scenario's fleet); a dispatcher that parks
            some of them is judged against the ceiling of the ones it drives.
        window: the measured window (start, end) in seconds, for a changing demand: the
            arrival rates are its time averages (:func:`arrival_rates`).

    With breakdowns (docs/model.md §4.7) a machine's rate and an AGV's working time are
    stretched by their expected repair time per unit of work, 1 + repair / MTBF.
    """
    n = scenario.n_types
    stations = layout.stations
    timed = scenario.agvs.speed_m_s > 0
    # Moves cost a primitive each (the paper), or each edge its own time: then the legs are
    # the least-time paths, which no controller can beat (the router's may be longer).
    dist: Any = travel_times(scenario, layout) if timed else layout.distance
    load, unload = stations["Load"], stations["Unload"]
    pickups = [load] + [stations[f"P{i + 1}"] for i in range(n)]
    primitive = scenario.agvs.primitive_mean_s
    handling = scenario.agvs.load_unload_mean_s
    rates = arrival_rates(scenario, window)
    breakdowns = scenario.breakdowns
    # Wear counts only work, so each second of work costs 1 + repair / MTBF on average.
    machine_stretch = 1.0 + breakdowns.machine_repair_mean_s / breakdowns.machine_mtbf_s
    agv_stretch = 1.0 + breakdowns.agv_repair_mean_s / breakdowns.agv_mtbf_s
    limits = []
    costs = []
    for i in range(n):
        drop, pick = stations[f"D{i + 1}"], stations[f"P{i + 1}"]
        moves = (
            dist[load][drop]
            + min(dist[drop][p] for p in pickups)
            + dist[pick][unload]
            + min(dist[unload][p] for p in pickups)
        )
        cost = moves + 4 * handling if timed else (moves + 4) * primitive
        costs.append(cost * agv_stretch if breakdowns.agvs_fail else cost)
        machine_time = scenario.machines.assembly_mean_s[i]
        if breakdowns.machines_fail:
            machine_time *= machine_stretch
        limits.append(min(rates[i], 1.0 / machine_time))
    # N AGVs supply N seconds of work per second.
    budget = float(scenario.agvs.count if agvs is None else agvs)
    total = 0.0
    fleet_bound = False
    for i in sorted(range(n), key=lambda j: costs[j]):
        x = min(limits[i], budget / costs[i])
        if x < limits[i]:
            fleet_bound = True
        total += x
        budget -= x * costs[i]
    return Ceiling(
        per_min=total * 60.0,
        rate_limit_per_min=tuple(x * 60.0 for x in limits),
        fleet_seconds=tuple(costs),
        fleet_bound=fleet_bound,
    )


def flow_time_bound(
    scenario: Scenario, layout: Layout, *, window: tuple[float, float] | None = None
) -> float:
    """A lower bound on the mean flow time, in seconds: every part served with no waiting.

    Per type: load at Load, the least-time leg to Di, unload, the mean assembly time, load at
    Pi, the least-time leg to Unload, unload; mean over the types weighted by their arrival
    rates over ``window`` (:func:`arrival_rates`). With breakdowns the assembly and the AGV
    work are stretched by 1 + repair / MTBF, their expected repair time per second of work.
    No dispatcher's flow time is lower on average (docs/model.md §8.2).
    """
    stations = layout.stations
    timed = scenario.agvs.speed_m_s > 0
    dist: Any = travel_times(scenario, layout) if timed else layout.distance
    step = 1.0 if timed else scenario.agvs.primitive_mean_s
    handling = scenario.agvs.load_unload_mean_s
    breakdowns = scenario.breakdowns
    agv_stretch = 1.0 + breakdowns.agv_repair_mean_s / breakdowns.agv_mtbf_s
    machine_stretch = 1.0 + breakdowns.machine_repair_mean_s / breakdowns.machine_mtbf_s
    rates = arrival_rates(scenario, window)
    load, unload = stations["Load"], stations["Unload"]
    total = 0.0
    for i, rate in enumerate(rates):
        drop, pick = stations[f"D{i + 1}"], stations[f"P{i + 1}"]
        work = (dist[load][drop] + dist[pick][unload]) * step + 4 * handling
        assembly = scenario.machines.assembly_mean_s[i] * machine_stretch
        total += rate * (work * agv_stretch + assembly)
    return total / sum(rates)


TIMESERIES_COLUMNS = (
    "t_s",
    "throughput_per_min",
    "assemblies_delivered",
    "parts_arrived",
    "warehouse_parts",
    "wip",
    "reward",
)
"""Columns of ``timeseries.csv``; one row per throughput window."""


class TimeseriesRecorder:
    """Records one row of ``TIMESERIES_COLUMNS`` at the end of every throughput window.

    Start ``process()`` as a SimPy process; call ``sample()`` once the run has stopped, to
    close the last window (a run stopped at a window's end has not yet processed that
    window's event; a horizon that is no multiple of the window leaves a shorter last one).

    Attributes:
        rows: the rows recorded so far.
    """

    def __init__(self, plant: Plant, window_s: float) -> None:
        self.plant = plant
        self.window_s = window_s
        self.rows: list[tuple[float, ...]] = []
        self._window_start = 0.0
        self._delivered_before = 0

    def process(self) -> ProcessGenerator:
        """SimPy process: sample at the end of every window."""
        timeout = self.plant.env.timeout
        while True:
            yield timeout(self.window_s)
            self.sample()

    def sample(self) -> None:
        """Close the window that ends now (nothing if it is empty)."""
        plant = self.plant
        now = plant.env.now
        if now <= self._window_start:
            return
        delivered = plant.assemblies_delivered
        self.rows.append(
            (
                now,
                (delivered - self._delivered_before) * 60.0 / (now - self._window_start),
                delivered,
                plant.parts_arrived,
                sum(len(q) for q in plant.warehouse),
                plant.shop_wip(),
                sum(plant.reward_total),
            )
        )
        self._window_start = now
        self._delivered_before = delivered


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def working_agvs(plant: Plant) -> int:
    """The AGVs the plant's controller drives: its ``working_agvs`` attribute, if it has one
    (single-agent learners park all but one), else the whole fleet."""
    declared = getattr(plant.controller, "working_agvs", None)
    if isinstance(declared, int) and not isinstance(declared, bool) and declared > 0:
        return min(declared, plant.n_agvs)
    return plant.n_agvs


SCORE_FIELDS = {"throughput": "throughput_credited_per_min", "flow_time": "flow_time_little_s"}
"""Per ``metrics.score``, the summary field that is the run's ``score``."""

HIGHER_IS_BETTER = {"throughput": True, "flow_time": False}
"""Per ``metrics.score``, whether a higher score is better."""


@dataclass(frozen=True, slots=True)
class WindowMeasures:
    """What the measured window (warm-up to horizon) saw, by quantities no dispatcher can
    inflate (docs/model.md §7.1 and §7.2).

    Attributes:
        credited: per type, min(deliveries, accepted arrivals, machine starts) in the window.
        arrived: parts accepted into the warehouse in the window.
        in_system_integral: the time integral of parts in the system over the window.
    """

    credited: tuple[int, ...]
    arrived: int
    in_system_integral: float


def window_measures(plant: Plant, *, warmup_s: float) -> WindowMeasures:
    """The window's counts: from the plant's warm-up mark (or from 0 when ``warmup_s`` is 0)
    to now.

    A delivery is credited only if its type's arrivals and machine starts in the window
    cover it: a backlog built up before the window (material withheld during the warm-up, or
    a full Pi held back) is then never counted, so no dispatcher gets more than the window's
    own arrivals and machine capacity allow.
    """
    n = plant.n_types
    start = plant.at_warmup if warmup_s > 0 else None
    zero = (0,) * n
    arrived0 = start.arrived if start else zero
    started0 = start.started if start else zero
    delivered0 = start.delivered if start else zero
    credited = tuple(
        min(
            plant.delivered_by_type[i] - delivered0[i],
            plant.arrived_by_type[i] - arrived0[i],
            plant.started_by_type[i] - started0[i],
        )
        for i in range(n)
    )
    return WindowMeasures(
        credited=credited,
        arrived=sum(plant.arrived_by_type) - sum(arrived0),
        in_system_integral=plant.in_system_integral()
        - (start.in_system_integral if start else 0.0),
    )


def summarize(plant: Plant, *, horizon_s: float) -> dict[str, object]:
    """The measured figures of a finished run, as JSON-ready values (times in seconds).

    ``bound_per_min`` is the ceiling of the AGVs the controller works with
    (:func:`working_agvs`); ``bound_full_fleet_per_min`` is the whole fleet's.
    ``score_name`` is the scenario's ``metrics.score`` and ``score`` its value: the credited
    throughput per minute, or the flow time by Little's law in seconds.
    """
    plant.advance_to_now()
    scenario = plant.scenario
    # A run no longer than its warm-up is measured from the start (warmup_s says so).
    warmup = scenario.metrics.warmup_s if scenario.metrics.warmup_s < horizon_s else 0.0
    n = plant.n_types
    delivered_after = int(np.searchsorted(plant.delivery_times, warmup, side="right"))
    counted = plant.assemblies_delivered - delivered_after
    measured_s = horizon_s - warmup
    throughput = counted * 60.0 / measured_s if measured_s > 0 else math.nan
    working = working_agvs(plant)
    window = (warmup, horizon_s)
    full = ceiling(scenario, plant.layout, window=window)
    bound = (
        full
        if working == plant.n_agvs
        else ceiling(scenario, plant.layout, agvs=working, window=window)
    )
    agv_shares = {}
    total_agv = sum(sum(row) for row in plant.agv_time) or 1.0
    for activity in AgvActivity:
        share = sum(row[activity] for row in plant.agv_time) / total_agv
        agv_shares[activity.name.lower()] = share
    machine_shares = []
    for i in range(n):
        total = sum(plant.machine_time[i]) or 1.0
        machine_shares.append(
            {state.name.lower(): plant.machine_time[i][state] / total for state in MachineState}
        )
    horizon = horizon_s or 1.0
    measures = window_measures(plant, warmup_s=warmup)
    credited = sum(measures.credited) * 60.0 / measured_s if measured_s > 0 else math.nan
    # Little's law over the window: mean parts in the system / arrival rate = mean time a
    # part spends in it, counting the parts not yet delivered (a dispatcher cannot shorten
    # it by leaving old parts behind).
    little = measures.in_system_integral / measures.arrived if measures.arrived else math.nan
    score_name = scenario.metrics.score
    figures: dict[str, object] = {
        "throughput_credited_per_min": credited,
        "credited_share_of_bound": credited / bound.per_min if bound.per_min > 0 else math.nan,
        "flow_time_little_s": little,
    }
    floor = flow_time_bound(scenario, plant.layout, window=window)
    # The score's bound for the leaderboard: the whole fleet's ceiling, or the flow-time bound.
    score_bound = full.per_min if score_name == "throughput" else floor
    return {
        "score_name": score_name,
        "score": figures[SCORE_FIELDS[score_name]],
        "score_bound": score_bound,
        **figures,
        "flow_time_bound_s": floor,
        "scenario": scenario.name,
        "seed": plant.seed,
        "horizon_s": horizon_s,
        "warmup_s": warmup,
        "throughput_per_min": throughput,
        "bound_per_min": bound.per_min,
        "share_of_bound": throughput / bound.per_min if bound.per_min > 0 else math.nan,
        "fleet_bound": bound.fleet_bound,
        "working_agvs": working,
        "bound_full_fleet_per_min": full.per_min,
        "assemblies_delivered": plant.assemblies_delivered,
        "assemblies_after_warmup": counted,
        "parts_arrived": plant.parts_arrived,
        "parts_rejected": plant.parts_rejected,
        "parts_in_system": plant.parts_in_system(),
        "primitive_actions": sum(plant.primitive_actions),
        "failed_actions": sum(plant.failed_actions),
        "decisions": sum(plant.decisions),
        "reward_total": sum(plant.reward_total),
        "flow_time_mean_s": _mean(plant.flow_times),
        "shop_time_mean_s": _mean(plant.shop_times),
        "wip_mean": plant.integral_wip / horizon,
        "warehouse_parts_mean": plant.integral_warehouse / horizon,
        "warehouse_parts_max": plant.max_warehouse,
        "agv_time_shares": agv_shares,
        "agv_utilisation": 1.0 - agv_shares["idle"] - agv_shares["waiting"] - agv_shares["broken"],
        "agv_availability": 1.0 - agv_shares["broken"],
        "machine_availability": float(np.mean([1.0 - m["down"] for m in machine_shares])),
        "agv_failures": sum(plant.agv_failures),
        "machine_failures": sum(plant.machine_failures),
        "machine_time_shares": machine_shares,
        "input_buffer_mean": [x / horizon for x in plant.integral_input],
        "input_buffer_max": list(plant.max_input),
        "output_buffer_mean": [x / horizon for x in plant.integral_output],
        "output_buffer_max": list(plant.max_output),
        "agv_node_time_s": {
            plant.layout.node_ids[j]: t for j, t in enumerate(plant.agv_node_time) if t > 0
        },
    }
