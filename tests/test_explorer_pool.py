"""The explorer's worker pool (dynsys.app.pool): cancellation, deadlines, fairness, replacement.

Real spawned worker processes run small jobs (tests/_explorer_jobs.py); every wait is bounded.
"""

from __future__ import annotations

import asyncio
import time

import pytest

import _explorer_jobs as J
from dynsys.app.pool import WorkerPool


def _run(coro, timeout=120):
    return asyncio.run(asyncio.wait_for(coro, timeout))


async def _ready(pool, timeout=120):
    deadline = time.monotonic() + timeout
    while not all(w.state == "idle" for w in pool.workers):
        assert time.monotonic() < deadline, pool.status()
        await asyncio.sleep(0.02)


def test_results_errors_and_a_dead_worker_replaced():
    async def main():
        pool = WorkerPool(1, grace_s=1.0).start()
        try:
            await _ready(pool)
            assert (await pool.run(J.echo, (41,))).value == 41
            err = await pool.run(J.fail)
            assert err.kind == "error" and err.message == "ValueError: a job that fails"
            first = pool.workers[0].pid
            died = await pool.run(J.die)
            assert died.kind == "worker-died" and "exit code 7" in died.message
            await _ready(pool)
            assert pool.workers[0].pid != first
            assert (await pool.run(J.pid)).value == pool.workers[0].pid
        finally:
            pool.close()
    _run(main())


def test_a_newer_job_of_a_slot_cancels_the_running_one_and_the_worker_stays():
    async def main():
        pool = WorkerPool(1, grace_s=2.0).start()
        try:
            await _ready(pool)
            pid = pool.workers[0].pid
            old = asyncio.ensure_future(pool.run(J.sleep, (60,), session="p", slot="s"))
            while pool.workers[0].state != "busy":
                await asyncio.sleep(0.01)
            await asyncio.sleep(0.2)
            t0 = time.monotonic()
            new = await pool.run(J.echo, ("new",), session="p", slot="s")
            assert new.kind == "result" and new.value == "new"
            assert time.monotonic() - t0 < 10
            o = await old
            assert o.kind == "cancelled" and "newer request" in o.message
            assert pool.workers[0].pid == pid and pool.replaced == 0  # stopped by SIGINT, still warm
        finally:
            pool.close()
    _run(main())


def test_a_job_that_ignores_the_cancel_is_killed_and_replaced():
    async def main():
        pool = WorkerPool(1, grace_s=0.5).start()
        try:
            await _ready(pool)
            pid = pool.workers[0].pid
            job = asyncio.ensure_future(pool.run(J.stubborn, (60,), session="p", slot="s"))
            while pool.workers[0].state != "busy":
                await asyncio.sleep(0.01)
            await asyncio.sleep(0.3)  # it has set SIGINT to ignore
            nxt = await pool.run(J.pid, session="p", slot="s")
            assert (await job).kind == "cancelled"
            assert nxt.kind == "result" and nxt.value != pid and pool.replaced == 1
        finally:
            pool.close()
    _run(main())


def test_a_job_past_its_deadline_is_stopped():
    async def main():
        pool = WorkerPool(1, grace_s=0.5).start()
        try:
            await _ready(pool)
            t0 = time.monotonic()
            out = await pool.run(J.sleep, (60,), deadline=time.monotonic() + 0.5)
            assert out.kind == "time-limit"
            assert time.monotonic() - t0 < 0.5 + 0.5 + 10  # deadline + grace, judged with a wide margin
            assert (await pool.run(J.echo, (1,))).value == 1
        finally:
            pool.close()
    _run(main())


def test_a_job_still_waiting_at_its_deadline_is_answered_then():
    async def main():
        pool = WorkerPool(1, grace_s=0.5).start()
        try:
            await _ready(pool)
            busy = asyncio.ensure_future(pool.run(J.sleep, (3,), session="a"))
            await asyncio.sleep(0.1)
            t0 = time.monotonic()
            out = await pool.run(J.echo, (1,), session="b", deadline=time.monotonic() + 0.3)
            assert out.kind == "time-limit" and "no worker was free" in out.message
            assert time.monotonic() - t0 < 2.5  # answered at its deadline, not when the worker came free
            assert (await busy).value == "slept"
        finally:
            pool.close()
    _run(main())


def test_sessions_take_turns():
    async def main():
        pool = WorkerPool(1).start()
        try:
            await _ready(pool)
            order = []

            async def one(session, i, secs):
                out = await pool.run(J.sleep, (secs,), session=session)
                assert out.kind == "result"
                order.append((session, i))
            tasks = [asyncio.ensure_future(one("A", i, 0.3)) for i in range(4)]
            await asyncio.sleep(0.1)
            tasks.append(asyncio.ensure_future(one("B", 0, 0.01)))
            await asyncio.gather(*tasks)
            # A's first was running when B came: B is next, before A's other three
            assert order[:2] == [("A", 0), ("B", 0)], order
        finally:
            pool.close()
    _run(main())


def test_a_queued_job_of_a_slot_is_cancelled_at_once_and_close_ends_everything():
    async def main():
        pool = WorkerPool(1).start()
        await _ready(pool)
        busy = asyncio.ensure_future(pool.run(J.sleep, (60,), session="x"))
        queued = asyncio.ensure_future(pool.run(J.echo, (1,), session="p", slot="s"))
        await asyncio.sleep(0.1)
        second = asyncio.ensure_future(pool.run(J.echo, (2,), session="p", slot="s"))
        assert (await queued).kind == "cancelled"
        pids = pool.pids()
        pool.close()
        assert (await busy).kind == "closed" and (await second).kind == "closed"
        import psutil

        assert not [p for p in pids if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
    _run(main())


def test_size_must_be_positive():
    with pytest.raises(ValueError):
        WorkerPool(0)
