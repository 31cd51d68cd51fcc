"""The daemon in process on fake time against :class:`tests.support.fake_vehicle.FakeVehicle`.

    def scenario(rig: FakeRig) -> Coroutine:
        t0 = await rig.wait_engaged()
        ...
    run_fake(CASE2, scenario, auto_engage=True, telemetry_timeout=0.3)

The service's own code runs unchanged (the TaskGroup, the ticker at 50 Hz, the session with its
retries); only the clock is a :class:`usv_companion.clock.FakeClock` and the link a
:class:`tests.support.fake_vehicle.MemoryLink`, so a minute of service takes a second or two.
Waits are on fake time and bounded (``within``); the log lines of the daemon are kept with the
fake time they were written at.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tests.support.fake_vehicle import FakeVehicle, Seen
from usv_companion.clock import FakeClock
from usv_companion.config import merge_settings
from usv_companion.daemon import Daemon, DaemonHooks
from usv_companion.mission.items import mission_to_items
from usv_companion.mission.loader import load_mission
from usv_companion.mission.model import Mission
from usv_companion.vessel_io import load_vessel

STEP_S = 0.005  # fake time between checks of a waited-for condition (s)
STOP_TIMEOUT_S = 10.0  # real seconds the service may take to stop at the end of a test


class _Lines(logging.Handler):
    def __init__(self, clock: FakeClock) -> None:
        super().__init__(logging.INFO)
        self.clock = clock
        self.lines: list[tuple[float, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append((self.clock.now(), record.getMessage()))


@dataclass
class FakeRig:
    clock: FakeClock
    vehicle: Any  # a FakeVehicle, or a tests.support.fake_sitl.SitlVehicle
    daemon: Daemon
    task: asyncio.Task[int]
    _log: _Lines

    # ------------------------------------------------------------------ log lines

    def log(self) -> str:
        return "\n".join(line for _, line in self._log.lines)

    def line_count(self) -> int:
        return len(self._log.lines)

    def _find_line(self, text: str, start: int) -> tuple[float, str] | None:
        for t, line in self._log.lines[start:]:
            if text in line:
                return t, line
        return None

    # ------------------------------------------------------------------ waiting on fake time

    async def within(
        self, limit_s: float, cond: Callable[[], Any], what: str, step_s: float = STEP_S
    ) -> Any:
        """Advance fake time until ``cond()`` is truthy (its value), at most ``limit_s``.

        ``cond`` is checked every ``step_s`` of fake time: a coarser step costs less real time
        where the condition carries its own time stamp (a log line, a received message).
        """
        end = self.clock.now() + limit_s
        while True:
            got = cond()
            if got:
                return got
            if self.task.done():
                self.task.result()  # a failure of the service is the error to see
                raise AssertionError(f"the daemon stopped while waiting for {what}")
            if self.clock.now() >= end - 1e-12:
                raise AssertionError(
                    f"no {what} within {limit_s} s of fake time; log:\n"
                    + "\n".join(line for _, line in self._log.lines[-60:])
                )
            await self.clock.advance(min(step_s, max(0.0, end - self.clock.now())))

    async def wait_for_line(
        self, text: str, limit_s: float, start: int = 0, step_s: float = STEP_S
    ) -> tuple[float, str]:
        """(fake time, line) of the first log line from ``start`` containing ``text``."""
        return await self.within(
            limit_s, lambda: self._find_line(text, start), repr(text), step_s=step_s
        )

    async def wait_for(
        self, pred: Callable[[Any], bool], limit_s: float, after: float, what: str, sent=False
    ) -> Seen:
        """The first message the vehicle received (``sent``: sent) after ``after`` with ``pred``."""
        pool = self.vehicle.sent if sent else self.vehicle.received

        def find() -> Seen | None:
            return next((s for s in pool if s.t > after and pred(s.msg)), None)

        return await self.within(limit_s, find, what)

    async def wait_engaged(self, limit_s: float = 30.0) -> float:
        """Fake time of the first set-point the vehicle received after the daemon engaged."""
        t_log, _ = await self.wait_for_line("-> ENGAGED", limit_s)
        seen = await self.wait_for(
            lambda m: (
                m.get_type()
                in ("RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL", "SET_POSITION_TARGET_LOCAL_NED")
            ),
            5.0,
            after=t_log - 1.0,
            what="set-point",
        )
        return seen.t

    async def run_until(self, t: float) -> None:
        await self.clock.run_until(t)


def run_fake(
    mission_file: Path | str,
    scenario: Callable[[FakeRig], Coroutine[Any, Any, None]],
    vehicle_speed_m_s: float = 0.0,
    from_vehicle: bool = False,
    vehicle: Callable[[FakeClock, Mission], Any] | None = None,
    vessel: str | None = None,
    **settings: Any,
) -> FakeRig:
    """Run ``scenario`` against a daemon with ``settings`` on fake time; stop it after.

    ``from_vehicle``: the mission is stored on the vehicle and the daemon runs with
    ``--mission vehicle`` (it downloads it); otherwise the daemon reads ``mission_file``.
    ``vehicle``: builds the vehicle from the clock and the mission (e.g.
    :func:`tests.support.fake_sitl.sitl_vehicle`, the real SITL); a :class:`FakeVehicle` if None.
    ``vessel``: the daemon's vessel profile (``--vessel``); the mission's if None.
    """
    clock = FakeClock()
    mission = load_mission(mission_file)
    vessel_model = load_vessel(vessel or mission.vessel or "cybership2-paper")
    cfg = merge_settings(
        {},
        {
            "connect": "udpin:127.0.0.1:0",
            "mission": "vehicle" if from_vehicle else str(mission_file),
            **settings,
        },
    )
    st = mission.initial
    if vehicle is None:
        fake = FakeVehicle(
            clock,
            mission.origin or (0.0, 0.0),
            x=st.x if st else 0.0,
            y=st.y if st else 0.0,
            psi=st.psi if st else 0.0,
            speed_m_s=vehicle_speed_m_s,
        )
        if from_vehicle:
            fake.store_mission(mission_to_items(mission).items)
        the_vehicle: Any = fake
    else:
        the_vehicle = vehicle(clock, mission)
    daemon = Daemon(
        cfg,
        None if from_vehicle else mission,
        vessel_model,
        clock=clock,
        hooks=DaemonHooks(),
        link_factory=the_vehicle.link_factory,
    )
    handler = _Lines(clock)
    logger = logging.getLogger("usv_companion")
    old_level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    rig: FakeRig | None = None

    async def main() -> None:
        nonlocal rig
        task = asyncio.create_task(daemon.run())
        rig = FakeRig(clock, the_vehicle, daemon, task, handler)
        try:
            await scenario(rig)
        finally:
            if not task.done():
                daemon.request_stop("test over")
            await asyncio.wait_for(task, STOP_TIMEOUT_S)

    try:
        asyncio.run(main())
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)
    assert rig is not None
    return rig
