"""Streaming over a real server: uvicorn with the service's protocol, the real model on one
generation worker process, queue 1. POST /v1/motions/stream (NDJSON) and the WebSocket
/v1/motions/ws send the header, the frames as they are made and the closing line; the links in it
fetch what POST /v1/motions returns; the assembled frames equal that JSON byte for byte; a
request the queue cannot take gets 503 + Retry-After before anything is streamed; a client that
disconnects stops the generation (counted as cancelled, never stored)."""

from __future__ import annotations

import json
import socket
import threading
from functools import partial

import httpx
import orjson
import pytest

from service.api.app import create_app
from service.api.server import uvicorn_options
from service.config import get_settings
from service.export.stream_json import assemble
from benchmarks.http_api import free_port
from tests.helpers_http import metric, wait_until

WAIT_S = 60.0
until = partial(wait_until, wait_s=WAIT_S)
LONG = {"intent": "drink", "object": "mug", "keyframes": 60, "fps": 8}  # ~60 keyframes of work: a few 100 ms


@pytest.fixture(scope="module")
def url():
    import uvicorn

    settings = get_settings()
    if not (settings.model_dir / "manifest.json").is_file():
        pytest.xfail(f"no model bundle at {settings.model_dir}")
    settings = settings.replace(store_backend="memory", workers=1, worker_mode="process", queue_size=1)
    app = create_app(settings, load="sync")
    assert app.state.engine.ready, app.state.engine.error
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", access_log=False,
                                           **uvicorn_options(settings)))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    until(lambda: server.started, "uvicorn to start")
    yield f"http://127.0.0.1:{port}"
    server.should_exit = True
    thread.join(30)
    app.state.engine.stop()


def stream(url: str, body: dict) -> tuple[httpx.Response, list[dict]]:
    with httpx.stream("POST", f"{url}/v1/motions/stream", json=body, timeout=WAIT_S) as r:
        if r.status_code != 200:
            r.read()
            return r, []
        lines = [orjson.loads(x) for x in r.iter_lines() if x]
    return r, lines


def open_stream(url: str, body: dict) -> tuple[socket.socket, dict]:
    """A raw POST /v1/motions/stream; the socket once the first frame line is in, and the header."""
    payload = json.dumps(body).encode()
    s = socket.create_connection(("127.0.0.1", int(url.rsplit(":", 1)[1])), timeout=WAIT_S)
    s.sendall(b"POST /v1/motions/stream HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
              b"Content-Length: " + str(len(payload)).encode() + b"\r\n\r\n" + payload)
    data = b""
    while b'"type":"frame"' not in data:
        chunk = s.recv(65536)
        assert chunk, data[:300]
        data += chunk
    assert data.startswith(b"HTTP/1.1 200"), data[:300]
    head = data.split(b"\r\n\r\n", 1)[1]
    head = head.split(b"\r\n", 1)[1] if head[:1] != b"{" else head  # the first chunk's size line
    return s, orjson.loads(head.split(b"\n", 1)[0])


def test_the_stream_and_its_links_give_what_post_gives(url):
    body = {"intent": "pass", "object": "camera", "seed": 21, "num_samples": 2, "fps": 24}
    r, messages = stream(url, body)  # generated while streamed
    assert r.status_code == 200 and r.headers["content-type"] == "application/x-ndjson"
    kinds = [m["type"] for m in messages]
    assert kinds[0] == "header" and kinds[-1] == "end" and set(kinds[1:-1]) == {"frame"}
    head, end = messages[0], messages[-1]
    assert r.headers["X-Motion-Id"] == head["id"] == end["id"] and end["cached"] is False
    assert [m["frame"] for m in messages[1:-1]] == list(range(head["num_frames"]))
    assert end["timings_ms"]["first_frame"] <= end["timings_ms"]["total"]
    posted = httpx.post(f"{url}/v1/motions", json={**body, "format": "json"}, timeout=WAIT_S)
    assert posted.status_code == 200 and posted.headers["X-Cache"] == "hit"  # the stream stored it
    doc = posted.json()
    assert orjson.dumps(assemble(messages)["samples"]) == orjson.dumps(doc["samples"])
    fetched = httpx.get(url + end["links"]["json"], timeout=WAIT_S).json()
    assert fetched["samples"] == doc["samples"] and fetched["id"] == head["id"]
    assert httpx.get(url + end["links"]["glb"], timeout=WAIT_S).status_code == 200
    for key in ("seed", "fps", "num_frames", "skeleton", "request", "convention"):
        assert head[key] == doc[key], key


