"""Time for the daemon: an injectable clock, a drift-free tick schedule, and latency statistics.

asyncio has no replaceable clock, so everything in the daemon that waits or reads the time goes
through a :class:`Clock`: :class:`MonotonicClock` in service, :class:`FakeClock` in tests, where
time moves only when the test says so and every wake-up is exact (or exactly as late as the
test asks).

The control loop runs on :class:`TickSchedule`: tick k is due at ``start + k * period``,
computed from k rather than accumulated, so rounding and late wake-ups never make the schedule
drift. A tick that overruns the next deadline skips the ticks it missed (they are counted, not
bunched up). :class:`Histogram` keeps all-time percentiles of jitter and latency in bounded
memory, for a service that runs for days.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import math
import selectors
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Protocol, TypeVar

T = TypeVar("T")


class Clock(Protocol):
    """Monotonic time in seconds, and a way to sleep until a given instant of it."""

    def now(self) -> float: ...

    async def sleep_until(self, deadline: float) -> None: ...


class MonotonicClock:
    """``time.monotonic`` (the clock asyncio's loop runs on), with ``asyncio.sleep``."""

    def now(self) -> float:
        return time.monotonic()

    async def sleep_until(self, deadline: float) -> None:
        delay = deadline - time.monotonic()
        # A deadline already past still yields once, so a late loop never starves other tasks.
        await asyncio.sleep(delay if delay > 0.0 else 0.0)


def precise_event_loop() -> asyncio.AbstractEventLoop:
    """An event loop whose timers wake to the microsecond: ``select()`` instead of ``epoll``.

    epoll_wait takes its timeout in whole milliseconds (``selectors.EpollSelector`` rounds it
    up), so a 50 Hz loop on the default loop wakes up to 1 ms late on every tick; select takes
    microseconds. The daemon watches only a handful of descriptors, far below select's limit.
    Use it as ``asyncio.Runner(loop_factory=precise_event_loop)``.
    """
    return asyncio.SelectorEventLoop(selectors.SelectSelector())


class FakeClock:
    """A clock that moves only when told to; for testing timing logic without real sleeps.

    ``await clock.advance(dt)`` moves time forward, waking every sleeper whose deadline falls in
    the interval, in deadline order, with ``now()`` equal to that deadline plus ``lateness`` (a
    function of the deadline, 0 by default: the test decides how late each wake-up is). Between
    wake-ups the woken tasks run until they block again.
    ``jump(dt)`` moves time without waking anyone: what a slow computation inside a tick looks
    like from outside.
    """

    def __init__(self, start: float = 1000.0) -> None:
        self._t = float(start)
        self._sleepers: list[tuple[float, int, asyncio.Future[None]]] = []
        self._seq = itertools.count()
        self.lateness: Callable[[float], float] = lambda deadline: 0.0

    def now(self) -> float:
        return self._t

    async def sleep_until(self, deadline: float) -> None:
        if deadline <= self._t:
            await asyncio.sleep(0)
            return
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        heapq.heappush(self._sleepers, (deadline, next(self._seq), fut))
        await fut

    def jump(self, dt: float) -> None:
        """Move time forward by ``dt`` without waking sleepers (they wake at the next advance)."""
        self._t += dt

    @property
    def next_deadline(self) -> float | None:
        """The earliest pending wake-up, if any."""
        live = [d for d, _, f in self._sleepers if not f.done()]
        return min(live) if live else None

    async def advance(self, dt: float) -> None:
        """Move time forward by ``dt``, waking sleepers in order (see the class docstring)."""
        target = self._t + dt
        await settle()  # tasks that are about to sleep register first
        while self._sleepers and self._sleepers[0][0] <= target:
            deadline, _, fut = heapq.heappop(self._sleepers)
            if fut.done():  # cancelled sleeper
                continue
            self._t = max(self._t, deadline + self.lateness(deadline))
            fut.set_result(None)
            await settle()
        self._t = max(self._t, target)
        await settle()

    async def run_until(self, t: float) -> None:
        """Advance to absolute time ``t``."""
        await self.advance(max(0.0, t - self._t))


async def wait_for(clock: Clock, aw: Awaitable[T], timeout: float) -> T:
    """``asyncio.wait_for`` on an injected clock: the result of ``aw``, or TimeoutError.

    The time-out is a ``clock.sleep_until(now + timeout)`` raced against ``aw``, so on a
    :class:`FakeClock` it expires when the test advances time past it, never in real time.
    On a time-out (or if the caller is cancelled) ``aw`` is cancelled, as asyncio's does.
    """
    inner = asyncio.ensure_future(aw)
    if inner.done():
        return inner.result()
    timer = asyncio.ensure_future(clock.sleep_until(clock.now() + timeout))
    try:
        await asyncio.wait((inner, timer), return_when=asyncio.FIRST_COMPLETED)
    except BaseException:
        inner.cancel()
        raise
    finally:
        timer.cancel()
    if inner.done():
        return inner.result()
    inner.cancel()
    raise TimeoutError(f"no result within {timeout:g} s")


async def settle(rounds: int = 20) -> None:
    """Let ready tasks run: passes of the event loop, at most ``rounds``, until two passes in a
    row found nothing else ready (every other task blocked on a sleeper, a future, I/O: the
    second pass also polls the selector, for what a socket holds already).

    :class:`FakeClock` settles after every wake-up; with always ``rounds`` passes, the empty
    ones were about a quarter of the CPU of the tests on fake time. Loops without asyncio's
    ready queue (``_ready``) get all ``rounds``.
    """
    ready = getattr(asyncio.get_running_loop(), "_ready", None)
    idle = 0
    for _ in range(rounds):
        await asyncio.sleep(0)
        idle = idle + 1 if ready is not None and not ready else 0
        if idle == 2:
            return


# --------------------------------------------------------------------------- tick schedule


@dataclass
class TickSchedule:
    """Deadlines ``start + k * period`` for k = 0, 1, 2, ... (drift-free).

    ``index`` is the tick now due. After running a tick call :meth:`next` with the current time:
    it moves ``index`` to the first deadline that is still in the future (or exactly now) and
    returns how many deadlines were skipped because the tick overran them.
    """

    period: float  # s
    start: float  # s, on the clock's time base
    index: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period) and self.period > 0.0):
            raise ValueError(f"tick period must be positive, got {self.period!r}")

    @property
    def deadline(self) -> float:
        """When the current tick is due (s)."""
        return self.start + self.index * self.period

    def next(self, now: float) -> int:
        """Advance past the tick just run; return the number of deadlines skipped."""
        self.index += 1
        if now <= self.deadline:
            return 0
        # The first index whose deadline is >= now; everything before it was missed.
        due = math.ceil((now - self.start) / self.period - 1e-9)
        skipped = max(0, due - self.index)
        self.index += skipped
        return skipped


