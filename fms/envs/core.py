"""What the environments share: argument checks, the observation, the action masks, the text view.

An ``Observer`` turns a plant's public state into the observation of one AGV (a flat vector of
small integers, ``observation_fields`` names each entry) and the mask of the actions that would
succeed now. The environments hand out fresh arrays, so an observation a learner keeps never
changes under it; ``fill_observation`` writes into a caller's buffer instead (a row of a batch).
"""

from __future__ import annotations

import difflib
import inspect
import math
import os
from collections import deque
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

from fms.actions import EMPTY, Primitive, n_primitive_actions, n_tasks, primitive_name, task_name
from fms.control import Level
from fms.layout import Heading, Layout
from fms.plant import Plant
from fms.scenario import Scenario, check_layout, load_scenario, replace_in

RENDER_MODES = ("ansi", "rgb_array")
"""The render modes both environments support."""

DEFAULT_HORIZON_S = 20_000.0
"""Default episode length in simulated seconds: the CLI's default horizon."""


_UNLOAD = int(Primitive.UNLOAD)
_FIRST_LOAD = int(Primitive.LOAD)


def resolve_level(level: Level | str) -> Level:
    """The ``Level`` named by ``level``; a clear error naming the allowed values otherwise."""
    try:
        return Level(level)
    except ValueError:
        allowed = ", ".join(repr(item.value) for item in Level)
        raise ValueError(f"level must be one of {allowed} (got {level!r})") from None


def resolve_scenario(scenario: Scenario | str | os.PathLike[str]) -> Scenario:
    """A scenario object, a built-in scenario name or a path to a scenario TOML file."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str | os.PathLike):
        return load_scenario(scenario)
    raise TypeError(
        "scenario must be a built-in scenario name, a path to a scenario TOML file or a "
        f"fms.scenario.Scenario (got {type(scenario).__name__} {scenario!r})"
    )


def one_agv(scenario: Scenario) -> Scenario:
    """``scenario`` with its first AGV only (unchanged if it has one); the name says so."""
    if scenario.agvs.count == 1:
        return scenario
    return replace_in(
        scenario,
        **{
            "name": f"{scenario.name}-1agv",
            "agvs.count": 1,
            # [] (the layout's default starts) stays []: its first place is the first AGV's.
            "agvs.start": scenario.agvs.start[:1],
        },
    )


def check_kwargs(cls: type, kwargs: Mapping[str, Any]) -> None:
    """Reject any of ``kwargs`` (the ``**unknown`` of ``cls``), naming it and the allowed ones."""
    allowed = [
        name
        for name, parameter in inspect.signature(cls).parameters.items()
        if parameter.kind is inspect.Parameter.KEYWORD_ONLY
    ]
    for key in kwargs:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise TypeError(
                f"{cls.__name__}: unknown argument {key!r}{hint} (allowed: {', '.join(allowed)})"
            )


def check_horizon(horizon_s: object) -> float:
    """``horizon_s`` as a float if it is a positive finite number of seconds.

    Validators take ``object``: compiled (setup.py), a typed parameter would refuse a wrong
    type itself, with a message that names no argument."""
    if isinstance(horizon_s, bool) or not isinstance(horizon_s, int | float):
        raise TypeError(f"horizon_s must be a number of seconds (got {horizon_s!r})")
    if not (horizon_s > 0 and math.isfinite(horizon_s)):
        raise ValueError(f"horizon_s must be a positive finite number of seconds (got {horizon_s})")
    return float(horizon_s)


def check_render_mode(render_mode: object) -> str | None:
    """``render_mode`` if it is None or one of ``RENDER_MODES``."""
    if render_mode is None:
        return None
    if not isinstance(render_mode, str) or render_mode not in RENDER_MODES:
        allowed = ", ".join(repr(mode) for mode in RENDER_MODES)
        raise ValueError(f"render_mode must be None or one of {allowed} (got {render_mode!r})")
    return render_mode


def check_seed(seed: Any) -> int | None:
    """``seed`` if it is None or a non-negative int (what ``numpy.random.SeedSequence`` takes)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be None or a non-negative int (got {seed!r})")
    return int(seed)


def episode_seed(rng: np.random.Generator) -> int:
    """A plant seed drawn from the environment's generator, for a reset without a seed."""
    return int(rng.integers(2**63 - 1))


