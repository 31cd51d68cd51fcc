"""The control loop's timing logic, against an injected fake clock (no real sleeps)."""

from __future__ import annotations

import asyncio
import math

import pytest

from usv_companion.clock import FakeClock, Histogram, Tick, Ticker, TickSchedule


def run(coro):  # type: ignore[no-untyped-def]
    return asyncio.run(coro)


def test_schedule_deadlines_are_start_plus_k_periods_without_drift() -> None:
    sched = TickSchedule(period=0.02, start=1000.0)
    deadlines = []
    for _ in range(100_000):
        deadlines.append(sched.deadline)
        assert sched.next(sched.deadline + 0.001) == 0  # each tick takes 1 ms
    # computed from k, not accumulated: the 100000th deadline is exact to rounding of one product
    assert deadlines[-1] == pytest.approx(1000.0 + 99_999 * 0.02, abs=1e-9)
    accumulated = 1000.0
    for _ in range(99_999):
        accumulated += 0.02
    assert abs(accumulated - deadlines[-1]) > abs(1000.0 + 99_999 * 0.02 - deadlines[-1])


def test_schedule_skips_the_deadlines_an_overrun_missed_and_counts_them() -> None:
    sched = TickSchedule(period=0.02, start=0.0)
    # tick 0 overruns to t = 0.065: deadlines 0.02, 0.04, 0.06 are missed, 0.08 is next
    assert sched.next(0.065) == 3
    assert sched.index == 4
    assert sched.deadline == pytest.approx(0.08)
    # ending exactly on a deadline is not an overrun of it
    assert sched.next(0.10) == 0
    assert sched.deadline == pytest.approx(0.10)


def test_schedule_rejects_a_non_positive_period() -> None:
    with pytest.raises(ValueError, match="positive"):
        TickSchedule(period=0.0, start=0.0)


def test_ticker_starts_each_tick_at_its_deadline_on_an_exact_clock() -> None:
    clock = FakeClock(start=50.0)
    ticker = Ticker(clock, period=0.02)
    starts: list[float] = []

    async def main() -> None:
        task = asyncio.create_task(ticker.run(lambda tick: starts.append(tick.start)))
        await clock.advance(1.0)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    run(main())
    assert len(starts) == 51  # t = 50.00, 50.02, ..., 51.00
    for k, s in enumerate(starts):
        assert s == pytest.approx(50.0 + 0.02 * k, abs=1e-12)
    assert ticker.stats.jitter.max == 0.0
    assert ticker.stats.skipped == 0
    assert ticker.stats.rate_hz == pytest.approx(50.0)


def test_late_wakeups_do_not_shift_the_schedule_and_are_measured_as_jitter() -> None:
    clock = FakeClock(start=0.0)
    # every wake-up 3 ms late, every fifth one 7 ms late
    clock.lateness = lambda d: 0.007 if round(d / 0.02) % 5 == 0 else 0.003
    ticker = Ticker(clock, period=0.02)
    ticks: list[Tick] = []

    async def main() -> None:
        task = asyncio.create_task(ticker.run(ticks.append, max_ticks=50))
        await clock.advance(2.0)
        await task

    run(main())
    assert len(ticks) == 50
    for k, tick in enumerate(ticks):
        assert tick.deadline == pytest.approx(0.02 * k, abs=1e-12)  # no drift from lateness
    lateness = [t.lateness for t in ticks[1:]]
    assert min(lateness) == pytest.approx(0.003, abs=1e-9)
    assert max(lateness) == pytest.approx(0.007, abs=1e-9)
    j = ticker.stats.jitter
    assert j.percentile(50) == pytest.approx(0.003, rel=0.02)
    assert j.percentile(99) == pytest.approx(0.007, rel=0.02)