# --------------------------------------------------------------------------- statistics


class Histogram:
    """Percentiles of a positive quantity in bounded memory: log-spaced bins.

    Bins are ``BINS_PER_DECADE`` per decade from ``lo`` to ``hi`` (relative resolution about
    1.2 %), with under- and overflow bins; a percentile is reported as the geometric centre of
    its bin (the under/overflow bins report ``lo`` / the largest value seen). ``min``, ``max``,
    ``count`` and ``mean`` are exact.
    """

    BINS_PER_DECADE = 200

    def __init__(self, lo: float = 1e-6, hi: float = 100.0) -> None:
        if not (0 < lo < hi):
            raise ValueError("histogram needs 0 < lo < hi")
        self.lo = lo
        self.hi = hi
        self._scale = self.BINS_PER_DECADE / math.log(10.0)
        self._n_bins = math.ceil(math.log(hi / lo) * self._scale)
        self._counts = [0] * (self._n_bins + 2)  # [underflow, bins..., overflow]
        self.count = 0
        self.total = 0.0
        self.min = math.inf
        self.max = -math.inf

    def add(self, value: float) -> None:
        if not math.isfinite(value):
            return
        self.count += 1
        self.total += value
        self.min = min(self.min, value)
        self.max = max(self.max, value)
        if value < self.lo:
            self._counts[0] += 1
        elif value >= self.hi:
            self._counts[-1] += 1
        else:
            self._counts[1 + int(math.log(value / self.lo) * self._scale)] += 1

    @property
    def mean(self) -> float | None:
        return self.total / self.count if self.count else None

    def percentile(self, p: float) -> float | None:
        """The p-th percentile (0..100), or None when empty."""
        if self.count == 0:
            return None
        rank = max(1, math.ceil(self.count * p / 100.0))
        seen = 0
        for i, c in enumerate(self._counts):
            seen += c
            if seen >= rank:
                if i == 0:
                    return min(self.lo, self.max)
                if i == len(self._counts) - 1:
                    return self.max
                centre = self.lo * math.exp((i - 1 + 0.5) / self._scale)
                return min(max(centre, self.min), self.max)
        return self.max

    def summary(self) -> dict[str, float | int | None]:
        return {
            "count": self.count,
            "p50": self.percentile(50),
            "p99": self.percentile(99),
            "max": self.max if self.count else None,
        }


