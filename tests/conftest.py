"""Test-session set-up shared by every test file."""

from __future__ import annotations

import gc
import os
from collections.abc import Iterator

# numpy's BLAS starts a thread per core at import, in every test process and in each of the
# couple of hundred interpreters the tests start, and those threads spin: about 0.05 s of CPU a
# start, for matrices far too small to gain from them. Set before anything imports numpy.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest

from tests.support import zygote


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


@pytest.fixture(autouse=True, scope="session")
def _stop_the_zygote() -> Iterator[None]:
    """The test process's zygote (tests/support/zygote.py), started by the first test that
    runs a command, is stopped with the session."""
    yield
    zygote.shutdown()


# The order of a run, and who runs next to whom (pytest-xdist)
#
# The suite mostly waits in real time, so `make test` runs more workers than cores. Two kinds of
# test must then be kept apart: the CPU-bound simulations, and the real-time tests whose bounds
# (a SIGTERM exit within 1 s, a failsafe within the telemetry timeout, a settle time) hold only
# while their daemons get a core when they need one. Measured with six workers dealt in turn
# from both kinds: eight real-time tests failed their bounds. So the CPU-bound tests below run as
# one xdist group, one after another on one worker (one core at most), started first with the
# longest real-time tests; the other workers take the real-time tests, then the short rest.
# With eight workers (the Makefile's TEST_WORKERS) the five LONGEST and the CPU group start on
# six of them, and the other two take the real-time tests from the start.
# Only the order and the grouping depend on these lists: a test renamed here still runs.

# CPU-bound tests without a real-time marker, 2-5 s of CPU each on a quiet core (file::function).
CPU_HEAVY = frozenset(
    {
        "test_batch.py::test_batch_agrees_with_the_single_boat_simulation_to_1e9",
        "test_batch.py::test_batch_options_agree_with_the_single_boat_simulation_to_1e9",
        "test_compare_smoke.py::test_tiny_matrix_writes_a_table_with_numbers_and_a_figure_per_scenario",
        "test_control_selfcheck.py::test_varying_curvature_path_follows_designed_error_dynamics",
        "test_convergence.py::test_lyapunov_v2_never_increases_once_theta2_converged",
        "test_current_observer_tools.py::test_the_daemon_learns_the_current_and_holds_the_line_closer_with_it",
        "test_daemon_follow.py::test_guided_rate_on_the_otter_follows_a_waypoint_route_within_the_bound",
        "test_daemon_fuzz.py::test_no_flood_into_the_daemon_makes_a_bad_set_point_or_steers_on_stale_input",
        "test_daemon_session.py::test_auto_engage_gives_up_after_its_attempts_when_arming_is_never_answered",
        "test_gcs_status.py::test_status_statustext_per_leg_and_report_table",
        "test_identify.py::test_perturbed_otter_steady_state_parameters_within_10_percent",
        "test_identify.py::test_rudder_boat_with_quadratic_damping",
        "test_mission_files.py::test_mission_simulates_to_convergence",
        "test_mission_loader.py::test_a_valid_mission_with_one_value_replaced_gives_only_mission_errors",
        "test_mission_yamlsrc.py::test_billion_laughs_is_bounded",
        "test_property_convergence.py::test_random_starts_converge_without_nan",
        "test_property_convergence.py::test_a_real_hull_starting_from_rest_with_sway_converges_at_50_hz",
        "test_telemetry_fuzz.py::test_no_flood_makes_the_state_non_finite_or_fresh_when_stale_and_it_recovers",
        "test_tune.py::test_tune_improves_on_the_paper_gains",
        "test_tune.py::test_cli_on_a_local_dask_cluster",
    }
)
CPU_GROUP = "cpu-heavy"

# Real-time tests of several seconds without the slow marker, started with the slow ones.
SLOW_REAL_TIME = frozenset(
    {
        "test_identify_live.py::test_short_programme_completes_within_radius_and_fits",
        "test_identify_live.py::test_operator_mode_change_aborts_with_neutral_and_release",
        "test_daemon_runlog_files.py::test_run_log_never_overwrites_the_last_runs_log",
    }
)

