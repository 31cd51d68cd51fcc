"""The engagement state machine and the guided-rate gain, as pure functions."""

from __future__ import annotations

from dataclasses import replace

import pytest

from usv_companion.daemon import Conditions, State, next_state
from usv_companion.guidance.guided_rate import guided_heading_gain

GO = Conditions(
    link_up=True, fresh=True, blocker=None, armed=True, mode_ok=True, mode="MANUAL", done=False
)


def test_engages_only_when_armed_in_the_mode_with_fresh_telemetry_and_checks_passed() -> None:
    assert next_state(State.READY, GO) == (State.ENGAGED, "armed in MANUAL")
    for missing in (
        {"armed": False},
        {"mode_ok": False, "mode": "HOLD"},
        {"fresh": False},
        {"blocker": "MAV_GCS_SYSID is 255 but this daemon's sysid is 42"},
    ):
        state, _ = next_state(State.READY, replace(GO, **missing))
        assert state is State.READY, missing


def test_a_mode_change_away_disengages_at_once() -> None:
    state, reason = next_state(State.ENGAGED, replace(GO, mode_ok=False, mode="HOLD"))
    assert state is State.READY
    assert "operator took over" in reason and "HOLD" in reason
    state, reason = next_state(State.FAILSAFE, replace(GO, armed=False))
    assert (state, reason) == (State.READY, "vehicle disarmed")


def test_stale_telemetry_is_failsafe_and_fresh_telemetry_resumes() -> None:
    assert next_state(State.ENGAGED, replace(GO, fresh=False))[0] is State.FAILSAFE
    assert next_state(State.FAILSAFE, replace(GO, fresh=False))[0] is State.FAILSAFE
    assert next_state(State.FAILSAFE, GO) == (State.ENGAGED, "telemetry back")


def test_no_link_stops_everything_and_the_link_coming_back_does_not_forget_done() -> None:
    for s in State:
        assert next_state(s, replace(GO, link_up=False))[0] is State.WAITING_LINK
    assert next_state(State.WAITING_LINK, GO)[0] is State.READY
    assert next_state(State.WAITING_LINK, replace(GO, done=True))[0] is State.DONE


def test_done_is_final() -> None:
    assert next_state(State.ENGAGED, replace(GO, done=True))[0] is State.DONE
    assert next_state(State.DONE, GO)[0] is State.DONE
    assert next_state(State.DONE, replace(GO, mode_ok=False))[0] is State.DONE


def test_guided_gain_is_the_slow_pole_of_the_course_error_dynamics() -> None:
    k = guided_heading_gain(20.0, 20.0)
    # s^2 + 20 s + 20 = 0: roots -1.0557 and -18.944
    assert k == pytest.approx(10.0 - 80.0**0.5, rel=1e-12)
    assert k * k - 20.0 * k + 20.0 == pytest.approx(0.0, abs=1e-9)
    assert guided_heading_gain(25.0, 4.0) == pytest.approx(2.0)  # complex pair: real part