# --------------------------------------------------------------------------- the tick loop


@dataclass(frozen=True)
class Tick:
    """One tick of :class:`Ticker` as its body sees it."""

    index: int  # schedule index k of this tick
    deadline: float  # when it was due (s, clock time)
    start: float  # when it actually started (s)
    skipped: int  # deadlines skipped just before this tick (overrun of the previous one)
    dt: float  # deadline minus the previous tick's deadline (s); the period on the first tick

    @property
    def lateness(self) -> float:
        """start - deadline (s), >= 0 with a real clock."""
        return self.start - self.deadline


@dataclass
class TickerStats:
    """What the loop measured: tick jitter, body duration, skipped deadlines."""

    ticks: int = 0
    skipped: int = 0
    late: int = 0  # ticks that were not on time (see Ticker.on_time_tolerance)
    first_start: float | None = None
    last_start: float | None = None

    def __post_init__(self) -> None:
        self.jitter = Histogram()  # |start - deadline| (s)
        self.work = Histogram()  # body duration (s)

    @property
    def rate_hz(self) -> float | None:
        """Ticks per second achieved between the first and last tick."""
        if self.ticks < 2 or self.first_start is None or self.last_start is None:
            return None
        span = self.last_start - self.first_start
        return (self.ticks - 1) / span if span > 0 else None


class Ticker:
    """Run a synchronous body on a drift-free schedule (see :class:`TickSchedule`).

    Parameters
    ----------
    clock : the time source.
    period : tick period (s).
    on_tick : called after every tick as ``on_tick(tick, on_time)``; ``on_time`` is True when
        the tick started within ``on_time_tolerance`` of its deadline and its body ended before
        the next deadline. This is the hook for a watchdog (systemd ``WATCHDOG=1``): a stalled or
        overrunning loop stops the pings.
    on_time_tolerance : allowed lateness (s); half a period by default.
    """

    def __init__(
        self,
        clock: Clock,
        period: float,
        on_tick: Callable[[Tick, bool], None] | None = None,
        on_time_tolerance: float | None = None,
    ) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"tick period must be positive, got {period!r}")
        self.clock = clock
        self.period = period
        self.on_tick = on_tick
        self.tolerance = 0.5 * period if on_time_tolerance is None else on_time_tolerance
        self.stats = TickerStats()
        self.schedule: TickSchedule | None = None

    async def run(self, body: Callable[[Tick], None], max_ticks: int | None = None) -> None:
        """Tick forever (or ``max_ticks`` times). Exceptions from ``body`` propagate."""
        sched = TickSchedule(self.period, self.clock.now())
        self.schedule = sched
        prev_deadline = sched.deadline - self.period
        skipped = 0
        st = self.stats
        while max_ticks is None or st.ticks < max_ticks:
            await self.clock.sleep_until(sched.deadline)
            start = self.clock.now()
            tick = Tick(sched.index, sched.deadline, start, skipped, sched.deadline - prev_deadline)
            body(tick)
            end = self.clock.now()
            prev_deadline = sched.deadline
            skipped = sched.next(end)
            st.ticks += 1
            st.skipped += skipped
            if st.first_start is None:
                st.first_start = start
            st.last_start = start
            st.jitter.add(abs(tick.lateness))
            st.work.add(end - start)
            on_time = tick.lateness <= self.tolerance and skipped == 0
            if not on_time:
                st.late += 1
            if self.on_tick is not None:
                self.on_tick(tick, on_time)
