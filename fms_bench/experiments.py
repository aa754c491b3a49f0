"""The paper's experiments as data: what each claims, what it runs, what decides it.

Each experiment is a TOML file in ``fms_bench/experiments/`` (one per figure or claim of the
paper). Keys, all checked on loading (an unknown key is refused by name):

- ``title``, ``claim`` (the paper's words, quoted), ``figure``, ``section``, ``note``;
- ``testbed``: ``"plant"`` (default), ``"taxi"``, ``"trash"``, or any other testbed plug's
  name: an experiment on a testbed this installation lacks is "not yet runnable" (the
  plant's old names ``"agv"`` and ``"fms"`` are refused, naming the new one);
- ``horizon_s`` (default 30,000; in the testbed's unit: seconds on the plant, steps on the
  taxi and trash testbeds), ``seeds`` (default 5, the paper's five repetitions),
  ``quick_horizon_s`` (default a tenth of ``horizon_s``), ``quick_seeds`` (default 3);
- ``[[runs]]``: ``scenario``, ``dispatchers``, ``settings`` (kwargs for every dispatcher of the
  group), ``variant`` (a label naming those settings; required with settings);
- ``[[tests]]``: ``kind`` (``greater``, ``lower``, ``not-greater``, ``value``), ``a`` and ``b``
  (dispatcher ids, ``id@variant`` for a group with settings), ``scenario`` (default: the
  first group's), ``metric`` (a time-series column, default ``throughput_per_min``),
  ``over`` (``last`` or ``first``) and ``share`` (the share of a run's windows the statistic
  averages, default the last tenth), ``paper`` (the paper's number, for ``value``),
  ``margin`` (for ``not-greater``: the tolerance as a share of b's mean, default 0.01),
  ``beyond_paper`` (a test the paper does not make: shown, not part of the verdict),
  ``claim`` (what this test checks, if not the whole claim);
- ``[[counts]]``: ``name``, ``paper``, ``paper_text``: a count the paper states;
- ``context``: time-series columns the report shows beside each run's level, over the same
  windows (the taxi's ``arrived`` and ``refused_share``: how much room the arrivals leave).

The definitions are never tuned to a result: every run uses the dispatchers' default settings
unless the experiment itself is about a setting (``settings``).
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

from fms.loader import renamed_testbed
from user_errors import UserError

TESTBEDS = ("plant", "taxi", "trash")
"""The testbeds the built-in experiments name, by their plugs' names (``testbeds.TESTBEDS``)."""

TEST_KINDS = ("greater", "lower", "not-greater", "value")
"""What a test asks of its paired differences (``value``: of one dispatcher's level)."""

DEFAULT_METRIC = "throughput_per_min"
DEFAULT_HORIZON_S = 30_000.0
DEFAULT_SEEDS = 5
DEFAULT_QUICK_SEEDS = 3
DEFAULT_SHARE = 0.1
DEFAULT_MARGIN = 0.01


class ExperimentError(UserError, ValueError):
    """An experiment definition that cannot be used: names the file and the key."""


@dataclass(frozen=True, kw_only=True)
class RunGroup:
    """Dispatchers run on one scenario with one set of settings.

    Attributes:
        scenario: a built-in scenario name or a file.
        dispatchers: dispatcher ids.
        settings: kwargs given to every dispatcher of the group.
        variant: the label of ``settings`` ("" for none): runs land in their own folder and
            tests name them ``id@variant``.
    """

    scenario: str
    dispatchers: tuple[str, ...]
    settings: Mapping[str, Any] = field(default_factory=dict)
    variant: str = ""

    def label(self, dispatcher: str) -> str:
        """How tests name ``dispatcher`` of this group."""
        return f"{dispatcher}@{self.variant}" if self.variant else dispatcher


@dataclass(frozen=True, kw_only=True)
class Check:
    """One statistic that decides (part of) a claim; see the module docstring for the keys."""

    kind: str
    a: str
    b: str = ""
    scenario: str = ""
    metric: str = DEFAULT_METRIC
    over: str = "last"
    share: float = DEFAULT_SHARE
    paper: float | None = None
    margin: float = DEFAULT_MARGIN
    beyond_paper: bool = False
    claim: str = ""


@dataclass(frozen=True, kw_only=True)
class Count:
    """A count the paper states: ``paper`` as a number, ``paper_text`` as the paper writes it."""

    name: str
    paper: int
    paper_text: str = ""