# The longest tests of all (a minute or more each, in real time: the boat follows a line, or runs
# its identification programme, on the real autopilot), started before everything else, each on
# a worker of its own, the longest first (seconds measured on a quiet machine): the run cannot
# end before the last of them, so the longest must not wait for a worker.
LONGEST = {
    "test_identify_ardupilot.py::test_live_identification_on_the_ardupilot_motorboat": 96.0,
    "test_ardupilot_sitl.py::test_daemon_follows_the_line_on_ardupilot": 63.0,
    "test_ardupilot_sitl.py::test_the_case2_line_on_the_motorboat_with_its_rudder_profile": 63.0,
}


def _name(item: pytest.Item) -> str:
    return f"{item.path.name}::{getattr(item, 'originalname', item.name)}"


def _start_rank(item: pytest.Item) -> int:
    """How early a test should start: 0 the longest, 1 the CPU-heavy ones (one group), 2 the
    rest of the real autopilot's, 3 the other slow real-time ones, 4 the loopback ones, 5 the
    rest (short: they even out the end of the run)."""
    name = _name(item)
    if name in LONGEST:
        return 0
    if name in CPU_HEAVY:
        return 1
    if item.get_closest_marker("ardupilot") is not None:
        return 2
    if item.get_closest_marker("slow") is not None or name in SLOW_REAL_TIME:
        return 3
    if item.get_closest_marker("loopback") is not None:
        return 4
    return 5


def _shares_a_module_fixture(item: pytest.Item) -> bool:
    """Whether the test uses a fixture set up once per module (test_identify's fit,
    test_replay's recorded run, test_convergence's continuous runs)."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    return any(d.scope == "module" for defs in info.name2fixturedefs.values() for d in defs)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Order the run by :func:`_start_rank` (within a rank, the order of collection, the
    LONGEST by their length) and group it for xdist: the CPU-heavy tests in one group (the
    block comment above).

    A module with a module-scoped fixture stays in one piece, at the rank of its earliest
    test, and on one worker (an ``xdist_group`` of its own, or the CPU group if it holds a
    CPU-heavy test): split up, its fixture would be computed again for each piece.

    Every xdist worker collects the same list and orders it the same way, as xdist requires.
    Under ``--dist loadgroup --no-loadscope-reorder`` (the Makefile) the scheduler deals the
    work out in this order, a group as one unit, one more to a worker whenever it finishes
    one, so the long ones spread over the workers from the start."""
    kept = {item.path for item in items if _shares_a_module_fixture(item)}
    units: list[list[pytest.Item]] = []
    by_module: dict[object, list[pytest.Item]] = {}
    for item in items:
        if item.path in kept:
            if item.path not in by_module:
                by_module[item.path] = []
                units.append(by_module[item.path])
            by_module[item.path].append(item)
        else:
            units.append([item])
    ranks: list[list[list[pytest.Item]]] = [[] for _ in range(6)]
    units.sort(key=lambda unit: -max(LONGEST.get(_name(item), 0.0) for item in unit))
    for unit in units:
        rank = min(_start_rank(item) for item in unit)
        ranks[rank].append(unit)
        if rank == 1:
            group = CPU_GROUP
        elif len(unit) > 1:
            group = f"module-fixture:{unit[0].path.name}"
        else:
            continue
        for item in unit:
            item.add_marker(pytest.mark.xdist_group(group))
    items[:] = [item for rank in ranks for unit in rank for item in unit]


def pytest_collection_finish(session: pytest.Session) -> None:
    """What collection built (the modules, the items, their fixtures) lives for the session:
    kept out of the cyclic collector's full passes, which otherwise walk all of it again and
    again while the tests allocate (``gc.freeze``)."""
    gc.collect()
    gc.freeze()
