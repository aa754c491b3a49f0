"""The dispatching rules later work found strongest: nearest vehicle, reassignment, attributes.

Each rule is defined, with its source and how it maps onto this plant, in docs/model.md
section 6.2. They use the two optional parts of the decision interface (``fms.control``): a
controller's ``request_opened(request)`` hears of every request as it opens, and
``Plant.divert`` sends an idle AGV, or an empty one on its way to a pick-up, to another task.
A vehicle that becomes free still picks its next request through ``decide``, as the 1984
vehicle-initiated rules do.

Sources (the tags and what is unconfirmed: docs/model.md section 6.2):

- P. J. Egbelu and J. M. A. Tanchoco (1984), "Characterization of automatic guided vehicle
  dispatching rules", IJPR 22(3), 359-374: work-centre-initiated rules, NV among them.
- T. Le-Anh and M. B. M. de Koster (2005), "On-line dispatching rules for vehicle-based
  internal transport systems", IJPR 43(8), 1711-1728: reassigning moving vehicles, and
  multi-attribute dispatching with reassignment best overall.
- Y. A. Bozer and C.-K. Yen (1996), "Intelligent dispatching rules for trip-based material
  handling systems", J. Manufacturing Systems 15(4): modified STTF (MOD STTF).
- B. H. Jeong and S. U. Randhawa (2001), "A multi-attribute dispatching rule for automated
  guided vehicle systems", IJPR 39(13), 2817-2832: the attributes used here.
"""

from __future__ import annotations

from collections.abc import Mapping

from dispatchers.base import TaskRule
from fms.actions import IDLE_TASK
from fms.plant import Plant

VEHICLE_RULES = ("fcfs", "sttf")
"""What ``NearestVehicleFirst`` does when a vehicle becomes free (its ``vehicle_rule``)."""


def _oldest(plant: Plant, requests: list[int]) -> int:
    since = plant.request_since
    return min(requests, key=lambda r: (since[r], r))


def _nearest(plant: Plant, node: int, requests: list[int]) -> int:
    since = plant.request_since
    row = plant.layout.distance[node]
    pickup = plant.request_pickup_node
    return min(requests, key=lambda r: (row[pickup(r)], since[r], r))


class _Reacting(TaskRule):
    """A rule that also acts when a request opens; counts the AGVs it diverts."""

    def stats(self) -> dict[str, int]:
        """The run's diversions (``summary.json``'s ``dispatcher_stats``)."""
        return {"diversions": self.plant.diversions if self.plant is not None else 0}

    def _nearest_idle(self, request: int) -> tuple[int, int] | None:
        """(moves, AGV) of the idle AGV nearest the request's pick-up; None if none idles."""
        plant = self.plant
        assert plant is not None
        pickup = plant.request_pickup_node(request)
        distance = plant.layout.distance
        best: tuple[int, int] | None = None
        for k in range(plant.n_agvs):
            if plant.agv_task[k] == IDLE_TASK and plant.divertible(k):
                candidate = (distance[plant.agv_location[k]][pickup], k)
                if best is None or candidate < best:
                    best = candidate
        return best


class NearestVehicleFirst(_Reacting):
    """NV / NVF (nearest vehicle first), work-centre-initiated (Egbelu & Tanchoco 1984).

    When a request opens while AGVs idle, the idle AGV nearest its pick-up point (moves along
    the guide path; ties: lowest AGV id) takes it at once. A request that opens while none
    idles waits; a vehicle that becomes free then picks by ``vehicle_rule``: ``"fcfs"`` (the
    oldest request; Egbelu and Tanchoco's NV pairs with modified FCFS never locked the shop)
    or ``"sttf"`` (the nearest pick-up).

    Args:
        vehicle_rule: the vehicle-initiated half of the rule pair, one of ``VEHICLE_RULES``.
    """

    def __init__(self, *, vehicle_rule: str = "fcfs") -> None:
        super().__init__()
        if vehicle_rule not in VEHICLE_RULES:
            raise ValueError(
                f"vehicle_rule {vehicle_rule!r} is not one of {', '.join(VEHICLE_RULES)}"
            )
        self.vehicle_rule = vehicle_rule

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        if self.vehicle_rule == "sttf":
            return _nearest(plant, plant.agv_location[agv], requests)
        return _oldest(plant, requests)

    def request_opened(self, request: int) -> None:
        """Send the nearest idle AGV, if any, to the request that has just opened."""
        best = self._nearest_idle(request)
        if best is not None:
            assert self.plant is not None
            self.plant.divert(best[1], request + 1)