@dataclass(frozen=True, kw_only=True)
class Experiment:
    """One experiment of the paper; see the module docstring for the keys."""

    name: str
    title: str
    claim: str
    figure: str = ""
    section: str = ""
    note: str = ""
    testbed: str = "plant"
    horizon_s: float = DEFAULT_HORIZON_S
    seeds: int = DEFAULT_SEEDS
    quick_horizon_s: float | None = None
    quick_seeds: int = DEFAULT_QUICK_SEEDS
    runs: tuple[RunGroup, ...] = ()
    tests: tuple[Check, ...] = ()
    counts: tuple[Count, ...] = ()
    context: tuple[str, ...] = ()

    def horizon(self, *, quick: bool) -> float:
        """The horizon of every run, full or quick, in its testbed's unit (seconds, steps)."""
        if not quick:
            return self.horizon_s
        return self.quick_horizon_s if self.quick_horizon_s is not None else self.horizon_s / 10

    def n_seeds(self, *, quick: bool, override: int | None = None) -> int:
        """How many seeds (1..N, common to every dispatcher): ``override`` if given."""
        if override is not None:
            return override
        return self.quick_seeds if quick else self.seeds

    def groups_by_label(self) -> dict[tuple[str, str], RunGroup]:
        """(scenario, test label) -> the group that runs it."""
        found: dict[tuple[str, str], RunGroup] = {}
        for group in self.runs:
            for dispatcher in group.dispatchers:
                found[group.scenario, group.label(dispatcher)] = group
        return found


_TOP = {
    "title": str,
    "claim": str,
    "figure": str,
    "section": str,
    "note": str,
    "testbed": str,
    "horizon_s": float,
    "seeds": int,
    "quick_horizon_s": float,
    "quick_seeds": int,
    "runs": list,
    "tests": list,
    "counts": list,
    "context": list,
}
_RUN = {"scenario": str, "dispatchers": list, "settings": dict, "variant": str}
_TEST = {
    "kind": str,
    "a": str,
    "b": str,
    "scenario": str,
    "metric": str,
    "over": str,
    "share": float,
    "paper": float,
    "margin": float,
    "beyond_paper": bool,
    "claim": str,
}
_COUNT = {"name": str, "paper": int, "paper_text": str}


