"""Suite-wide: run the longest tests first, so ``pytest -n 2`` does not end on one long test.

pytest-xdist's ``load`` scheduler hands tests out in collection order, a batch to each worker
and then one at a time as workers free up. Ordered longest first, that is the
longest-processing-time-first rule: the long tests overlap each other at the start and the
many short ones fill the gaps at the end, instead of one long test starting last and running
alone. The order comes from ``tests/durations.json`` (test id -> seconds, from a measured
``--durations`` run; refresh it when the slow tests change); tests marked ``slow``,
``loopback`` or ``ardupilot`` that it does not list count as :data:`UNLISTED_SLOW_S`, the rest
as 0. The sort is stable, so tests of equal weight keep pytest's order.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

DURATIONS = Path(__file__).with_name("durations.json")
UNLISTED_SLOW_S = 5.0  # weight of a slow-marked test the durations file does not list (s)
SLOW_MARKS = ("slow", "loopback", "ardupilot")


def _weights() -> dict[str, float]:
    try:
        data = json.loads(DURATIONS.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return {str(k): float(v) for k, v in data.items()}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    weights = _weights()

    def weight(item: pytest.Item) -> float:
        if item.nodeid in weights:
            return weights[item.nodeid]
        base = item.nodeid.split("[", 1)[0]  # a parametrised test listed without its id
        if base in weights:
            return weights[base]
        if any(item.get_closest_marker(m) is not None for m in SLOW_MARKS):
            return UNLISTED_SLOW_S
        return 0.0

    items.sort(key=weight, reverse=True)