class ReassigningSTTF(_Reacting):
    """STTF with reassignment of empty vehicles (Le-Anh & De Koster 2005).

    A vehicle that becomes free takes the nearest pick-up (STTF, as ``nsf-v0``). When a
    request opens, the vehicle that reaches its pick-up in fewest moves takes it: an idle one,
    or an empty one on its way to another pick-up that the new one is at least ``min_gain``
    moves nearer to than its current one (counted from the node it is moving to); ties go to
    an idle AGV, then the lowest id. A reassigned vehicle's request reopens and is offered the
    same way.

    Args:
        min_gain: moves a diversion must save, at least 1, so that two vehicles never swap
            back and forth.
    """

    def __init__(self, *, min_gain: int = 1) -> None:
        super().__init__()
        if isinstance(min_gain, bool) or not (isinstance(min_gain, int) and min_gain >= 1):
            raise ValueError(f"min_gain must be an integer >= 1 (got {min_gain!r})")
        self.min_gain = min_gain

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        return _nearest(plant, plant.agv_location[agv], requests)

    def request_opened(self, request: int) -> None:
        """Send the vehicle that reaches the new request first, idle or diverted."""
        plant = self.plant
        assert plant is not None
        pickup = plant.request_pickup_node(request)
        distance = plant.layout.distance
        best: tuple[int, int, int] | None = None
        for k in range(plant.n_agvs):
            if not plant.divertible(k):
                continue
            task = plant.agv_task[k]
            if task == IDLE_TASK:
                candidate = (distance[plant.agv_location[k]][pickup], 0, k)
            else:
                node = plant.agv_next_node(k)
                moves = distance[node][pickup]
                if distance[node][plant.request_pickup_node(task - 1)] - moves < self.min_gain:
                    continue
                candidate = (moves, 1, k)
            if best is None or candidate < best:
                best = candidate
        if best is not None:
            plant.divert(best[2], request + 1)


class ModifiedSTTF(ReassigningSTTF):
    """MOD STTF (Bozer & Yen 1996): STTF with reassignment both ways.

    As ``ReassigningSTTF`` when a request opens. When a vehicle becomes free it may also take
    over a request an empty vehicle is on its way to, if it reaches that pick-up at least
    ``min_gain`` moves sooner; the vehicle it relieves asks again at the node it reaches (the
    abandoned request "goes to a closer device"). Among open and taken-over requests the
    nearest wins; ties: an open one, then the oldest, then the lowest id.
    """

    def decide(self, agv: int) -> int:
        plant = self.plant
        assert plant is not None, "bind() first"
        since = plant.request_since
        distance = plant.layout.distance
        row = distance[plant.agv_location[agv]]
        pickup = plant.request_pickup_node
        best: tuple[int, int, float, int] | None = None
        for r in range(len(since)):
            if since[r] >= 0.0:
                candidate = (row[pickup(r)], 0, since[r], r)
                if best is None or candidate < best:
                    best = candidate
        holder = -1
        for k in range(plant.n_agvs):
            task = plant.agv_task[k]
            if k == agv or task == IDLE_TASK or not plant.divertible(k):
                continue
            r = task - 1
            if since[r] >= 0.0:
                continue  # still open: the free vehicle can take it without anyone leaving
            moves = row[pickup(r)]
            if moves + self.min_gain > distance[plant.agv_next_node(k)][pickup(r)]:
                continue
            candidate = (moves, 1, 0.0, r)
            if best is None or candidate < best:
                best, holder = candidate, k
        if best is None:
            return IDLE_TASK
        if best[1] == 1:
            plant.divert(holder, None)  # releases the request, which this vehicle now takes
        return best[3] + 1


