"""Admission control in front of the generation workers.

    admission = Admission(capacity=workers, queue_size=32, metrics=metrics)
    result = await admission.run(start_job, deadline=t0 + 10.0, gone=disconnect_event)

At most `capacity` jobs run at once (one per worker); at most `queue_size` requests wait behind
them, first come first served. A request is refused at once, 503 with Retry-After,

  * `queue_full`: the queue is full;
  * `deadline`:   its deadline would pass before it could start (judged on arrival from the queue
                  ahead of it and the recent job time, and again while it waits: a request that
                  is still queued when its deadline less one job time comes is dropped, unstarted).

A request whose client has gone (`gone` set: the HTTP disconnect) is dropped from the queue, or
not started, and never generated. Loop-agnostic: a waiter is woken on its own event loop, so one
Admission may serve requests from several loops (tests); the counters sit under a thread lock.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from collections import deque
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

from service.api.errors import ApiError

_EWMA = 0.2  # weight of the newest job time in the running estimate


class ClientGone(Exception):
    """The client disconnected before its work started: nothing was generated."""


@dataclass(eq=False)
class _Waiter:
    loop: asyncio.AbstractEventLoop
    future: asyncio.Future
    deadline: float
    granted: bool = field(default=False)


class Admission:
    def __init__(self, capacity: int, queue_size: int, *, metrics=None, job_s: float = 0.1,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.capacity, self.queue_size = max(1, int(capacity)), max(0, int(queue_size))
        self.metrics, self.clock = metrics, clock
        self.job_s = float(job_s)  # running estimate of one job's wall time
        self._busy = 0
        self._waiting: deque[_Waiter] = deque()
        self._lock = threading.Lock()

    # ---- state ---------------------------------------------------------------------------------
    @property
    def busy(self) -> int:
        return self._busy

    @property
    def depth(self) -> int:
        return len(self._waiting)

    def retry_after(self) -> int:
        """Seconds until the queue ahead has likely drained (at least 1)."""
        ahead = len(self._waiting) + self._busy
        return max(1, math.ceil(ahead * self.job_s / self.capacity))

    def _gauges(self) -> None:
        if self.metrics is not None:
            self.metrics.queue_depth.set(len(self._waiting))
            self.metrics.busy_workers.set(self._busy)

    # ---- refusals ------------------------------------------------------------------------------
    def _shed(self, reason: str, message: str) -> ApiError:
        if self.metrics is not None:
            self.metrics.shed.labels(reason).inc()
            if reason == "deadline":
                self.metrics.deadline_misses.inc()
        return ApiError(503, "overloaded" if reason == "queue_full" else "deadline", message,
                        headers={"Retry-After": str(self.retry_after())},
                        accepted={"retry_after_s": self.retry_after(), "reason": reason})

    def _gone(self) -> ClientGone:
        if self.metrics is not None:
            self.metrics.shed.labels("disconnected").inc()
        return ClientGone()

    # ---- slots ---------------------------------------------------------------------------------
    def _try_enter(self, deadline: float) -> _Waiter | None:
        """A slot now (None), or a place in the queue (the waiter); raises when refused."""
        now = self.clock()
        with self._lock:
            if self._busy < self.capacity and not self._waiting:
                self._busy += 1
                self._gauges()
                return None
            if len(self._waiting) >= self.queue_size:
                raise self._shed("queue_full", f"the queue is full ({self.queue_size} waiting for "
                                 f"{self.capacity} workers); retry after {self.retry_after()} s")
            ahead = len(self._waiting) + self._busy - self.capacity + 1
            if now + ahead * self.job_s / self.capacity + self.job_s > deadline:
                raise self._shed("deadline", f"{len(self._waiting)} requests are queued: this one could not "
                                 f"start before its deadline; retry after {self.retry_after()} s")
            loop = asyncio.get_running_loop()
            waiter = _Waiter(loop, loop.create_future(), deadline)
            self._waiting.append(waiter)
            self._gauges()
            return waiter

    def _release(self) -> None:
        """A job ended: its slot goes to the first live waiter, else back to the pool."""
        with self._lock:
            while self._waiting:
                waiter = self._waiting.popleft()
                if waiter.future.done():  # timed out or gone, already accounted for
                    continue
                waiter.granted = True
                _wake(waiter)
                self._gauges()
                return
            self._busy -= 1
            self._gauges()

    def _leave(self, waiter: _Waiter) -> bool:
        """Take a waiter out of the queue; False when a slot was already handed to it."""
        with self._lock:
            if waiter.granted:
                return False
            try:
                self._waiting.remove(waiter)
            except ValueError:
                pass
            if not waiter.future.done():
                waiter.future.cancel()
            self._gauges()
            return True

    async def _wait(self, waiter: _Waiter, gone: asyncio.Event | None) -> None:
        timeout = waiter.deadline - self.job_s - self.clock()
        watch = asyncio.ensure_future(gone.wait()) if gone is not None else None
        try:
            await asyncio.wait([waiter.future, *([watch] if watch else [])], timeout=max(timeout, 0.0),
                               return_when=asyncio.FIRST_COMPLETED)
        finally:
            if watch is not None:
                watch.cancel()
        if waiter.granted:
            return
        if not self._leave(waiter):
            return
        if gone is not None and gone.is_set():
            raise self._gone()
        raise self._shed("deadline", f"waited in the queue until its deadline without a free worker; "
                         f"retry after {self.retry_after()} s")

    # ---- the one entry point -----------------------------------------------------------------
    async def run(self, start: Callable[[], Awaitable[Any]], *, deadline: float,
                  gone: asyncio.Event | None = None) -> Any:
        """Wait for a slot (or be refused), then await `start()`; the slot is freed afterwards."""
        waiter = self._try_enter(deadline)
        if waiter is not None:
            try:
                await self._wait(waiter, gone)
            except asyncio.CancelledError:
                if not self._leave(waiter):
                    self._release()
                raise
        try:
            if gone is not None and gone.is_set():
                raise self._gone()
            t = self.clock()
            result = await start()
            self.job_s += _EWMA * (max(self.clock() - t, 0.0) - self.job_s)
            return result
        finally:
            self._release()


def _wake(waiter: _Waiter) -> None:
    def _set() -> None:
        if not waiter.future.done():
            waiter.future.set_result(True)

    try:
        running = asyncio.get_running_loop()
    except RuntimeError:
        running = None
    if running is waiter.loop:
        _set()
    else:
        waiter.loop.call_soon_threadsafe(_set)
