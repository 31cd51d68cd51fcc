"""The engagement state machine: when the daemon steers, and when it lets go. Pure, no I/O.

States (STATUSTEXT on every change, and the ``on_state`` hook for systemd's STATUS=)::

    WAITING_LINK --vehicle heard--> READY --armed, in the output's mode--> ENGAGED
    ENGAGED --telemetry older than --telemetry-timeout--> FAILSAFE --fresh again--> ENGAGED
    ENGAGED --a fault (non-finite law output, ...)--> FAILSAFE --fault over, fresh--> ENGAGED
    ENGAGED/FAILSAFE --mode changed away or disarmed--> READY     (never fight the operator)
    ENGAGED --end of an open path--> DONE                          (neutral or HOLD, per mission)
    any --nothing from the vehicle for --link-timeout--> WAITING_LINK   (stop sending)

In FAILSAFE the daemon sends neutral set-points; in WAITING_LINK it sends none, so the
vehicle's own override timeout (RC_OVERRIDE_TIME) or guided timeout takes over. Engagement
happens whenever the vehicle is armed and in the output's mode with fresh telemetry and the
start-up checks passed; to hand control back after taking over, the operator switches back to
that mode.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class State(enum.Enum):
    WAITING_LINK = "WAITING_LINK"
    READY = "READY"
    ENGAGED = "ENGAGED"
    DONE = "DONE"
    FAILSAFE = "FAILSAFE"


@dataclass(frozen=True)
class Conditions:
    """What the engagement decision looks at, at one instant."""

    link_up: bool  # the vehicle was heard within the link timeout
    fresh: bool  # the last good state is younger than the telemetry timeout
    blocker: str | None  # why engaging is not allowed now (start-up not done, GCS sysid, ...)
    armed: bool
    mode_ok: bool  # the vehicle is in the output's mode
    mode: str  # the vehicle's mode, for messages
    done: bool  # the mission has ended
    fault: str | None = None  # why the law's output cannot be sent now (e.g. non-finite tau_r)
    stale: str | None = None  # which input is too old, when ``fresh`` is False (for the reason)


def next_state(current: State, c: Conditions) -> tuple[State, str]:
    """The engagement state machine (see the module docstring). Returns (state, reason)."""
    if not c.link_up:
        return State.WAITING_LINK, "no message from the vehicle"
    if current is State.WAITING_LINK:
        return (State.DONE if c.done else State.READY), "vehicle heard"
    if current is State.DONE:
        return State.DONE, ""
    if current in (State.ENGAGED, State.FAILSAFE):
        if not c.armed:
            return State.READY, "vehicle disarmed"
        if not c.mode_ok:
            return State.READY, f"operator took over (mode {c.mode})"
        if c.done:
            return State.DONE, "end of mission"
        if current is State.ENGAGED and c.fault is not None:
            return State.FAILSAFE, c.fault
        if current is State.ENGAGED and not c.fresh:
            return State.FAILSAFE, "telemetry timeout" + (f" ({c.stale})" if c.stale else "")
        if current is State.FAILSAFE and c.fresh and c.fault is None:
            return State.ENGAGED, "telemetry back"
        return current, ""
    # READY
    ok = c.fresh and c.fault is None
    if c.blocker is None and ok and c.armed and c.mode_ok and not c.done:
        return State.ENGAGED, f"armed in {c.mode}"
    return State.READY, ""
