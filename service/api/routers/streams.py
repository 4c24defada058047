"""Streamed motions: POST /v1/motions/stream (NDJSON) and the WebSocket /v1/motions/ws.

Both take the body of POST /v1/motions and send the messages of service.export.stream_json: a
header line (id, skeleton, convention, object), one line per output frame as soon as it exists
(the grasp frame first, before any network runs), then a closing line with the links to the
stored motion (what POST /v1/motions returns for the same request). The generation goes through
the same admission as POST /v1/motions: refused (503 + Retry-After), or rejected (422), before
anything is streamed. A client that leaves stops the generation at the next keyframe, and the
motion is not stored.

`format` and `include_mesh` are accepted and ignored (a stream is JSON; the closing line links
to the glTF forms); `include_positions` adds world joint positions to each frame.
"""

from __future__ import annotations

import asyncio
import json
import time

from fastapi import APIRouter, Body, Depends, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import Response, StreamingResponse
from pydantic import ValidationError

from service.api.admission import ClientGone
from service.api.deps import client_watch, get_engine, url_prefix
from service.api.documents import now_ms
from service.api.errors import ApiError, request_validation_error
from service.api.gateway import Gateway, RenderOptions
from service.api.routers.motions import _POST_ERRORS, _started
from service.api.schemas import ErrorResponse, MotionCreate, StreamEndMessage, StreamFrameMessage, StreamHeaderMessage
from service.api.streaming import EagerStreamingResponse, MotionStream, StreamEnd, error_message
from service.api.workers import STREAM
from service.export.stream_json import MEDIA_TYPE, line

router = APIRouter(prefix="/v1", tags=["motions"])

MESSAGES = (StreamHeaderMessage, StreamFrameMessage, StreamEndMessage, ErrorResponse)
_STREAM_RESPONSES = {
    200: {"description": "newline-delimited JSON (application/x-ndjson), one message a line: a `header`, a "
          "`frame` per output frame as soon as it exists (the grasp frame first), then `end` with the links "
          "to the stored motion, or `error` if the generation fails after the header. Headers X-Motion-Id "
          "and X-Motion-Seed name the motion.",
          "content": {MEDIA_TYPE: {"schema": {"oneOf": [{"$ref": f"#/components/schemas/{m.__name__}"}
                                                        for m in MESSAGES[:3]]}}}},
    **_POST_ERRORS,
}


def _options(request_or_ws, body: MotionCreate) -> RenderOptions:
    return RenderOptions(STREAM, include_positions=body.include_positions, prefix=url_prefix(request_or_ws))


async def _open(engine: Gateway, body: MotionCreate, options: RenderOptions, started: float,
                gone: asyncio.Event | None) -> tuple[MotionStream, bytes, dict]:
    """Admit and start the stream; its first chunk (or the request's error, raised)."""
    spec = await engine.resolve(body)
    engine.check_output(spec)
    stream = await engine.open_stream(spec, options, started=started, gone=gone)
    first = await stream.first(gone)
    return stream, first, {"X-Motion-Id": engine.motion_id(spec), "X-Motion-Seed": str(spec.seed)}


async def _lines(engine: Gateway, stream: MotionStream, first: bytes, started: float, sent_at: list[float]):
    """The response body: the first chunk, the frames as they come, the closing line. sent_at:
    when the first chunk's bytes were handed to the socket (EagerStreamingResponse's on_first)."""
    try:
        yield first
        first_ms = round(1000.0 * ((sent_at[0] if sent_at else time.perf_counter()) - started), 3)
        engine.metrics.stage("stream_first_frame", first_ms)
        async for item in stream.rest():
            if isinstance(item, StreamEnd):
                yield item.line(first_frame=first_ms, total=now_ms(started))
            else:
                yield line(item) if isinstance(item, dict) else item
    finally:
        stream.cancel()  # the client left before the end (a no-op after it)


@router.post("/motions/stream", response_class=StreamingResponse, responses=_STREAM_RESPONSES,
             summary="Synthesise a motion, streamed frame by frame (NDJSON)")
