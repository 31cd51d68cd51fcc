"""``identify --live`` aborts, on fake time: the link lost, one stream gone stale, the boat
beyond the radius. Each ends within one tick of the check that fires, with neutral sent, ch1/ch3
released and a STATUSTEXT naming the reason (the mode-change abort, on a real usv-sitl process,
is in tests/test_identify_live.py).

The flight is :class:`usv_companion.commands.identify_live.LiveFlight` itself, unchanged, on a
:class:`usv_companion.clock.FakeClock`, talking real MAVLink bytes to
:class:`tests.support.fake_vehicle.FakeVehicle` (a Rover-like autopilot that obeys mode and
arming commands and streams what SET_MESSAGE_INTERVAL asks for; its boat moves at a constant
speed along its heading, whatever is commanded).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.support.fake_vehicle import FakeVehicle, Seen
from usv_companion.clock import FakeClock
from usv_companion.commands.identify_live import LiveFlight, LiveOptions, LiveResult, logged
from usv_companion.errors import IdentifyError
from usv_companion.mavlink.link import mavlink2

ORIGIN = (63.4389, 10.3990)
RATE_HZ = 10.0
TICK_S = 1.0 / RATE_HZ
TIMEOUT_S = 1.0  # --telemetry-timeout
STEP_S = 0.01  # fake time per check of a waited-for condition (s)


class Flight:
    """A LiveFlight on fake time against a FakeVehicle, and what it said."""

    def __init__(self, vehicle_speed_m_s: float = 0.0, **opts: float) -> None:
        self.clock = FakeClock()
        self.vehicle = FakeVehicle(self.clock, ORIGIN, speed_m_s=vehicle_speed_m_s)
        self.lines: list[tuple[float, str]] = []
        options = LiveOptions(
            url="udpin:127.0.0.1:0",
            arm=True,
            scale=0.2,  # the 10/10 zig-zag 11 s in
            rate_hz=RATE_HZ,
            telemetry_timeout_s=TIMEOUT_S,
            **opts,  # type: ignore[arg-type]
        )
        self.flight = LiveFlight(
            options,
            self.clock,
            lambda text: self.lines.append((self.clock.now(), text)),
            link_factory=self.vehicle.link_factory,
        )

    def said(self, text: str) -> float | None:
        """Fake time of the first line containing ``text``."""
        return next((t for t, line in self.lines if text in line), None)

    async def until(self, cond: Callable[[], object], limit_s: float, what: str) -> None:
        end = self.clock.now() + limit_s
        while not cond():
            if self.clock.now() >= end:
                raise AssertionError(
                    f"no {what} within {limit_s} s of fake time:\n"
                    + "\n".join(line for _, line in self.lines)
                )
            await self.clock.advance(STEP_S)

    def run(self, fault: Callable[[Flight], None] | None, after: str = "zig-zag 10/10"):
        """Fly; when the line ``after`` is said, apply ``fault``; return (result, fault time)."""
        t_fault: list[float] = []

        async def main() -> LiveResult:
            task = asyncio.create_task(self.flight.fly())
            if fault is not None:
                await self.until(lambda: self.said(after) or task.done(), 120.0, repr(after))
                assert not task.done(), "\n".join(line for _, line in self.lines)
                t_fault.append(self.clock.now())
                fault(self)
            await self.until(task.done, 200.0, "end of the flight")
            return task.result()

        result = asyncio.run(main())
        return result, (t_fault[0] if t_fault else None)

    def overrides(self) -> list[Seen]:
        return self.vehicle.seen("RC_CHANNELS_OVERRIDE")

    def statustexts(self) -> list[str]:
        """The STATUSTEXTs received, multi-part ones (same id, chunk_seq 0, 1, ...) joined."""
        out: list[str] = []
        parts: dict[int, list[str]] = {}
        for s in self.vehicle.seen("STATUSTEXT"):
            if s.msg.id == 0:
                out.append(s.msg.text)
            else:
                parts.setdefault(s.msg.id, []).append(s.msg.text)
        return out + ["".join(p) for p in parts.values()]


def _ends_neutral_then_released(f: Flight, t_abort: float) -> None:
    """After the abort: neutral (1500 us on ch1/ch3), then released (0), nothing else."""
    after = [(s.msg.chan1_raw, s.msg.chan3_raw) for s in f.overrides() if s.t >= t_abort - 1e-9]
    assert after, "nothing sent after the abort"
    assert after[0] == (1500, 1500), after
    assert after[-1] == (0, 0), after
    first_release = after.index((0, 0))
    assert all(s == (1500, 1500) for s in after[:first_release])
    assert all(s == (0, 0) for s in after[first_release:])
    before = [s.msg.chan3_raw for s in f.overrides() if s.t < t_abort - TICK_S]
    assert any(c != 1500 for c in before), "it was not driving before the abort"


def test_link_loss_aborts_within_the_timeout_and_a_tick(tmp_path: Path) -> None:
    f = Flight(vehicle_speed_m_s=0.5)

    def cut(fl: Flight) -> None:
        fl.vehicle.cut = True  # the radio link lost, both ways

    result, t_cut = f.run(cut)
    assert t_cut is not None
    assert result.abort is not None and result.abort.startswith("link lost"), result.abort
    t_abort = f.said("ABORT")
    assert t_abort is not None
    # the last message arrived at most one stream period before the cut; the check runs each tick
    assert t_abort - t_cut <= TIMEOUT_S + TICK_S + 1e-6, t_abort - t_cut
    assert t_abort - t_cut > TIMEOUT_S - 0.2  # not before the timeout either
    _ends_neutral_then_released(f, t_abort)  # sent (the vehicle's antenna heard it, cut or not)
    with pytest.raises(IdentifyError, match=r"aborted: link lost.*partial log"):
        logged(result, str(tmp_path / "live.csv"), lambda _: None)
    assert (tmp_path / "live.csv").read_text().count("\n") > 10  # the partial log is kept


def test_one_stale_stream_aborts_naming_it(tmp_path: Path) -> None:
    f = Flight(vehicle_speed_m_s=0.5)

    def lose_position(fl: Flight) -> None:
        fl.vehicle.drop_types = {"GLOBAL_POSITION_INT"}  # HEARTBEAT and ATTITUDE still come

    result, t_drop = f.run(lose_position)
    assert t_drop is not None
    assert result.abort is not None, "\n".join(line for _, line in f.lines)
    assert result.abort.startswith("stale telemetry: GLOBAL_POSITION_INT"), result.abort
    t_abort = f.said("ABORT")
    assert t_abort is not None
    assert t_abort - t_drop <= TIMEOUT_S + TICK_S + 1e-6
    _ends_neutral_then_released(f, t_abort)
    assert any("identify abort: stale telemetry" in t for t in f.statustexts())
    assert f.vehicle.mode == mavlink2.ROVER_MODE_MANUAL  # an abort leaves the mode to the operator


def test_leaving_the_radius_aborts_within_a_tick() -> None:
    speed, radius = 3.0, 12.0
    # the fake boat goes straight on whatever it is told: the homing turns cannot hold it
    f = Flight(vehicle_speed_m_s=speed, radius_m=radius)
    result, _ = f.run(None)
    assert result.abort is not None and "beyond --radius 12 m" in result.abort, result.abort
    t_abort = f.said("ABORT")
    assert t_abort is not None
    last = result.rows[-1]
    rng = math.hypot(last[1] - result.rows[0][1], last[2] - result.rows[0][2])
    # the last logged row was inside; the check that fired came at most a tick (plus one
    # position sample) later
    assert rng <= radius
    assert rng > radius - speed * (2 * TICK_S + 0.1)
    _ends_neutral_then_released(f, t_abort)
    assert any("beyond --radius" in t for t in f.statustexts())