MULTI_ATTRIBUTE_WEIGHTS: Mapping[str, float] = {"distance": 0.5, "urgency": 0.3, "age": 0.2}
"""Default weights of ``MultiAttribute`` (ours: the sources' weights are not known)."""


class MultiAttribute(ReassigningSTTF):
    """Multi-attribute dispatching with reassignment (Le-Anh & De Koster 2005).

    A vehicle that becomes free scores every open request by a weighted sum of three
    attributes, each min-max normalised over the open requests, and takes the highest
    (ties: the oldest, then the lowest id). The attributes, after Jeong & Randhawa (2001):

    - ``distance``: moves from the vehicle to the pick-up point (fewer is better);
    - ``urgency``: for an assembly request at Pi, the share of Pi that is full (a full Pi
      blocks Mi); for a material request of type i, the share of Di that is free and
      unreserved (an empty Di starves Mi);
    - ``age``: seconds since the request opened.

    When a request opens it is handled as by ``ReassigningSTTF`` (the nearest vehicle, idle
    or reassigned), or with ``reassign = false`` by the nearest idle vehicle only.

    Args:
        weights: per attribute name, its weight (missing ones keep the default
            ``MULTI_ATTRIBUTE_WEIGHTS``); non-negative.
        reassign: divert empty vehicles on their way to a pick-up, not only idle ones.
        min_gain: as for ``ReassigningSTTF``.
    """

    def __init__(
        self,
        *,
        weights: Mapping[str, float] | None = None,
        reassign: bool = True,
        min_gain: int = 1,
    ) -> None:
        super().__init__(min_gain=min_gain)
        merged = dict(MULTI_ATTRIBUTE_WEIGHTS)
        if weights is not None and not isinstance(weights, Mapping):
            raise ValueError(
                f"weights must be a table of attribute = weight (got {weights!r}); "
                f"attributes: {', '.join(MULTI_ATTRIBUTE_WEIGHTS)}"
            )
        for name, value in (weights or {}).items():
            if name not in MULTI_ATTRIBUTE_WEIGHTS:
                raise ValueError(
                    f"weights: unknown attribute {name!r} "
                    f"(allowed: {', '.join(MULTI_ATTRIBUTE_WEIGHTS)})"
                )
            if isinstance(value, bool) or not (isinstance(value, int | float) and value >= 0):
                raise ValueError(f"weights.{name} must be a number >= 0 (got {value!r})")
            merged[name] = float(value)
        self.weights = merged
        if not isinstance(reassign, bool):  # a string such as "false" would read as true
            raise ValueError(f"reassign must be true or false (got {reassign!r})")
        self.reassign = reassign

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        if len(requests) == 1:
            return requests[0]
        n = plant.n_types
        since = plant.request_since
        row = plant.layout.distance[plant.agv_location[agv]]
        now = plant.now
        distance, urgency, age = [], [], []
        for r in requests:
            distance.append(float(row[plant.request_pickup_node(r)]))
            if r < n:
                free = plant.input_capacity - len(plant.input_buffer[r]) - plant.input_reserved[r]
                urgency.append(free / plant.input_capacity)
            else:
                urgency.append(len(plant.output_buffer[r - n]) / plant.output_capacity)
            age.append(now - since[r])
        w = self.weights
        scores = [
            w["distance"] * (1.0 - d) + w["urgency"] * u + w["age"] * a
            for d, u, a in zip(_scaled(distance), _scaled(urgency), _scaled(age), strict=True)
        ]
        best = max(range(len(requests)), key=lambda j: (scores[j], -since[requests[j]], -j))
        return requests[best]

    def request_opened(self, request: int) -> None:
        """As ``ReassigningSTTF``, or the nearest idle vehicle only without ``reassign``."""
        if self.reassign:
            super().request_opened(request)
            return
        best = self._nearest_idle(request)
        if best is not None:
            assert self.plant is not None
            self.plant.divert(best[1], request + 1)


def _scaled(values: list[float]) -> list[float]:
    """Min-max normalised to [0, 1]; all 0 when the values are equal."""
    low, high = min(values), max(values)
    if high <= low:
        return [0.0] * len(values)
    span = high - low
    return [(v - low) / span for v in values]
