"""``make setup`` detects a .venv built by the wrong interpreter and rebuilds it (issue 14, item 8).

Runs the Makefile's ``venv-check`` step (the part of ``setup`` that decides) in a copy of the
Makefile and pyproject.toml, with venvs made ``--without-pip`` so that no package is installed.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
OLD_PYTHONS = ("python3.10", "python3.9", "python3.8")


def _old_python() -> str | None:
    pyenv = sorted(Path.home().glob(".pyenv/versions/3.*/bin/python3.[0-9]"))
    pyenv += sorted(Path.home().glob(".pyenv/versions/3.*/bin/python3.10"))
    for found in [*(shutil.which(n) for n in OLD_PYTHONS), *map(str, pyenv)]:
        if found is None:
            continue
        ok = subprocess.run([found, "-c", "import sys"], capture_output=True, timeout=30)
        if ok.returncode == 0:  # a pyenv shim of a version not selected exits non-zero
            return found
    return None


@pytest.fixture()
def tree(tmp_path: Path) -> Path:
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    for name in ("Makefile", "pyproject.toml"):
        shutil.copy(REPO / name, tmp_path / name)
    return tmp_path


def _check(tree: Path, python: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["make", "--no-print-directory", "venv-check", f"PYTHON={python}"],
        cwd=tree, capture_output=True, text=True, timeout=60,
    )  # fmt: skip


def _venv(tree: Path, python: str) -> None:
    subprocess.run([python, "-m", "venv", "--without-pip", str(tree / ".venv")], check=True,
                   timeout=60)  # fmt: skip


def test_a_venv_of_the_same_interpreter_is_kept(tree: Path) -> None:
    _venv(tree, sys.executable)
    marker = tree / ".venv" / "marker"
    marker.write_text("kept")
    done = _check(tree, sys.executable)
    assert done.returncode == 0, done.stderr
    assert marker.read_text() == "kept"


def test_a_venv_of_another_interpreter_is_removed_for_a_rebuild(tree: Path) -> None:
    old = _old_python()
    if old is None:
        pytest.skip("no Python older than 3.11 on this machine")
    _venv(tree, old)
    done = _check(tree, sys.executable)
    assert done.returncode == 0, done.stderr
    assert "rebuilding it" in done.stderr
    assert not (tree / ".venv").exists()


def test_a_broken_venv_is_removed_for_a_rebuild(tree: Path) -> None:
    (tree / ".venv" / "bin").mkdir(parents=True)
    done = _check(tree, sys.executable)
    assert done.returncode == 0, done.stderr
    assert "broken interpreter" in done.stderr
    assert not (tree / ".venv").exists()


def test_a_python_below_requires_python_is_refused_before_creating_a_venv(tree: Path) -> None:
    old = _old_python()
    if old is None:
        pytest.skip("no Python older than 3.11 on this machine")
    done = _check(tree, old)
    assert done.returncode != 0
    assert "needs Python >= 3.11" in done.stderr
    assert not (tree / ".venv").exists()