def test_an_overrunning_tick_skips_missed_deadlines_and_reports_not_on_time() -> None:
    clock = FakeClock(start=0.0)
    on_time: list[bool] = []
    ticker = Ticker(clock, period=0.02, on_tick=lambda tick, ok: on_time.append(ok))
    ticks: list[Tick] = []

    def body(tick: Tick) -> None:
        ticks.append(tick)
        if tick.index == 3:
            clock.jump(0.05)  # this tick's work takes 50 ms: deadlines 0.08 and 0.10 are lost

    async def main() -> None:
        task = asyncio.create_task(ticker.run(body, max_ticks=6))
        await clock.advance(1.0)
        await task

    run(main())
    assert [t.index for t in ticks] == [0, 1, 2, 3, 6, 7]
    assert ticks[4].skipped == 2
    assert ticks[4].dt == pytest.approx(0.06)  # the controller advances s over the gap
    assert ticks[4].deadline == pytest.approx(0.12)
    assert on_time == [True, True, True, False, True, True]
    assert ticker.stats.skipped == 2
    assert ticker.stats.late == 1


def test_a_tick_later_than_the_tolerance_is_not_on_time() -> None:
    clock = FakeClock(start=0.0)
    clock.lateness = lambda d: 0.015 if abs(d - 0.04) < 1e-9 else 0.0
    flags: list[bool] = []
    ticker = Ticker(clock, period=0.02, on_tick=lambda tick, ok: flags.append(ok))

    async def main() -> None:
        task = asyncio.create_task(ticker.run(lambda tick: None, max_ticks=4))
        await clock.advance(0.2)
        await task

    run(main())
    assert flags == [True, True, False, True]  # 15 ms late > 10 ms (half a period)


def test_an_exception_in_the_body_propagates_out_of_the_loop() -> None:
    clock = FakeClock()
    ticker = Ticker(clock, period=0.02)

    def body(tick: Tick) -> None:
        if tick.index == 2:
            raise RuntimeError("boom in tick 2")

    async def main() -> None:
        task = asyncio.create_task(ticker.run(body))
        await clock.advance(0.1)
        with pytest.raises(RuntimeError, match="boom in tick 2"):
            await task

    run(main())


def test_fake_clock_wakes_sleepers_in_deadline_order() -> None:
    clock = FakeClock(start=0.0)
    woke: list[tuple[str, float]] = []

    async def sleeper(name: str, at: float) -> None:
        await clock.sleep_until(at)
        woke.append((name, clock.now()))

    async def main() -> None:
        tasks = [asyncio.create_task(sleeper(n, a)) for n, a in (("b", 0.3), ("a", 0.1))]
        await clock.advance(0.2)
        assert woke == [("a", 0.1)]
        await clock.advance(0.2)
        await asyncio.gather(*tasks)

    run(main())
    assert woke == [("a", 0.1), ("b", 0.3)]
    assert clock.now() == pytest.approx(0.4)


def test_histogram_percentiles_within_bin_resolution() -> None:
    h = Histogram()
    values = [1e-4 * (i + 1) for i in range(1000)]  # 0.1 ms .. 100 ms, uniform
    for v in values:
        h.add(v)
    h.add(math.nan)  # ignored
    assert h.count == 1000
    assert h.percentile(50) == pytest.approx(0.05, rel=0.015)
    assert h.percentile(99) == pytest.approx(0.099, rel=0.015)
    assert h.max == pytest.approx(0.1)
    assert h.mean == pytest.approx(sum(values) / 1000)
    assert Histogram().percentile(50) is None


def test_clock_wait_for_times_out_on_fake_time_and_returns_a_result_in_time() -> None:
    from usv_companion.clock import wait_for

    clock = FakeClock(start=0.0)

    async def main() -> None:
        loop = asyncio.get_running_loop()
        never: asyncio.Future[int] = loop.create_future()
        task = asyncio.create_task(wait_for(clock, never, 0.5))
        await clock.advance(0.49)
        assert not task.done()
        await clock.advance(0.02)
        with pytest.raises(TimeoutError):
            await task
        assert never.cancelled()  # as asyncio.wait_for, the awaited thing is cancelled
        soon: asyncio.Future[int] = loop.create_future()
        task = asyncio.create_task(wait_for(clock, soon, 0.5))
        await clock.advance(0.1)
        soon.set_result(7)
        assert await task == 7
        assert clock.next_deadline is None  # its timer is gone

    run(main())
