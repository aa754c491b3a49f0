"""Every user's mistake, from any package, is a ``UserError`` and keeps its older base."""

from __future__ import annotations

import pytest

from dispatchers import UnknownDispatcherError
from fms.layout import LayoutError
from fms.scenario import ScenarioError
from fms.trace import TraceError
from fms_bench.cli.errors import UsageError
from fms_bench.evaluation import EvaluationError
from fms_bench.executors import ExecutorUnavailable
from fms_bench.experiments import ExperimentError
from fms_bench.settings import SettingsError
from learners.policy import PolicyError
from reports import ReportError
from reports.animation import AnimationError
from testbeds import TestbedError
from user_errors import UserError

OLDER_BASES = {
    ScenarioError: ValueError,
    TestbedError: ScenarioError,
    LayoutError: ValueError,
    TraceError: ValueError,
    UnknownDispatcherError: LookupError,
    PolicyError: ValueError,
    ExperimentError: ValueError,
    AnimationError: ValueError,
    SettingsError: Exception,
    ReportError: Exception,
    ExecutorUnavailable: Exception,
    UsageError: Exception,
    EvaluationError: Exception,
}


@pytest.mark.parametrize("error", list(OLDER_BASES), ids=lambda error: error.__name__)
def test_a_user_error_is_one_and_still_what_it_was(error: type[Exception]) -> None:
    assert issubclass(error, UserError)
    assert issubclass(error, OLDER_BASES[error])


def test_a_user_error_is_no_programming_error() -> None:
    assert not issubclass(UserError, ValueError | LookupError | AssertionError | RuntimeError)
