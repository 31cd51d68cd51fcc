"""The new user's path through the command line (issue 14, items 1, 6, 7, 10, 14).

Every check runs the installed entry points through a subprocess, as a user would.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from usv_companion import __version__
from usv_companion.bundled import bundled_missions
from usv_companion.config import load_config_file

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", REPO / "CONTRIBUTING.md", *sorted((REPO / "docs").glob("*.md"))]


def cli(*argv: str, cwd: Path | None = None, env: dict[str, str] | None = None):  # type: ignore[no-untyped-def]
    return subprocess.run(
        [sys.executable, "-m", "usv_companion.cli", *argv],
        cwd=str(cwd or REPO), capture_output=True, text=True, timeout=120,
        env=env or dict(os.environ, PYTHONPATH=str(REPO)),
    )  # fmt: skip


# --------------------------------------------------------------------------- item 1: docs


def test_no_doc_sends_the_reader_outside_the_repository() -> None:
    for doc in DOCS:
        assert "../shared/paper" not in doc.read_text(), doc
        assert "ERRATA.md" not in doc.read_text(), doc
    assert "ERRATA" not in (REPO / "benchmarks" / "compare.py").read_text()
    assert "ERRATA" not in (REPO / "benchmarks" / "results" / "compare.md").read_text()


def test_control_md_explains_the_three_corrections() -> None:
    text = (REPO / "docs" / "control.md").read_text()
    section = text.split("## Corrections to the printed paper", 1)[1].split("\n## ", 1)[0]
    for needle in (
        "beta_ddot = A + B r_dot",  # the implicit term
        "B = -(m11 / m22) u^2 / U^2",
        "/ (1 + B)",  # solved for
        "m33 (phi_sf_ddot - beta_ddot + phi_los_ddot)",  # corrected eq. 10
        "(l3 y_e)^2",  # lambda_3 in eq. 12
        "s0: 0",  # the start convention
        "projection",
    ):
        assert needle in section, needle


def test_the_compare_md_text_comes_from_the_generator() -> None:
    laws = "Laws: `improved-los` (Liu et al. 2017, eq. 5, 6, 12 with lambda_3 in eq. 12"
    assert laws in (REPO / "benchmarks" / "compare.py").read_text()
    assert laws in (REPO / "benchmarks" / "results" / "compare.md").read_text()


def test_the_old_helper_notes_are_replaced_by_a_contributing_guide() -> None:
    assert not (REPO / "docs" / "CONTRIBUTING-helpers.md").exists()
    text = (REPO / "CONTRIBUTING.md").read_text()
    for heading in ("## Set up", "## Run the tests", "## Layout", "## Style", "## Adding things"):
        assert heading in text
    for thing in ("A vessel profile", "A path type", "An output"):
        assert thing in text


def test_gitignore_ignores_run_logs() -> None:
    assert "*.csv" in (REPO / ".gitignore").read_text().split()


def test_deploy_md_quotes_the_real_config_error(tmp_path: Path) -> None:
    config = tmp_path / "config.yaml"
    config.write_text("# comment\n" * 11 + "rate:  fast\n")  # line 12, value at column 8
    done = cli("run", "--config", str(config), "--connect", "udpin:127.0.0.1:0",
               "--mission", str(REPO / "missions" / "paper-case1-circle.yaml"))  # fmt: skip
    assert done.returncode == 2
    real = done.stderr.strip().replace(str(config), "/etc/usv-companion/config.yaml")
    real = real.replace(":12:8:", ":12:7:")
    deploy = " ".join((REPO / "docs" / "deploy.md").read_text().split())
    assert f"`{real}`" in deploy, real


# --------------------------------------------------------------------------- item 14: options


def test_version() -> None:
    done = cli("--version")
    assert done.returncode == 0
    assert done.stdout.strip() == f"usv-companion {__version__}"


def test_usv_sitl_help_shows_the_defaults() -> None:
    done = subprocess.run([sys.executable, "-m", "sitl.cli", "--help"], cwd=str(REPO),
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert done.returncode == 0
    text = " ".join(done.stdout.split())
    assert "(default: cybership2-paper)" in text
    assert "(default: 50.0)" in text  # --loop-rate
    assert "(default: 0)" in text  # --seed
    assert "(default: None)" not in text and "(default: [])" not in text


def test_demo_help_has_no_dangling_reference_and_lists_the_outputs() -> None:
    done = cli("demo", "--help")
    assert done.returncode == 0
    assert "see above" not in done.stdout
    assert "{manual-rc,manual-control,guided-rate}" in done.stdout
    assert "--no-plot" in done.stdout and "--json" in done.stdout


def test_a_vessel_in_the_wrong_case_gets_a_did_you_mean() -> None:
    done = cli("simulate", "paper-case2-line", "--vessel", "Otter", "--duration", "1")
    assert done.returncode == 2
    assert "did you mean 'otter'?" in done.stderr


def test_config_keys_follow_the_long_options(tmp_path: Path) -> None:
    f = tmp_path / "c.yaml"
    f.write_text("verbose: true\nno_predict: true\n")
    assert load_config_file(str(f)) == {"verbose": True, "predict": False}
    f.write_text("predict: false\n")  # the key of --predict / --no-predict, as before
    assert load_config_file(str(f)) == {"predict": False}
    help_text = cli("run", "--help").stdout
    assert "--predict" in help_text and "--no-predict" in help_text and "--verbose" in help_text


# --------------------------------------------------------------------------- item 6: outputs


@pytest.mark.parametrize("option", ["--plot", "--log"])
def test_an_output_in_a_missing_folder_is_refused_before_the_run(tmp_path: Path, option: str):  # type: ignore[no-untyped-def]
    target = str(tmp_path / "no-such-folder" / "out.file")
    env = dict(os.environ, PYTHONPATH=str(REPO), TMPDIR=str(tmp_path))
    demo = cli("demo", "paper-case2-line", option, target, env=env)
    assert demo.returncode == 2
    assert "does not exist" in demo.stderr and option in demo.stderr
    assert "demo [" not in demo.stderr  # nothing was started
    assert not list(tmp_path.glob("usv-demo-*"))
    sim = cli("simulate", "paper-case2-line", "--duration", "1", option, target)
    assert sim.returncode == 2
    assert "does not exist" in sim.stderr and "final" not in sim.stdout


def test_a_plot_without_matplotlib_is_refused_before_the_run(tmp_path: Path) -> None:
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"  # as if it were not installed
        "from usv_companion.cli import main\n"
        f"sys.exit(main(['demo', 'paper-case2-line', '--plot', {str(tmp_path / 'd.png')!r}]))"
    )
    env = dict(os.environ, PYTHONPATH=str(REPO), TMPDIR=str(tmp_path))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, env=env)  # fmt: skip
    assert done.returncode == 2
    assert "needs matplotlib" in done.stderr and "--no-plot" in done.stderr
    assert "demo [" not in done.stderr
    assert not list(tmp_path.glob("usv-demo-*"))


# --------------------------------------------------------------------------- item 7: missions


def test_the_example_missions_are_bundled_with_the_package() -> None:
    names = set(bundled_missions())
    assert {"paper-case1-circle", "paper-case2-line", "harbour-tour"} <= names
    repo_names = {p.stem for p in (REPO / "missions").glob("*.yaml")}
    assert names == repo_names


def test_a_bundled_mission_is_found_by_name_from_any_directory(tmp_path: Path) -> None:
    done = cli("simulate", "paper-case2-line", "--duration", "2", "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert '"mission": "paper-case2-line"' in done.stdout
    # the README's path form too, outside the clone
    done = cli("simulate", "missions/paper-case2-line.yaml", "--duration", "1", cwd=tmp_path)
    assert done.returncode == 0, done.stderr


def test_an_unknown_mission_name_lists_the_bundled_ones(tmp_path: Path) -> None:
    done = cli("simulate", "paper-case1-circl", cwd=tmp_path)
    assert done.returncode == 2
    assert "did you mean 'paper-case1-circle'?" in done.stderr
    assert "harbour-tour" in done.stderr


@pytest.mark.slow
def test_the_wheel_carries_the_missions(tmp_path: Path) -> None:
    import zipfile

    done = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(REPO)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    if done.returncode != 0 and "No matching distribution" in done.stderr:
        pytest.skip("no package index to fetch setuptools from")
    assert done.returncode == 0, done.stderr[-2000:]
    (wheel,) = tmp_path.glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for stem in bundled_missions():
        assert f"usv_companion/missions/{stem}.yaml" in names


# --------------------------------------------------------------------------- item 10: service


def test_install_service_says_the_mission_is_missing(tmp_path: Path) -> None:
    done = cli("install-service", "--root", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert re.search(r"missing: /etc/usv-companion/mission\.yaml", done.stderr)
    assert "--mission FILE" in done.stderr
    assert not (tmp_path / "etc/usv-companion/mission.yaml").exists()


def test_install_service_installs_a_checked_mission(tmp_path: Path) -> None:
    done = cli("install-service", "--root", str(tmp_path), "--mission", "harbour-tour")
    assert done.returncode == 0, done.stderr
    assert "missing" not in done.stderr
    installed = tmp_path / "etc/usv-companion/mission.yaml"
    assert installed.read_bytes() == (REPO / "missions" / "harbour-tour.yaml").read_bytes()
    assert installed.stat().st_mode & 0o777 == 0o640


def test_install_service_refuses_a_bad_mission_and_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("usv_mission: 1\nname: x\nlegs: nope\n")
    root = tmp_path / "root"
    done = cli("install-service", "--root", str(root), "--mission", str(bad))
    assert done.returncode == 2
    assert str(bad) in done.stderr
    assert not root.exists()
