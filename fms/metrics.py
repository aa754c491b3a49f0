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
        per_min: the ceiling, assemblies per minute, whatever their mix (section 8.2).
        rate_limit_per_min: per type, min(arrival rate, machine rate), per minute.
        fleet_seconds: per type, the least AGV time one assembly costs, seconds.
        fleet_bound: whether the fleet, not the machines and arrivals, sets the ceiling.
        mix_per_min: the ceiling of the demanded mix (section 8.3): the most assemblies per
            minute that can be delivered with every type in its demand share.
        demand_share: per type, its share of the arrivals (the demanded mix).
        mix_fleet_bound: whether the fleet, not a type's machine or arrivals, sets
            ``mix_per_min``.
    """

    per_min: float
    rate_limit_per_min: tuple[float, ...]
    fleet_seconds: tuple[float, ...]
    fleet_bound: bool
    mix_per_min: float
    demand_share: tuple[float, ...]
    mix_fleet_bound: bool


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
    """The throughput ceilings: two small linear programmes, solved in closed form.

    Both have x_i <= min(arrival rate i, 1 / mean assembly time i) and sum x_i t_i <= N,
    where t_i is the least AGV time an assembly of type i costs: the loaded legs Load -> Di
    and Pi -> Unload, after each drop an empty leg to the nearest pick-up point (Load or any
    Pj), and four load/unload actions, every one at its mean time. ``per_min`` maximises
    sum x_i: with a single resource constraint, filling the cheapest t_i first is optimal.
    ``mix_per_min`` adds x_i = lambda s_i, every type in its demand share s_i, and maximises
    lambda: the least of u_i / s_i and N / sum s_i t_i (docs/model.md section 8.3).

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
    fleet = float(scenario.agvs.count if agvs is None else agvs)
    demand = sum(rates)
    shares = [rate / demand for rate in rates] if demand > 0 else [0.0] * n
    served = [i for i in range(n) if shares[i] > 0]
    by_rates = min((limits[i] / shares[i] for i in served), default=0.0)
    by_fleet = fleet / sum(shares[i] * costs[i] for i in served) if served else 0.0
    return Ceiling(
        per_min=total * 60.0,
        rate_limit_per_min=tuple(x * 60.0 for x in limits),
        fleet_seconds=tuple(costs),
        fleet_bound=fleet_bound,
        mix_per_min=min(by_rates, by_fleet) * 60.0,
        demand_share=tuple(shares),
        mix_fleet_bound=by_fleet < by_rates,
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
"""The first columns of ``timeseries.csv``; one row per throughput window. Per part type i
(from 1) two cumulative counts follow, ``arrived_t<i>`` (parts that arrived, refused ones
included) and ``delivered_t<i>``: the served mix over any span of windows
(:func:`timeseries_columns`)."""


def timeseries_columns(n_types: int) -> tuple[str, ...]:
    """Every column of a plant run's ``timeseries.csv`` with ``n_types`` part types."""
    per_type = [f"arrived_t{i + 1}" for i in range(n_types)]
    per_type += [f"delivered_t{i + 1}" for i in range(n_types)]
    return (*TIMESERIES_COLUMNS, *per_type)


class TimeseriesRecorder:
    """Records one row of :func:`timeseries_columns` at the end of every throughput window.

    Start ``process()`` as a SimPy process; call ``sample()`` once the run has stopped, to
    close the last window (a run stopped at a window's end has not yet processed that
    window's event; a horizon that is no multiple of the window leaves a shorter last one).

    Attributes:
        rows: the rows recorded so far.
        columns: their column names.
    """

    def __init__(self, plant: Plant, window_s: float) -> None:
        self.plant = plant
        self.columns = timeseries_columns(plant.n_types)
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
                *plant.offered_by_type,
                *plant.delivered_by_type,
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


SCORE_FIELDS = {"throughput": "throughput_mix_per_min", "flow_time": "flow_time_little_s"}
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
        offered: per type, parts that arrived in the window, refused ones included.
        delivered: per type, assemblies delivered in the window (not credited).
    """

    credited: tuple[int, ...]
    arrived: int
    in_system_integral: float
    offered: tuple[int, ...]
    delivered: tuple[int, ...]

    @property
    def served_share(self) -> tuple[float, ...]:
        """Per type, the credited deliveries over the parts that arrived (NaN for a type
        that had no arrivals in the window)."""
        return tuple(
            c / a if a > 0 else math.nan for c, a in zip(self.credited, self.offered, strict=True)
        )

    def mix_count(self) -> float:
        """Assemblies of the demanded mix delivered in the window: the total arrivals times
        the worst-served type's share (docs/model.md section 7.2). A type left unserved
        makes it 0; a dispatcher that delivers every type in proportion scores its total."""
        shares = [x for x in self.served_share if not math.isnan(x)]
        return sum(self.offered) * min(shares) if shares else 0.0

    def underserved(self) -> tuple[int, ...]:
        """The types (numbered from 1) served below half the overall served share (their share
        of the deliveries is below half their share of the demand), or not at all."""
        total = sum(self.offered)
        if total == 0:
            return ()
        overall = sum(self.credited) / total
        return tuple(
            i + 1
            for i, share in enumerate(self.served_share)
            if not math.isnan(share) and (share < 0.5 * overall or share == 0.0)
        )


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
    offered0 = start.offered if start else zero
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
        offered=tuple(plant.offered_by_type[i] - offered0[i] for i in range(n)),
        delivered=tuple(plant.delivered_by_type[i] - delivered0[i] for i in range(n)),
    )


def summarize(plant: Plant, *, horizon_s: float) -> dict[str, object]:
    """The measured figures of a finished run, as JSON-ready values (times in seconds).

    ``bound_per_min`` is the ceiling of the AGVs the controller works with
    (:func:`working_agvs`); ``bound_full_fleet_per_min`` is the whole fleet's.
    ``score_name`` is the scenario's ``metrics.score`` and ``score`` its value: the demanded
    mix delivered per minute (docs/model.md section 7.2), or the flow time by Little's law in
    seconds. ``throughput_per_min`` (every delivery, the paper's measure) and
    ``throughput_credited_per_min`` (section 7.1) stay beside it, with the served mix:
    ``arrivals_by_type``, ``delivered_by_type``, ``served_share_by_type`` and
    ``underserved_types``.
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
    per_window_min = 60.0 / measured_s if measured_s > 0 else math.nan
    credited = sum(measures.credited) * per_window_min
    mix = measures.mix_count() * per_window_min
    # Little's law over the window: mean parts in the system / arrival rate = mean time a
    # part spends in it, counting the parts not yet delivered (a dispatcher cannot shorten
    # it by leaving old parts behind).
    little = measures.in_system_integral / measures.arrived if measures.arrived else math.nan
    score_name = scenario.metrics.score
    figures: dict[str, object] = {
        "throughput_mix_per_min": mix,
        "mix_share_of_bound": mix / bound.mix_per_min if bound.mix_per_min > 0 else math.nan,
        "bound_mix_per_min": bound.mix_per_min,
        "throughput_credited_per_min": credited,
        "credited_share_of_bound": credited / bound.per_min if bound.per_min > 0 else math.nan,
        "flow_time_little_s": little,
    }
    floor = flow_time_bound(scenario, plant.layout, window=window)
    # The score's bound for the leaderboard: the whole fleet's mix ceiling, or the flow-time
    # bound.
    score_bound = full.mix_per_min if score_name == "throughput" else floor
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
        "bound_mix_full_fleet_per_min": full.mix_per_min,
        "arrivals_by_type": list(measures.offered),
        "delivered_by_type": list(measures.delivered),
        "served_share_by_type": list(measures.served_share),
        "served_share_min": min(
            (x for x in measures.served_share if not math.isnan(x)), default=math.nan
        ),
        "underserved_types": list(measures.underserved()),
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
