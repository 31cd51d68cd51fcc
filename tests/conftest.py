"""Test-session set-up shared by every test file."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_state_home(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """``run`` writes a .tlog by default, into $XDG_STATE_HOME/usv-companion when no --log is
    given: every daemon a test starts (they inherit the environment) writes into the session's
    own temporary directory, never the user's."""
    old = os.environ.get("XDG_STATE_HOME")
    os.environ["XDG_STATE_HOME"] = str(tmp_path_factory.mktemp("state-home"))
    yield
    if old is None:
        os.environ.pop("XDG_STATE_HOME", None)
    else:
        os.environ["XDG_STATE_HOME"] = old


def _start_rank(item: pytest.Item) -> int:
    """How early a test should start: the real-time ones (the real autopilot, then the slow, then
    the loopback ones) first, so under pytest-xdist they overlap with the CPU-bound rest instead
    of forming the tail of the run."""
    if item.get_closest_marker("ardupilot") is not None:
        return 0
    if item.get_closest_marker("slow") is not None:
        return 1
    if item.get_closest_marker("loopback") is not None:
        return 2
    return 3


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Long real-time tests first (a stable sort: within a rank, the order of collection). Every
    xdist worker collects the same list and sorts it the same way, as xdist requires; its load
    scheduler then deals the first tests round-robin, one long test to each worker."""
    items.sort(key=_start_rank)
