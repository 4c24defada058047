"""A streamed generation as the routes see it: the chunks a worker sends, in order, on the event loop.

    stream = await gateway.open_stream(spec, options, started=t0, gone=event)
    first = await stream.first(gone)     # the header line with the grasp frame, or the request's error
    async for chunk in stream: ...       # frame lines as they are made, then the closing (or error) line
    stream.cancel()                      # the client left: the worker stops at its next keyframe

The worker's feeding thread pushes each chunk with `push_threadsafe`; the gateway's task pushes
the end (a `StreamEnd`, once the motion is stored) or an exception. A failure before the first
chunk is raised by `first()` (so the route answers it with its HTTP status: 503 + Retry-After from
admission, 422, ...); one after it becomes an error line.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field

from starlette.requests import ClientDisconnect
from starlette.responses import StreamingResponse

from service.api.admission import ClientGone
from service.api.errors import ApiError
from service.export.stream_json import line


class EagerStreamingResponse(StreamingResponse):
    """Starlette's StreamingResponse, but the headers and the first chunk are written before its
    disconnect listener and task group start (they cost ~0.5 ms of the first frame's 3-4); the
    rest streams as Starlette streams it, a client that leaves cancelling the body iterator.
    on_first() is called once the first chunk's bytes were handed to the server's transport."""

    def __init__(self, content, *, on_first: Callable[[], None] | None = None, **kwargs) -> None:
        super().__init__(content, **kwargs)
        self._on_first = on_first
        self._started = False

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await super().__call__(scope, receive, send)
            return
        body = self.body_iterator.__aiter__()
        await send({"type": "http.response.start", "status": self.status_code, "headers": self.raw_headers})
        try:
            first = await body.__anext__()
        except StopAsyncIteration:
            await send({"type": "http.response.body", "body": b"", "more_body": False})
            return
        try:
            await send({"type": "http.response.body", "body": first, "more_body": True})
        except OSError:
            await body.aclose()
            raise ClientDisconnect() from None
        if self._on_first is not None:
            self._on_first()
        self.body_iterator, self._started = body, True
        await super().__call__(scope, receive, send)

    async def stream_response(self, send) -> None:
        if not self._started:  # a WebSocket denial response: Starlette's own way
            await super().stream_response(send)
            return
        async for chunk in self.body_iterator:
            if not isinstance(chunk, bytes | memoryview):
                chunk = chunk.encode(self.charset)
            await send({"type": "http.response.body", "body": chunk, "more_body": True})
        await send({"type": "http.response.body", "body": b"", "more_body": False})


@dataclass
class StreamEnd:
    """The closing message, less the route's timings (first_frame, total)."""

    message: dict
    timings_ms: dict[str, float] = field(default_factory=dict)

    def line(self, **timings: float) -> bytes:
        return line({**self.message, "timings_ms": {**self.timings_ms, **timings}})


def error_message(e: BaseException) -> dict:
    if isinstance(e, ApiError):
        return {"type": "error", "status": e.status, "error": e.code, "message": e.message, "details": e.details}
    return {"type": "error", "status": 500, "error": "internal_error", "message": f"internal error ({type(e).__name__})"}


class MotionStream:
    def __init__(self, cancel: Callable[[], None]) -> None:
        self._loop = asyncio.get_running_loop()
        self._queue: asyncio.Queue = asyncio.Queue()
        self._cancel = cancel
        self.ended = False  # the end or an error was queued
        self.task: asyncio.Task | None = None

    # ---- the producers -----------------------------------------------------------------------
    def push_threadsafe(self, chunk: bytes) -> None:
        self._loop.call_soon_threadsafe(self._queue.put_nowait, chunk)

    def finish(self, item: StreamEnd | BaseException) -> None:
        self.ended = True
        self._queue.put_nowait(item)

    # ---- the consumer ------------------------------------------------------------------------
    async def first(self, gone: asyncio.Event | None = None) -> bytes:
        """The first chunk (header + grasp frame); raises the error that came instead, or
        ClientGone (after cancelling) when the client left first."""
        get = asyncio.ensure_future(self._queue.get())
        watch = asyncio.ensure_future(gone.wait()) if gone is not None else None
        await asyncio.wait([get, *([watch] if watch else [])], return_when=asyncio.FIRST_COMPLETED)
        if watch is not None:
            watch.cancel()
        if not get.done():
            get.cancel()
            self.cancel()
            raise ClientGone()
        item = get.result()
        if isinstance(item, BaseException):
            raise item
        if isinstance(item, StreamEnd):  # cannot happen: a stream's first chunk is its header
            raise ApiError(500, "internal_error", "the stream ended before its header")
        return item

    async def rest(self) -> AsyncIterator[bytes | StreamEnd | dict]:
        """The chunks after the first: bytes, then a StreamEnd, or an error message (dict)."""
        while True:
            item = await self._queue.get()
            if isinstance(item, BaseException):
                yield error_message(item)
                return
            yield item
            if isinstance(item, StreamEnd):
                return

    def cancel(self) -> None:
        """The client has gone: stop the worker (a no-op once the stream has ended)."""
        if not self.ended:
            self._cancel()
