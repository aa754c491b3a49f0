"""Dispatchers: the industrial rules, the registry every decider is made from, and the checks
any plugin author runs (``check_dispatcher``)."""

from dispatchers.base import Dispatcher, TaskRule
from dispatchers.check import DispatcherCheckError, check_dispatcher
from dispatchers.registry import (
    DispatcherSpec,
    UnknownDispatcherError,
    make,
    register,
    registered,
    resolve,
)

__all__ = [
    "Dispatcher",
    "DispatcherCheckError",
    "DispatcherSpec",
    "TaskRule",
    "UnknownDispatcherError",
    "check_dispatcher",
    "make",
    "register",
    "registered",
    "resolve",
]