def test_the_websocket_sends_the_same_messages(url):
    from websockets.sync.client import connect

    body = {"intent": "drink", "object": "cup", "seed": 8, "keyframes": 10}
    ws_url = url.replace("http://", "ws://") + "/v1/motions/ws"
    with connect(ws_url, open_timeout=WAIT_S) as ws:
        ws.send(json.dumps(body))
        got = []
        while not got or got[-1]["type"] not in ("end", "error"):
            got.append(json.loads(ws.recv(timeout=WAIT_S)))
        ws.send(json.dumps({"intent": "drink", "object": "mug", "keyframes": 99}))  # the socket takes more
        error = json.loads(ws.recv(timeout=WAIT_S))
    assert got[-1]["type"] == "end" and got[-1]["cached"] is False
    assert error["type"] == "error" and error["status"] == 422 and error["error"] == "invalid_request"
    _, again = stream(url, body)  # now a store hit: the same messages, from the store
    assert again[-1]["cached"] is True
    strip = lambda ms: [{k: v for k, v in m.items() if k not in ("timings_ms", "cached")} for m in ms]  # noqa: E731
    assert strip(got) == strip(again)


def test_a_request_it_cannot_serve_is_refused_before_streaming(url):
    r, _ = stream(url, {"intent": "drink", "object": "mug", "object_position": [2.0, 0.9, 0.3]})
    assert r.status_code == 422 and r.json()["details"][0]["type"] == "position_reach"


def test_a_disconnect_stops_the_generation_and_nothing_is_stored(url):
    cancelled = metric(url, 'imos_generations_total{outcome="cancelled"}')
    s, head = open_stream(url, {**LONG, "seed": 31})
    assert head["type"] == "header" and head["num_frames"] == 60
    s.close()  # after the grasp frame: 59 keyframes left
    until(lambda: metric(url, 'imos_generations_total{outcome="cancelled"}') == cancelled + 1, "the cancel")
    until(lambda: metric(url, "imos_workers_busy") == 0, "the worker to be free")
    assert httpx.get(f"{url}/v1/motions/{head['id']}", timeout=WAIT_S).status_code == 404  # never stored
    r, messages = stream(url, {**LONG, "seed": 33, "keyframes": 2})
    assert r.status_code == 200 and messages[-1]["type"] == "end"  # the worker serves the next request
    ws_cancelled = metric(url, 'imos_generations_total{outcome="cancelled"}')
    from websockets.sync.client import connect

    with connect(url.replace("http://", "ws://") + "/v1/motions/ws", open_timeout=WAIT_S) as ws:
        ws.send(json.dumps({**LONG, "seed": 32}))
        assert json.loads(ws.recv(timeout=WAIT_S))["type"] == "header"
    until(lambda: metric(url, 'imos_generations_total{outcome="cancelled"}') == ws_cancelled + 1, "the ws cancel")


def test_streams_share_the_admission_of_post(url):
    """With the one worker busy and the queue full, a stream and a POST both get 503 + Retry-After.
    The busy job is ~1 s of generation (4 samples x 60 keyframes, the work limit). The two probes
    go out together, and a try counts only if the worker was still busy and the queue still full
    after both answered: on a loaded machine the busy job can end between them (a POST served then
    is right). Up to three tries (fresh seeds); a counted try with either probe let through fails."""
    outcomes = []
    for attempt in range(3):
        seed = 41 + 10 * attempt
        running, _ = open_stream(url, {**LONG, "seed": seed, "num_samples": 4})
        try:
            queued = threading.Thread(target=stream, args=(url, {**LONG, "seed": seed + 1, "keyframes": 3}),
                                      daemon=True)
            queued.start()
            until(lambda: metric(url, "imos_queue_depth") == 1, "a second stream to queue")
            probes: dict[str, tuple] = {}

            def probe(path: str, body: dict) -> None:
                r = httpx.post(url + path, json=body, timeout=WAIT_S)
                probes[path] = (r.status_code, r.headers.get("Retry-After"),
                                r.json().get("error") if r.status_code == 503 else None)

            threads = [threading.Thread(target=probe, args=(path, body), daemon=True)
                       for path, body in (("/v1/motions/stream", {**LONG, "seed": seed + 2}),
                                          ("/v1/motions", {**LONG, "seed": seed + 3}))]
            for t in threads:
                t.start()
            for t in threads:
                t.join(WAIT_S)
            still_full = metric(url, "imos_queue_depth") == 1 and metric(url, "imos_workers_busy") == 1
        finally:
            running.close()
        queued.join(WAIT_S)
        assert not queued.is_alive()
        until(lambda: metric(url, "imos_workers_busy") == 0, "the worker to be free")
        assert len(probes) == 2, probes
        outcomes.append((still_full, probes))
        if still_full:  # the probes came while the worker was busy and the queue full
            for path, (code, retry, err) in probes.items():
                assert code == 503 and err == "overloaded" and int(retry) >= 1, (path, probes)
            return
    raise AssertionError(f"no try found the worker still busy after the probes (the busy job ended first, "
                         f"or a probe was let through and waited): {outcomes}")
