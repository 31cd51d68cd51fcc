"""The located readers shared by mission, config and vessel files."""

from __future__ import annotations

import pytest

from usv_companion.errors import ConfigError, MissionError
from usv_companion.mission.readers import Reader
from usv_companion.yamlsrc import load_located


def test_a_collecting_reader_reports_every_problem_at_its_node():
    root = load_located("a: x\nb: 99\n", "m.yaml", MissionError)
    r = Reader("m.yaml")
    assert r.number(root.get("a"), "the mission", "a") is None
    assert r.number(root.get("b"), "the mission", "b", lo=0, hi=10, rule="at most 10") is None
    assert [e.format() for e in r.errors] == [
        "m.yaml:1:4: the mission: a must be a number, got 'x'",
        "m.yaml:2:4: the mission: b must be at most 10, got 99",
    ]


def test_a_fail_fast_reader_raises_the_first_problem_as_its_error_type():
    root = load_located("rate: fast\n", "c.yaml", ConfigError)
    r = Reader("c.yaml", ConfigError, fail_fast=True)
    with pytest.raises(ConfigError, match=r"^c\.yaml:1:7: settings: rate must be a number"):
        r.number(root.get("rate"), "settings", "rate")
    assert r.errors == []
    with pytest.raises(ConfigError, match=r"c\.yaml:1:1: unknown"):
        raise r.fail(root.key_node("rate"), "unknown")
