"""Per-leg path-following quality: RMS and max cross-track error, and time to settle, for each
leg of a mission, accumulated tick by tick while the daemon follows the path.

A leg is the span [s_start, s_end) of arc length (:class:`usv_companion.mission.model.Leg`).
Each control tick gives (t, s, y_e); the leg of s collects them. When s leaves the leg (or the
mission ends, or the run stops), the leg's summary is final:

    RMS    = sqrt(mean(y_e^2))            over the leg's ticks                     (m)
    max    = max |y_e|                                                             (m)
    T_s    = t_out - t_in                 t_out: the end of the last excursion of
                                          |y_e| >= SETTLE_BOUND_M longer than MAX_EXCURSION_S;
                                          t_in: the leg's first tick                (s)

T_s is 0 for a leg entered already settled, and None ("never") when |y_e| is outside the band
at the leg's last tick. Short excursions (one telemetry spike) do not count, as in
:func:`usv_companion.metrics.robust_settle_time`.

Pure: no I/O.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["SETTLE_BOUND_M", "LegQuality", "LegSummary"]

SETTLE_BOUND_M = 0.5  # |y_e| band of a leg's settle time (m)
MAX_EXCURSION_S = 0.5  # an excursion outside the band this short is ignored (s)


@dataclass(frozen=True)
class LegSummary:
    """One leg's quality (see the module docstring)."""

    index: int  # 0-based leg number
    label: str
    ticks: int
    duration_s: float
    rms_y_e_m: float
    max_y_e_m: float
    settle_s: float | None  # None: not settled at the leg's last tick
    complete: bool  # False: the run stopped on this leg

    def statustext(self) -> str:
        """A STATUSTEXT of at most 50 characters."""
        ts = "never" if self.settle_s is None else f"{self.settle_s:.1f}s"
        end = "done" if self.complete else "stop"
        text = (
            f"USV leg {self.index + 1} {end} rms {self.rms_y_e_m:.2f} "
            f"max {self.max_y_e_m:.2f} ts {ts}"
        )
        return text[:50]

    def as_dict(self) -> dict[str, object]:
        return {
            "leg": self.index + 1,
            "label": self.label,
            "ticks": self.ticks,
            "duration_s": self.duration_s,
            "rms_y_e_m": self.rms_y_e_m,
            "max_y_e_m": self.max_y_e_m,
            "settle_s": self.settle_s,
            "complete": self.complete,
        }


class _Acc:
    def __init__(self, index: int, t: float) -> None:
        self.index = index
        self.t_in = t
        self.t_last = t
        self.n = 0
        self.sq = 0.0
        self.max = 0.0
        self.settled_from = t  # end of the last long excursion
        self.out_since: float | None = None  # start of the current excursion

    def add(self, t: float, y_e: float, bound: float) -> None:
        a = abs(y_e)
        self.n += 1
        self.sq += a * a
        self.max = max(self.max, a)
        self.t_last = t
        if not a < bound:
            if self.out_since is None:
                self.out_since = t
        elif self.out_since is not None:
            if t - self.out_since > MAX_EXCURSION_S or self.out_since <= self.t_in:
                self.settled_from = t
            self.out_since = None


class LegQuality:
    """Accumulates the per-leg quality of one run.

    Parameters
    ----------
    starts : each leg's s_start (m), increasing; the first leg also takes s below it.
    labels : each leg's name for the report (e.g. "1 line").
    bound : the settle band (m).
    """

    def __init__(
        self, starts: Sequence[float], labels: Sequence[str], bound: float = SETTLE_BOUND_M
    ) -> None:
        self.starts = tuple(starts)
        self.labels = tuple(labels)
        self.bound = bound
        self.done: list[LegSummary] = []
        self._cur: _Acc | None = None

    def leg_of(self, s: float) -> int:
        return min(max(bisect.bisect_right(self.starts, s) - 1, 0), len(self.starts) - 1)

    @property
    def current(self) -> int | None:
        return None if self._cur is None else self._cur.index

    def running(self) -> tuple[float, float] | None:
        """(RMS, max) of |y_e| so far on the current leg (m)."""
        c = self._cur
        if c is None or c.n == 0:
            return None
        return math.sqrt(c.sq / c.n), c.max

    def update(self, t: float, s: float, y_e: float) -> list[LegSummary]:
        """Take one tick; the legs this tick finished (usually none)."""
        if not (math.isfinite(s) and math.isfinite(y_e)):
            return []
        i = self.leg_of(s)
        ended: list[LegSummary] = []
        if self._cur is not None and i != self._cur.index:
            ended.append(self._finish(complete=True))  # s moved on (a loop wraps to leg 1)
        if self._cur is None:
            self._cur = _Acc(i, t)
        self._cur.add(t, y_e, self.bound)
        return ended

    def finish(self, complete: bool) -> LegSummary | None:
        """End the current leg (mission end: complete; run stopped: not)."""
        if self._cur is None:
            return None
        return self._finish(complete)

    def _finish(self, complete: bool) -> LegSummary:
        c = self._cur
        assert c is not None
        self._cur = None
        settled: float | None = c.settled_from - c.t_in
        if c.out_since is not None:  # outside the band at the last tick
            settled = None
        summary = LegSummary(
            index=c.index,
            label=self.labels[c.index] if c.index < len(self.labels) else str(c.index + 1),
            ticks=c.n,
            duration_s=c.t_last - c.t_in,
            rms_y_e_m=math.sqrt(c.sq / c.n) if c.n else math.nan,
            max_y_e_m=c.max,
            settle_s=settled,
            complete=complete,
        )
        self.done.append(summary)
        return summary
