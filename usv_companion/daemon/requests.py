"""Requests to the vehicle that wait for an answer: COMMAND_LONG -> COMMAND_ACK, and
PARAM_REQUEST_READ -> PARAM_VALUE, each retried a few times.

Every wait is on the injected :class:`usv_companion.clock.Clock` (``clock.wait_for``), so a test
on :class:`usv_companion.clock.FakeClock` runs the retries without sleeping.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from typing import TypeVar

from ..clock import Clock, wait_for
from ..mavlink.link import MAVMessage, mavlink2

REQUEST_TIMEOUT_S = 0.5  # one COMMAND_LONG / PARAM_REQUEST_READ attempt (s)
REQUEST_RETRIES = 4

_K = TypeVar("_K")
_T = TypeVar("_T")


def _forget(table: dict[_K, list[asyncio.Future[_T]]], key: _K, fut: asyncio.Future[_T]) -> None:
    """Take a future that is no longer awaited out of its pending table (drop empty keys).

    Without this, every attempt that times out (e.g. a COMMAND_LONG the vehicle never answers
    while the daemon waits for home) leaves its future behind until an answer of that kind
    arrives, which may be never.
    """
    waiting = table.get(key)
    if waiting is None:
        return
    with contextlib.suppress(ValueError):
        waiting.remove(fut)
    if not waiting:
        del table[key]


class Requests:
    """COMMAND_LONG with COMMAND_ACK, and PARAM_REQUEST_READ with PARAM_VALUE, with retries."""

    @property
    def pending(self) -> int:
        """Futures still waiting for an answer (0 when no request is in flight)."""
        return sum(map(len, self._acks.values())) + sum(map(len, self._params.values()))

    def __init__(self, send: Callable[[MAVMessage], None], clock: Clock) -> None:
        self._send = send
        self._clock = clock
        self._acks: dict[int, list[asyncio.Future[int]]] = {}
        self._params: dict[str, list[asyncio.Future[float]]] = {}

    def on_message(self, msg: MAVMessage) -> None:
        mtype = msg.get_type()
        if mtype == "COMMAND_ACK":
            if msg.result == mavlink2.MAV_RESULT_IN_PROGRESS:
                return
            for fut in self._acks.pop(int(msg.command), []):
                if not fut.done():
                    fut.set_result(int(msg.result))
        elif mtype == "PARAM_VALUE":
            name = str(msg.param_id).rstrip("\x00")
            for pfut in self._params.pop(name, []):
                if not pfut.done():
                    pfut.set_result(float(msg.param_value))

    async def _ask(
        self,
        table: dict[_K, list[asyncio.Future[_T]]],
        key: _K,
        message: Callable[[int], MAVMessage],
        timeout: float,
        retries: int,
    ) -> _T | None:
        """Send ``message(attempt)`` until the answer filed under ``key`` in ``table`` comes;
        the answer, or None after ``retries`` timed-out attempts. A timed-out attempt leaves
        nothing behind in the table."""
        loop = asyncio.get_running_loop()
        for attempt in range(retries):
            fut: asyncio.Future[_T] = loop.create_future()
            table.setdefault(key, []).append(fut)
            self._send(message(attempt))
            try:
                return await wait_for(self._clock, fut, timeout)
            except TimeoutError:
                continue
            finally:
                _forget(table, key, fut)
        return None

    async def command(
        self,
        target: tuple[int, int],
        command: int,
        params: tuple[float, ...] = (),
        timeout: float = REQUEST_TIMEOUT_S,
        retries: int = REQUEST_RETRIES,
    ) -> int | None:
        """Send a COMMAND_LONG until it is acknowledged; the MAV_RESULT, or None on timeout."""
        p = (tuple(float(x) for x in params) + (0.0,) * 7)[:7]

        def message(attempt: int) -> MAVMessage:  # confirmation = the attempt number
            return mavlink2.MAVLink_command_long_message(target[0], target[1], command, attempt, *p)

        return await self._ask(self._acks, command, message, timeout, retries)

    async def param(
        self,
        target: tuple[int, int],
        name: str,
        timeout: float = REQUEST_TIMEOUT_S,
        retries: int = REQUEST_RETRIES,
    ) -> float | None:
        """Read one parameter; None when the vehicle never answers (it does not have it)."""
        msg = mavlink2.MAVLink_param_request_read_message(
            target[0], target[1], name.encode("ascii"), -1
        )
        return await self._ask(self._params, name, lambda _: msg, timeout, retries)

    async def param_set(
        self,
        target: tuple[int, int],
        name: str,
        value: float,
        timeout: float = REQUEST_TIMEOUT_S,
        retries: int = REQUEST_RETRIES,
    ) -> float | None:
        """PARAM_SET one parameter; the value the vehicle echoes in PARAM_VALUE, or None."""
        msg = mavlink2.MAVLink_param_set_message(
            target[0],
            target[1],
            name.encode("ascii"),
            float(value),
            mavlink2.MAV_PARAM_TYPE_REAL32,
        )
        return await self._ask(self._params, name, lambda _: msg, timeout, retries)