async def stream_motion(request: Request, body: MotionCreate = Body(...),
                        engine: Gateway = Depends(get_engine)) -> Response:
    """The body of POST /v1/motions; the motion comes as newline-delimited JSON while it is made:
    a header line, one line per output frame as soon as the keyframes on either side of it exist
    (the grasp frame first), and a closing line with the links to the stored motion. Refusals
    (503 + Retry-After) and invalid requests (422) are answered before anything is streamed. A
    client that disconnects stops the generation. `format` and `include_mesh` are ignored."""
    started = _started(request)
    async with client_watch(request) as gone:
        try:
            stream, first, headers = await _open(engine, body, _options(request, body), started, gone)
        except ClientGone:
            request.state.error_code = "client_disconnected"
            return Response(status_code=499)
    if gone.is_set():
        stream.cancel()
        return Response(status_code=499)
    sent_at: list[float] = []
    return EagerStreamingResponse(_lines(engine, stream, first, started, sent_at), media_type=MEDIA_TYPE,
                                  headers={**headers, "Cache-Control": "no-store", "X-Accel-Buffering": "no"},
                                  on_first=lambda: sent_at.append(time.perf_counter()))


@router.get("/motions/stream", include_in_schema=False)
async def stream_motion_get() -> Response:
    """Not a motion id: the stream is POST only (405, where GET /v1/motions/{id} would say 404)."""
    raise ApiError(405, "method_not_allowed", "POST /v1/motions/stream takes the body of POST /v1/motions",
                   headers={"Allow": "POST"})


@router.get("/motions/ws", include_in_schema=False)
async def stream_motion_ws_http() -> Response:
    """The WebSocket's URL asked over plain HTTP: 426, upgrade to a WebSocket."""
    raise ApiError(426, "upgrade_required", "/v1/motions/ws is a WebSocket: connect with Upgrade: websocket",
                   headers={"Upgrade": "websocket", "Connection": "Upgrade"})


# ---- WebSocket ------------------------------------------------------------------------------------
def _parse(text: str) -> MotionCreate:
    try:
        data = json.loads(text)
    except ValueError as e:
        raise ApiError(400, "malformed_json", f"the message is not JSON: {e}") from None
    try:
        return MotionCreate.model_validate(data)
    except ValidationError as e:
        raise request_validation_error(e, prefix=("body",)) from None


def _watch(receiving: asyncio.Future) -> asyncio.Event:
    """Set when the client disconnects (the pending receive ends with websocket.disconnect)."""
    gone = asyncio.Event()

    def done(task: asyncio.Future) -> None:
        if task.cancelled() or task.exception() is not None or task.result().get("type") == "websocket.disconnect":
            gone.set()

    receiving.add_done_callback(done)
    return gone


async def _send_chunk(ws: WebSocket, chunk: bytes) -> None:
    for text in chunk.decode("utf-8").splitlines():
        await ws.send_text(text)


async def _ws_request(ws: WebSocket, engine: Gateway, text: str, gone: asyncio.Event) -> bool:
    """One request on the socket: its messages, or its error message; False when the client left."""
    started = time.perf_counter()
    try:
        body = _parse(text)
        stream, first, _ = await _open(engine, body, _options(ws, body), started, gone)
    except ClientGone:
        return False
    except ApiError as e:
        await ws.send_text(json.dumps({**error_message(e), "accepted": e.accepted}))
        return True
    try:
        await _send_chunk(ws, first)
        first_ms = now_ms(started)
        async for item in stream.rest():
            if gone.is_set():
                return False
            if isinstance(item, StreamEnd):
                await _send_chunk(ws, item.line(first_frame=first_ms, total=now_ms(started)))
            else:
                await _send_chunk(ws, line(item) if isinstance(item, dict) else item)
        return True
    except (WebSocketDisconnect, RuntimeError, OSError):
        return False
    finally:
        stream.cancel()


@router.websocket("/motions/ws", name="stream_motion_ws")
async def stream_motion_ws(ws: WebSocket) -> None:
    """The stream's messages over a WebSocket: send a request (the POST /v1/motions body, as
    text), receive its messages (one a message), then send the next. A refusal or invalid request
    is an `error` message (with `status`: 503 carries accepted.retry_after_s) and the socket stays
    open; closing the socket stops the generation."""
    engine: Gateway = ws.app.state.engine
    await ws.accept()
    receiving = asyncio.ensure_future(ws.receive())
    while True:
        message = await receiving
        if message["type"] == "websocket.disconnect":
            return
        receiving = asyncio.ensure_future(ws.receive())  # a disconnect (or the next request) while streaming
        text = message.get("text") if message.get("text") is not None else (message.get("bytes") or b"").decode(
            "utf-8", "replace")
        if not await _ws_request(ws, engine, text, _watch(receiving)):
            receiving.cancel()
            return
