"""The pure core imports no asyncio, sockets, pymavlink or yaml (checked in a fresh interpreter,
so that nothing another test imported hides a dependency).

Each module is imported in a process of its own, forked from one fresh interpreter that has
imported only json, os, sys and numpy (which every pure module needs, and which imports none of
the forbidden packages: the forking interpreter checks that first). Starting an interpreter
and numpy for each of the modules cost about 0.15 s of CPU each."""

from __future__ import annotations

import ast
import json
import os
import pathlib
import subprocess
import sys

import pytest

PURE = (
    "usv_companion.vessel",
    "usv_companion.paths",
    "usv_companion.frenet",
    "usv_companion.guidance",
    "usv_companion.guidance.los",
    "usv_companion.guidance.baselines",
    "usv_companion.guidance.guided_rate",
    "usv_companion.records",
    "usv_companion.dynamics",
    "usv_companion.columns",
    "usv_companion.flows",
    "usv_companion.predict",
    "usv_companion.backstepping",
    "usv_companion.controller",
    "usv_companion.current_observer",
    "usv_companion.speed_governor",
    "usv_companion.allocation",
    "usv_companion.batch",
    "usv_companion.identify",
    "usv_companion.manoeuvres",
    "usv_companion.tune",
    "usv_companion.simulate",
    "usv_companion.mission.model",
    "usv_companion.mission.expr",
    "usv_companion.mission.geometry",
    "sitl.plant",
)
FORBIDDEN = ("asyncio", "socket", "pymavlink", "yaml")
ROOT = pathlib.Path(__file__).resolve().parent.parent


# Reads module names, one a line, on stdin; for each, forks a child that imports it and prints
# one JSON line: [name, the forbidden modules then loaded, or null, and the error if it failed].
_FORK_SERVER = f"""
import json, os, sys, traceback
import numpy
FORBIDDEN = {FORBIDDEN!r}
def forbidden():
    return sorted(m for m in sys.modules if m.split(".")[0] in FORBIDDEN)
assert forbidden() == [], forbidden()
for line in sys.stdin:
    name = line.strip()
    sys.stdout.flush()
    pid = os.fork()
    if pid == 0:
        try:
            __import__(name)
            out = [name, forbidden(), None]
        except BaseException:
            out = [name, None, traceback.format_exc()]
        sys.stdout.write(json.dumps(out) + "\\n")
        sys.stdout.flush()
        os._exit(0)
    os.waitpid(pid, 0)
"""


@pytest.fixture(scope="module")
def imported_alone() -> dict[str, list]:  # type: ignore[type-arg]
    """Per pure module: [forbidden modules loaded by importing it alone, error or None]."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, "-c", _FORK_SERVER],
        input="".join(f"{m}\n" for m in PURE),
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
        env=env,
    )
    rows = [json.loads(line) for line in done.stdout.splitlines()]
    return {name: [bad, err] for name, bad, err in rows}


@pytest.mark.parametrize("module", PURE)
def test_pure_module_imports_no_io(module: str, imported_alone: dict[str, list]) -> None:  # type: ignore[type-arg]
    bad, err = imported_alone[module]
    assert err is None, err
    assert bad == []


def _imported_modules(path: pathlib.Path) -> set[str]:
    """Absolute module names a source file imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    if path.name != "__init__.py":
        package = package.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            names.add(base)
    return names


def test_flight_code_never_imports_the_simulator() -> None:
    """A boat runs usv_companion/: nothing in it may import the SITL (it starts usv-sitl as a
    program in the demo, never as a module)."""
    offenders = {
        str(path.relative_to(ROOT)): sorted(
            m for m in _imported_modules(path) if m == "sitl" or m.startswith("sitl.")
        )
        for path in sorted((ROOT / "usv_companion").rglob("*.py"))
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_guidance_modules_import_no_circle() -> None:
    """los <- baselines <- guided_rate, package: the modules import downwards only."""
    pkg = ROOT / "usv_companion" / "guidance"
    los = _imported_modules(pkg / "los.py")
    baselines = _imported_modules(pkg / "baselines.py")
    assert not any(m.startswith("usv_companion.guidance") for m in los)
    assert {m for m in baselines if m.startswith("usv_companion.guidance")} == {
        "usv_companion.guidance.los"
    }
    assert not any(m == "usv_companion.guidance" for m in _imported_modules(pkg / "guided_rate.py"))