def _typed(table: Mapping[str, Any], allowed: Mapping[str, type], where: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key not in allowed:
            # The scenario files' wording (fms.loader.unknown_key), with the closest key.
            names = sorted(allowed)
            close = difflib.get_close_matches(str(key), names, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ";"
            raise ExperimentError(f"{where}: {key}: unknown key{hint} allowed: {', '.join(names)}")
        wanted = allowed[key]
        if wanted is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, wanted) or (wanted is int and isinstance(value, bool)):
            raise ExperimentError(
                f"{where}: key {key!r} must be a {wanted.__name__}, not {value!r}"
            )
        out[key] = value
    return out


def parse_experiment(name: str, data: Mapping[str, Any], *, source: str) -> Experiment:
    """Build and check one experiment from its TOML table.

    Raises:
        ExperimentError: an unknown or wrong-typed key, a missing title or claim, an unknown
            testbed or test kind, or a test naming a dispatcher no group runs.
    """
    top = _typed(data, _TOP, source)
    for key in ("title", "claim"):
        if key not in top:
            raise ExperimentError(f"{source}: key {key!r} is required")
    for key in ("horizon_s", "quick_horizon_s"):
        if key in top and not (math.isfinite(top[key]) and top[key] > 0):
            raise ExperimentError(f"{source}: key {key!r} must be a number > 0, not {top[key]!r}")
    for key in ("seeds", "quick_seeds"):
        if key in top and top[key] < 1:
            raise ExperimentError(
                f"{source}: key {key!r} must be a whole number >= 1, not {top[key]!r}"
            )
    testbed = top.get("testbed", "plant")
    renamed = renamed_testbed(testbed)
    if renamed is not None:
        raise ExperimentError(f"{source}: {renamed}")
    if not testbed.isidentifier():
        # Any name: whether its testbed is installed is the plan's question, not the file's.
        raise ExperimentError(f"{source}: key 'testbed' is {testbed!r}; a testbed's name")
    groups = []
    for k, raw in enumerate(top.pop("runs", [])):
        where = f"{source}: runs[{k}]"
        run = _typed(raw, _RUN, where)
        if "scenario" not in run or not run.get("dispatchers"):
            raise ExperimentError(f"{where}: keys 'scenario' and 'dispatchers' are required")
        if run.get("settings") and not run.get("variant"):
            raise ExperimentError(f"{where}: key 'variant' is required with 'settings'")
        groups.append(
            RunGroup(
                scenario=run["scenario"],
                dispatchers=tuple(str(d) for d in run["dispatchers"]),
                settings=dict(run.get("settings", {})),
                variant=run.get("variant", ""),
            )
        )
    tests = []
    for k, raw in enumerate(top.pop("tests", [])):
        where = f"{source}: tests[{k}]"
        test = _typed(raw, _TEST, where)
        kind = test.get("kind")
        if kind not in TEST_KINDS:
            raise ExperimentError(
                f"{where}: key 'kind' is {kind!r}; allowed: {', '.join(TEST_KINDS)}"
            )
        if "a" not in test or (kind != "value" and "b" not in test):
            raise ExperimentError(
                f"{where}: a {kind} test needs key 'a'"
                + ("" if kind == "value" else " and key 'b'")
            )
        if kind == "value" and "paper" not in test:
            raise ExperimentError(f"{where}: a value test needs key 'paper'")
        if test.get("over", "last") not in ("last", "first"):
            raise ExperimentError(f"{where}: key 'over' is {test['over']!r}; allowed: first, last")
        if not 0.0 < test.get("share", DEFAULT_SHARE) <= 1.0:
            raise ExperimentError(f"{where}: key 'share' must be in (0, 1]")
        if not test.get("margin", 0.0) >= 0.0:
            raise ExperimentError(f"{where}: key 'margin' must be a number >= 0")
        if groups:
            test.setdefault("scenario", groups[0].scenario)
        tests.append(Check(**test))
    counts = tuple(
        Count(**_typed(raw, _COUNT, f"{source}: counts[{k}]"))
        for k, raw in enumerate(top.pop("counts", []))
    )
    context = top.pop("context", [])
    if not all(isinstance(column, str) and column for column in context):
        raise ExperimentError(f"{source}: key 'context' must list time-series column names")
    experiment = Experiment(
        name=name,
        runs=tuple(groups),
        tests=tuple(tests),
        counts=counts,
        context=tuple(context),
        **top,
    )
    known = experiment.groups_by_label()
    for k, check in enumerate(experiment.tests):
        for label in (check.a, check.b):
            if label and (check.scenario, label) not in known:
                raise ExperimentError(
                    f"{source}: tests[{k}]: {label!r} is not run on scenario "
                    f"{check.scenario!r} by any [[runs]] group"
                )
    return experiment


def builtin_experiments() -> list[Experiment]:
    """Every experiment shipped with the package, in name order (a name before its longer
    variants: ``fig09-coop-vs-rules`` before ``fig09-coop-vs-rules-claim``)."""
    folder = files("fms_bench") / "experiments"
    found = []
    for resource in sorted(folder.iterdir(), key=lambda r: r.name.removesuffix(".toml")):
        if resource.name.endswith(".toml"):
            name = resource.name.removesuffix(".toml")
            data = tomllib.loads(resource.read_text(encoding="utf-8"))
            found.append(parse_experiment(name, data, source=f"experiments/{resource.name}"))
    return found


def load_experiments(folder: Path) -> list[Experiment]:
    """Every ``*.toml`` definition in ``folder``, in name order (each named by its file).

    Raises:
        ExperimentError: ``folder`` is no folder or holds no definition, or a file cannot be
            read, is not TOML, or is a wrong definition (naming file and key).
    """
    try:
        paths = sorted((p for p in folder.iterdir() if p.suffix == ".toml"), key=lambda p: p.stem)
    except OSError as error:
        raise ExperimentError(f"--experiments {folder}: {error.strerror or error}") from None
    if not paths:
        raise ExperimentError(f"--experiments {folder}: no experiment definition (*.toml) there")
    found = []
    for path in paths:
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
            raise ExperimentError(f"{path}: {error}") from None
        found.append(parse_experiment(path.stem, data, source=str(path)))
    return found


def select(experiments: Sequence[Experiment], only: Sequence[str]) -> list[Experiment]:
    """The experiments named in ``only`` (all if empty), in their own order.

    Raises:
        ExperimentError: a name that is no experiment's, with the names there are.
    """
    names = [e.name for e in experiments]
    unknown = [name for name in only if name not in names]
    if unknown:
        raise ExperimentError(
            f"--only {unknown[0]}: no such experiment; there are: {', '.join(names)}"
        )
    return [e for e in experiments if not only or e.name in only]
