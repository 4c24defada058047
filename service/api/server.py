"""The app under uvicorn, with the service's connection bounds (`imos serve` and the benchmarks).

    serve(host="127.0.0.1", port=8000)

  * a connection must complete its request headers within IMOS_HEADER_TIMEOUT_S of connecting, or
    of the first byte of its next request (else 408 and closed): uvicorn alone waits forever for
    a half-sent request;
  * an idle keep-alive connection is closed after IMOS_KEEP_ALIVE_S (uvicorn timeout_keep_alive);
  * a request body must keep coming (IMOS_BODY_TIMEOUT_S per chunk: service.api.app);
  * at most IMOS_MAX_CONNECTIONS connections at once (uvicorn limit_concurrency; beyond it uvicorn
    answers 503 itself);
  * headers: httptools (llhttp) refuses a header section over 80 KiB (400 and closed).
"""

from __future__ import annotations

import json
from functools import lru_cache

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from service.config import Settings, get_settings

_TIMEOUT_BODY = json.dumps({"error": "request_timeout", "message": "the request headers did not arrive in time",
                            "details": []}).encode()
_TIMEOUT_RESPONSE = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: application/json\r\n"
                     b"content-length: " + str(len(_TIMEOUT_BODY)).encode() + b"\r\nconnection: close\r\n\r\n"
                     + _TIMEOUT_BODY)


@lru_cache(maxsize=1)
def _header_timeout_s() -> float:
    return get_settings().header_timeout_s


class GuardedHttpToolsProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol with a deadline for the request headers (`header_timeout_s`,
    else IMOS_HEADER_TIMEOUT_S; a subclass may set it, as the tests do)."""

    header_timeout_s: float | None = None

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._header_timer = None

    def connection_made(self, transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm_header_timer()

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._arm_header_timer()

    def on_headers_complete(self) -> None:
        self._disarm_header_timer()
        super().on_headers_complete()

    def connection_lost(self, exc) -> None:
        self._disarm_header_timer()
        super().connection_lost(exc)

    def _arm_header_timer(self) -> None:
        if self._header_timer is None:
            timeout = self.header_timeout_s or _header_timeout_s()
            self._header_timer = self.loop.call_later(timeout, self._header_timeout)

    def _disarm_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _header_timeout(self) -> None:
        self._header_timer = None
        if self.transport.is_closing():
            return
        if self.cycle is None or self.cycle.response_complete:
            self.transport.write(_TIMEOUT_RESPONSE)
        self.transport.close()


def uvicorn_options(settings: Settings) -> dict:
    """The uvicorn.Config keyword arguments for the service's bounds."""
    return {"http": GuardedHttpToolsProtocol, "timeout_keep_alive": settings.keep_alive_s,
            "limit_concurrency": settings.max_connections, "timeout_graceful_shutdown": 15}


def serve(host: str = "127.0.0.1", port: int = 8000, *, workers: int = 1, log_level: str = "info",
          access_log: bool = True, settings: Settings | None = None) -> None:
    import uvicorn

    uvicorn.run("service.api.app:create_app", factory=True, host=host, port=port, workers=workers,
                log_level=log_level, access_log=access_log, **uvicorn_options(settings or get_settings()))
