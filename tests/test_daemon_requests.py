"""Requests that time out leave nothing behind (issue 11, item 8): a vehicle that never answers
(e.g. while the daemon waits for home) must not grow the pending tables without limit.

On fake time: the retries run without sleeping.
"""

from __future__ import annotations

import asyncio

from usv_companion.clock import FakeClock
from usv_companion.daemon.requests import REQUEST_TIMEOUT_S, Requests
from usv_companion.mavlink.link import MAVMessage, mavlink2

N_REQUESTS = 25
RETRIES = 3


def test_timed_out_requests_leave_the_pending_tables_empty() -> None:
    async def scenario() -> tuple[list[MAVMessage], list[int | None], list[float | None], int]:
        clock = FakeClock()
        sent: list[MAVMessage] = []
        req = Requests(sent.append, clock)
        cmd = mavlink2.MAV_CMD_GET_HOME_POSITION
        tasks = [
            asyncio.ensure_future(req.command((1, 1), cmd, retries=RETRIES))
            for _ in range(N_REQUESTS)
        ]
        ptasks = [
            asyncio.ensure_future(req.param((1, 1), f"P{i}", retries=RETRIES))
            for i in range(N_REQUESTS)
        ]
        for _ in range(RETRIES + 1):
            await clock.advance(REQUEST_TIMEOUT_S + 1e-3)
        results = await asyncio.wait_for(asyncio.gather(*tasks), 5.0)
        presults = await asyncio.wait_for(asyncio.gather(*ptasks), 5.0)
        tables = (req._acks, req._params)
        return sent, results, presults, sum(len(f) for t in tables for f in t.values())

    sent, results, presults, left = asyncio.run(scenario())
    assert results == [None] * N_REQUESTS and presults == [None] * N_REQUESTS
    assert len(sent) == 2 * N_REQUESTS * RETRIES  # every attempt was sent and timed out
    assert left == 0


def test_an_answer_after_timeouts_still_resolves_and_empties_the_table() -> None:
    async def scenario() -> tuple[int | None, int]:
        clock = FakeClock()
        req = Requests(lambda m: None, clock)
        cmd = mavlink2.MAV_CMD_GET_HOME_POSITION
        task = asyncio.ensure_future(req.command((1, 1), cmd, retries=RETRIES))
        await clock.advance(REQUEST_TIMEOUT_S + 1e-3)  # first attempt times out
        await clock.advance(REQUEST_TIMEOUT_S / 2)
        assert req.pending == 1  # only the attempt in flight
        req.on_message(mavlink2.MAVLink_command_ack_message(cmd, mavlink2.MAV_RESULT_ACCEPTED))
        result = await asyncio.wait_for(task, 5.0)
        return result, req.pending

    result, left = asyncio.run(scenario())
    assert result == mavlink2.MAV_RESULT_ACCEPTED
    assert left == 0