class Observer:
    """The observation and action mask of each AGV of one plant.

    The observation vector, in order (``observation_fields`` gives names and sizes):

    * ``location``: the AGV's node index (``layout.node_ids`` names it);
    * ``heading``: its compass heading (``fms.layout.Heading``: 0 north .. 3 west);
    * ``load``: its load status: 0 empty, i part i, n + i assembly i;
    * ``D1``..``Dn``, ``P1``..``Pn``: the parts in each input buffer and assemblies in each
      output buffer;
    * ``has1``..``hasn``: whether the warehouse holds a part of each type (the paper's state);
    * ``stock1``..``stockn``: how many, capped at ``count_cap``;
    * ``open1``..``open2n``: whether each request is open (request r + 1, i.e. the request
      that task r + 1 serves: DM1..DMn, then DA1..DAn);
    * ``other1_task``.. then ``other1_action``..: the other AGVs, in the order k + 1, k + 2, ...
      (cyclic, so the vector means the same for every AGV): each one's task + 1 (0 before its
      first task; a primitive-level AGV has none unless its controller declares them) and the
      primitive it is executing now + 1 (0 while it decides).

    Action masks mark the actions that would succeed now. At task level: idle, and every task
    whose request is open (an empty AGV); an AGV still carrying a load (only after a task
    chosen against the mask failed) may only idle or deliver it. At primitive level: idle; a
    move where the layout has a branch; unload where the load may be put down (its Di with a
    free slot, or Unload for an assembly); load-i where an item of type i waits unclaimed
    (part i at Load, the assembly at Pi). The primitive mask assumes the AGV holds no claims
    (the environment never declares tasks at primitive level); an AGV's own claim, made by a
    controller calling ``Plant.declare_task``, may make a load succeed that the mask rules out.

    Args:
        plant_scenario: the scenario the plants are built from.
        layout: its layout.
        level: the environment's action level.
        count_cap: the cap of the warehouse counts ``stock1..stockn``.
    """

    def __init__(
        self, plant_scenario: Scenario, layout: Layout, *, level: Level, count_cap: int
    ) -> None:
        if isinstance(count_cap, bool) or not isinstance(count_cap, int) or count_cap < 1:
            raise ValueError(f"count_cap must be an int >= 1 (got {count_cap!r})")
        # At make(), not at the first reset: a scenario that does not fit its layout.
        check_layout(plant_scenario, layout, source=f"scenario {plant_scenario.name!r}")
        n = self.n_types = plant_scenario.n_types
        m = self.n_agvs = plant_scenario.agvs.count
        self.level = level
        self.layout = layout
        self.count_cap = count_cap
        self.n_actions = n_tasks(n) if level == Level.TASK else n_primitive_actions(n)
        n_prim = n_primitive_actions(n)
        in_cap = plant_scenario.machines.input_capacity
        out_cap = plant_scenario.machines.output_capacity
        fields: list[tuple[str, int]] = [
            ("location", len(layout.node_ids)),
            ("heading", len(Heading)),
            ("load", 2 * n + 1),
        ]
        fields += [(f"D{i + 1}", in_cap + 1) for i in range(n)]
        fields += [(f"P{i + 1}", out_cap + 1) for i in range(n)]
        fields += [(f"has{i + 1}", 2) for i in range(n)]
        fields += [(f"stock{i + 1}", count_cap + 1) for i in range(n)]
        fields += [(f"open{r + 1}", 2) for r in range(2 * n)]
        fields += [(f"other{j}_task", n_tasks(n) + 1) for j in range(1, m)]
        fields += [(f"other{j}_action", n_prim + 1) for j in range(1, m)]
        self.observation_fields: tuple[tuple[str, int], ...] = tuple(fields)
        """(name, number of values) of each observation entry, in order."""
        self.observation_space = gymnasium.spaces.Dict(
            {
                "observation": gymnasium.spaces.MultiDiscrete(
                    [size for _, size in fields], dtype=np.int64
                ),
                "action_mask": gymnasium.spaces.Box(0, 1, (self.n_actions,), dtype=np.int8),
            }
        )
        self.action_space = gymnasium.spaces.Discrete(self.n_actions)
        state_fields: list[tuple[str, int]] = []
        for k in range(m):
            state_fields += [
                (f"agv{k}_location", len(layout.node_ids)),
                (f"agv{k}_heading", len(Heading)),
                (f"agv{k}_load", 2 * n + 1),
                (f"agv{k}_task", n_tasks(n) + 1),
                (f"agv{k}_action", n_prim + 1),
            ]
        state_fields += fields[3 : 3 + 6 * n]  # buffers, warehouse, requests
        self.state_fields: tuple[tuple[str, int], ...] = tuple(state_fields)
        """(name, number of values) of each entry of the global state, in order."""
        self.state_space = gymnasium.spaces.MultiDiscrete(
            [size for _, size in state_fields], dtype=np.int64
        )

        stations = layout.stations
        self._load_node = stations["Load"]
        self._unload_node = stations["Unload"]
        self._drop_at = [-1] * len(layout.node_ids)
        self._pick_at = [-1] * len(layout.node_ids)
        for i in range(n):
            self._drop_at[stations[f"D{i + 1}"]] = i
            self._pick_at[stations[f"P{i + 1}"]] = i
        # [node][heading] -> (left ok, forward ok, right ok), the mask's move entries.
        self._moves = [
            [tuple(succ >= 0 for succ in turns) for turns in per_heading]
            for per_heading in layout.branch
        ]
        # [node, heading] -> the primitive mask of an AGV there away from any load or unload
        # point: its moves and idle. mask_array copies a row and adds loads and unloads.
        self._move_rows = np.zeros((len(layout.node_ids), len(Heading), self.n_actions), np.int8)
        for node, per_heading in enumerate(self._moves):
            for heading, moves in enumerate(per_heading):
                self._move_rows[node, heading, :3] = moves
                self._move_rows[node, heading, Primitive.IDLE] = 1
        # Each row's copy method, bound once: copying a row costs less than indexing the 3-D
        # array, and a call of the bound method skips the method's look-up by name.
        self._move_mask_copies = [[row.copy for row in per_node] for per_node in self._move_rows]
        self._task_level = level == Level.TASK
        self._at_station = [False] * len(layout.node_ids)
        for node in stations.values():
            self._at_station[node] = True
        # Per AGV, the other AGVs in cyclic order.
        self._others = [[(k + j) % m for j in range(1, m)] for k in range(m)]
        self._input_capacity = in_cap
        self.plant: Plant | None = None
        self._queues: list[deque[Any]] = []
        self._shared: list[int] = []
        self._shared_version = -1
        # An observation vector with the shared entries of the current levels; each
        # observation writes the AGV's own entries and the others' into it (every one of
        # them, whichever AGV observes) and hands out a copy: that costs less than
        # converting a whole list. Written through a memoryview kept for it: an item set
        # there packs the int straight into the buffer, half the cost of ndarray's own item
        # set (measured in instructions), and a view made at each observation costs as much
        # as four item sets.
        self._template = np.zeros(len(fields), np.int64)
        self._entries = self._template.data
        self._copy_template = self._template.copy
        self._others_at = 3 + 6 * n
        # Per AGV, (entry of the other's task, entry of its action, the other AGV).
        self._other_entries = [
            [(3 + 6 * n + i, 3 + 6 * n + m - 1 + i, j) for i, j in enumerate(others)]
            for others in self._others
        ]

    def bind(self, plant: Plant) -> None:
        """Observe ``plant`` from now on (one per episode)."""
        self.plant = plant
        # Rule: the plant never replaces its queue objects, only appends and pops, so one
        # list of them read with map(len, ...) gives every buffer and stock level at once.
        self._queues = [*plant.input_buffer, *plant.output_buffer]
        # A new plant counts its levels_version from 0 again: nothing cached holds for it.
        self._shared_version = -1

    def _shared_values(self) -> list[int]:
        """The entries every AGV's observation shares (buffers, warehouse, requests).

        Kept until the plant's ``levels_version`` moves. Rule: every change of a warehouse,
        Di or Pi level or of a request's state moves it (the plant refreshes the requests,
        which moves it, after each such change), and many decisions come between two
        level changes, so most observations reuse the list.
        """
        plant = self.plant
        assert plant is not None, "bind() first"
        version = plant.levels_version
        if version == self._shared_version:
            return self._shared
        cap = self.count_cap
        stock = [len(queue) for queue in plant.warehouse]
        # One list display: measurably cheaper than extending a list piece by piece.
        shared = self._shared = [
            *map(len, self._queues),
            *[c > 0 for c in stock],
            *[c if c < cap else cap for c in stock],
            *[since >= 0.0 for since in plant.request_since],
        ]
        self._shared_version = version
        self._template[3 : self._others_at] = shared
        return shared

    # ------------------------------------------------------------------ observation

    def observation(self, k: int) -> dict[str, np.ndarray]:
        """AGV ``k``'s observation and action mask now, as fresh arrays."""
        # The arrays handed out must be fresh, since learners keep observations. The shared
        # entries (buffers, warehouse, requests) change at level changes only, so they come
        # with the copy of the template; only the AGV's own and the others' entries are
        # written (measured: a copy and nine writes against converting 33 Python ints).
        plant = self.plant
        assert plant is not None, "bind() first"
        if plant.levels_version != self._shared_version:
            self._shared_values()
        entries = self._entries
        entries[0] = plant.agv_location[k]
        entries[1] = plant.agv_heading[k]
        entries[2] = plant.agv_load[k]
        task = plant.agv_task
        action = plant.agv_action
        for task_at, action_at, j in self._other_entries[k]:
            entries[task_at] = task[j] + 1
            entries[action_at] = action[j] + 1
        vector = self._copy_template()
        if not self._task_level:
            loc = plant.agv_location[k]
            if not self._at_station[loc]:
                # mask_array's common case, inline: moves and idle only.
                return {
                    "observation": vector,
                    "action_mask": self._move_mask_copies[loc][plant.agv_heading[k]](),
                }
        return {"observation": vector, "action_mask": self.mask_array(k)}

    def mask_array(self, k: int) -> np.ndarray:
        """AGV ``k``'s action mask as a fresh int8 array (``mask_values`` as an array)."""
        plant = self.plant
        assert plant is not None, "bind() first"
        if self._task_level:
            return np.array(self.mask_values(k), dtype=np.int8)
        loc = plant.agv_location[k]
        # Moves and idle as the layout allows them: a precomputed row. Away from every
        # station nothing else can succeed; at one, the loads and the unload that would
        # succeed are marked as mask_values marks them.
        mask = self._move_mask_copies[loc][plant.agv_heading[k]]()
        if not self._at_station[loc]:
            return mask
        load = plant.agv_load[k]
        if load == EMPTY:
            if loc == self._load_node:
                claimed = plant.warehouse_claimed
                for i, queue in enumerate(plant.warehouse):
                    if len(queue) > claimed[i]:
                        mask[_FIRST_LOAD + i] = 1
            else:
                i = self._pick_at[loc]
                if i >= 0 and len(plant.output_buffer[i]) > plant.output_claimed[i]:
                    mask[_FIRST_LOAD + i] = 1
        elif load > self.n_types:
            if loc == self._unload_node:
                mask[_UNLOAD] = 1
        else:
            i = load - 1
            if (
                self._drop_at[loc] == i
                and len(plant.input_buffer[i]) + plant.input_reserved[i] < self._input_capacity
            ):
                mask[_UNLOAD] = 1
        return mask

    def fill_observation(self, k: int, out: np.ndarray) -> np.ndarray:
        """Write AGV ``k``'s observation vector into ``out`` (e.g. a row of a batch); return it."""
        out[:] = self.observation_values(k)
        return out

    def fill_mask(self, k: int, out: np.ndarray) -> np.ndarray:
        """Write AGV ``k``'s action mask into ``out``; return it."""
        out[:] = self.mask_values(k)
        return out

    def observation_values(self, k: int) -> list[int]:
        """AGV ``k``'s observation vector as a list (``observation_fields`` names the entries)."""
        plant = self.plant
        assert plant is not None, "bind() first"
        shared = (
            self._shared
            if plant.levels_version == self._shared_version
            else self._shared_values()
        )
        others = self._others[k]
        task = plant.agv_task
        action = plant.agv_action
        # One list display: measurably cheaper than extending a list piece by piece.
        return [
            plant.agv_location[k],
            plant.agv_heading[k],
            plant.agv_load[k],
            *shared,
            *[task[j] + 1 for j in others],
            *[action[j] + 1 for j in others],
        ]

    def mask_values(self, k: int) -> list[bool]:
        """AGV ``k``'s action mask as a list of booleans, one per action code."""
        plant = self.plant
        assert plant is not None, "bind() first"
        load = plant.agv_load[k]
        if self.level == Level.TASK:
            if load == EMPTY:
                return [True, *[since >= 0.0 for since in plant.request_since]]
            # The task code that delivers a load equals its load status (fms.actions).
            deliver = [False] * self.n_actions
            deliver[0] = deliver[load] = True
            return deliver
        loc = plant.agv_location[k]
        n = self.n_types
        mask: list[bool] = [*self._moves[loc][plant.agv_heading[k]], False, True]
        if load == EMPTY:
            if loc == self._load_node:
                claimed = plant.warehouse_claimed
                mask += [len(q) > claimed[i] for i, q in enumerate(plant.warehouse)]
            else:
                loads = [False] * n
                i = self._pick_at[loc]
                if i >= 0:
                    loads[i] = len(plant.output_buffer[i]) > plant.output_claimed[i]
                mask += loads
        else:
            mask += [False] * n
            if load > n:
                mask[_UNLOAD] = loc == self._unload_node
            else:
                i = load - 1
                mask[_UNLOAD] = self._drop_at[loc] == i and (
                    len(plant.input_buffer[i]) + plant.input_reserved[i] < self._input_capacity
                )
        return mask

    def state(self) -> np.ndarray:
        """The global state (``state_fields``): every AGV, the buffers, warehouse, requests."""
        plant = self.plant
        assert plant is not None, "bind() first"
        values: list[int] = []
        for k in range(self.n_agvs):
            values += [
                plant.agv_location[k],
                plant.agv_heading[k],
                plant.agv_load[k],
                plant.agv_task[k] + 1,
                plant.agv_action[k] + 1,
            ]
        values += self.observation_values(0)[3 : 3 + 6 * self.n_types]
        return np.array(values, dtype=np.int64)

    # ------------------------------------------------------------------ views

    def action_name(self, action: int) -> str:
        """The name of an action code of this level: ``"DM2"``, ``"load-3"``, ..."""
        if self.level == Level.TASK:
            return task_name(action, self.n_types)
        return primitive_name(action)

    def buffer_levels(self) -> dict[str, int]:
        """Station name -> items there now: D1..Dn, P1..Pn, and the parts waiting at Load."""
        plant = self.plant
        assert plant is not None, "bind() first"
        levels = {f"D{i + 1}": len(q) for i, q in enumerate(plant.input_buffer)}
        levels.update({f"P{i + 1}": len(q) for i, q in enumerate(plant.output_buffer)})
        levels["Load"] = sum(len(q) for q in plant.warehouse)
        return levels


