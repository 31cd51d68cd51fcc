"""The signing timestamp's file write stays off the event loop (issue 11, item 8).

The store below is a real :class:`TimestampStore` on a tmp file whose ``save`` first waits on a
gate: a stand-in for an fsync on a slow SD card. The thing under test is the :class:`Signer`.
"""

from __future__ import annotations

import asyncio
import threading
import time
from pathlib import Path

from usv_companion.mavlink.signing import (
    FINAL_SAVE_TIMEOUT_S,
    SAVE_INTERVAL_S,
    Signer,
    TimestampStore,
)

KEY = bytes(range(1, 33))
NOW = 1_765_000_000.0  # a Unix time in December 2025 (s)
GATE_S = 5.0  # longest a slow save waits for its gate (s)


class FakeWall:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


class SlowStore(TimestampStore):
    """Saves for real, after the gate opens (or GATE_S passes); records the saving thread."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.gate = threading.Event()
        self.started = threading.Event()
        self.saved = threading.Event()
        self.threads: list[int] = []

    def save(self, timestamp: int) -> bool:
        self.threads.append(threading.get_ident())
        self.started.set()
        self.gate.wait(GATE_S)
        ok = super().save(timestamp)
        self.saved.set()
        return ok


def test_periodic_save_runs_in_a_thread_not_in_the_event_loop(tmp_path: Path) -> None:
    store = SlowStore(tmp_path / "ts")
    wall = FakeWall(NOW)
    signer = Signer(KEY, store=store, wall_clock=wall)

    async def scenario() -> tuple[float, int]:
        t0 = time.monotonic()
        ts = signer.refresh([])  # the first refresh is due to save
        elapsed = time.monotonic() - t0
        assert await asyncio.to_thread(store.started.wait, GATE_S)
        wall.t += SAVE_INTERVAL_S
        signer.refresh([])  # due again while the first write is still stuck: not stacked
        store.gate.set()
        assert await asyncio.to_thread(store.saved.wait, GATE_S)
        assert signer._saver is not None
        await asyncio.to_thread(signer._saver.join, GATE_S)
        return elapsed, ts

    elapsed, ts = asyncio.run(scenario())
    assert elapsed < 1.0  # the loop did not wait for the disk (the gate held it for 5 s)
    assert threading.get_ident() not in store.threads
    assert len(store.threads) == 1 and signer.saves_skipped == 1
    assert TimestampStore(tmp_path / "ts").load() == ts


def test_final_save_is_synchronous_and_bounded(tmp_path: Path) -> None:
    store = SlowStore(tmp_path / "ts")
    signer = Signer(KEY, store=store, wall_clock=FakeWall(NOW))
    t0 = time.monotonic()
    signer.refresh([], force_save=True)  # the gate never opens in time
    elapsed = time.monotonic() - t0
    assert FINAL_SAVE_TIMEOUT_S * 0.9 <= elapsed < FINAL_SAVE_TIMEOUT_S + 1.0
    store.gate.set()  # let the stuck write finish so the thread ends
    assert store.saved.wait(GATE_S)
    # and a quick final save is really done when refresh returns
    fast = TimestampStore(tmp_path / "ts2")
    signer2 = Signer(KEY, store=fast, wall_clock=FakeWall(NOW + 5.0))
    ts = signer2.refresh([], force_save=True)
    assert fast.load() == ts