def info_of(plant: Plant) -> dict[str, float | int]:
    """What ``infos`` carry: simulated time, deliveries and throughput per minute so far."""
    now = float(plant.env._now)  # the attribute: Environment.now is a Python property
    delivered = plant.assemblies_delivered
    return {
        "time_s": now,
        "assemblies_delivered": delivered,
        "throughput_per_min": delivered * 60.0 / now if now > 0.0 else 0.0,
    }


def ansi_text(observer: Observer, plant: Plant, names: Mapping[int, str]) -> str:
    """A text view of the plant now: time, AGVs, buffers, warehouse and throughput."""
    n = plant.n_types
    info = info_of(plant)
    node_ids = plant.layout.node_ids
    lines = [
        f"t = {plant.env.now:.3f} s   delivered {plant.assemblies_delivered}   "
        f"throughput {info['throughput_per_min']:.2f}/min   arrived {plant.parts_arrived}"
    ]
    for k in range(plant.n_agvs):
        load = plant.agv_load[k]
        carrying = (
            "empty" if load == EMPTY else (f"part {load}" if load <= n else f"assembly {load - n}")
        )
        task = plant.agv_task[k]
        action = plant.agv_action[k]
        lines.append(
            f"  {names[k]:<7} at {node_ids[plant.agv_location[k]]:<9} "
            f"heading {Heading(plant.agv_heading[k]).name.lower():<5} {carrying:<11} "
            f"task {task_name(task, n) if task >= 0 else '-':<5} "
            f"doing {primitive_name(action) if action >= 0 else 'deciding'}"
        )
    levels = observer.buffer_levels()
    lines.append(
        "  buffers  "
        + "  ".join(
            f"D{i + 1} {levels[f'D{i + 1}']} P{i + 1} {levels[f'P{i + 1}']}" for i in range(n)
        )
    )
    lines.append(
        "  warehouse " + "  ".join(f"type {i + 1}: {len(q)}" for i, q in enumerate(plant.warehouse))
    )
    lines.append(
        "  open requests: "
        + (", ".join(task_name(r + 1, n) for r in plant.open_requests()) or "none")
    )
    return "\n".join(lines) + "\n"


def rgb_frame(observer: Observer, plant: Plant) -> np.ndarray:
    """The plant drawn with matplotlib (AGVs, loads, buffer levels) as an RGB array (H, W, 3).

    The layout drawing is ``fms.drawing.draw_plant`` (the report draws the same), imported here
    so that the environments need matplotlib only when a frame is drawn.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from fms.drawing import draw_plant

    figure = Figure(figsize=(7.0, 5.0), dpi=80)
    FigureCanvasAgg(figure)
    ax = figure.add_subplot()
    draw_plant(
        ax,
        plant.layout,
        agvs=list(zip(plant.agv_location, plant.agv_load, strict=True)),
        buffers=observer.buffer_levels(),
    )
    info = info_of(plant)
    ax.set_title(
        f"t = {plant.env.now:.1f} s   delivered {plant.assemblies_delivered}   "
        f"{info['throughput_per_min']:.2f}/min",
        fontsize=9,
    )
    figure.tight_layout()
    canvas = figure.canvas
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())  # type: ignore[attr-defined]
    return np.array(rgba[:, :, :3])
