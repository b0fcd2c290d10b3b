"""uvicorn's HTTP protocol with a header timeout, and problem bodies for malformed requests.

uvicorn closes idle keep-alive connections, but a connection that sends its headers slowly
(one byte every few seconds: slowloris), or connects and sends nothing, stays open for as
long as the client likes. `HeaderTimeoutProtocol` arms a timer when a connection opens and
whenever a new request's first bytes arrive, and disarms it when the headers are complete
(or the connection is upgraded to a WebSocket); when it fires, a connection that sent part
of a request gets ``408 Request Timeout`` (a problem body) and is closed, one that sent
nothing is closed. ``twinserver serve`` uses it (``http=`` of ``uvicorn.run``); with
``uvicorn`` itself pass ``--http twinserver.protocol:HeaderTimeoutProtocol``. The timeout is
``TWINSERVER_HEADER_TIMEOUT_S`` (`twinserver.settings.Settings.header_timeout_s`).

A request uvicorn cannot parse (bad request line, bad header, a header over the size
limit) gets the same ``400`` as before, but with a problem body instead of plain text. So does
a request past ``limit_concurrency`` (``TWINSERVER_MAX_CONNECTIONS``): uvicorn would answer it
with its own plain-text ``503``; the protocol takes that check over, with uvicorn's condition
(open connections, or requests running, at the limit), and answers a ``503`` problem
(``overloaded``, ``Retry-After: 1``, then the connection closes).

It subclasses whichever protocol uvicorn's ``auto`` picks (httptools when installed, else
h11); both keep the current request in ``self.cycle`` and answer parse errors with
``send_400_response``.
"""

from __future__ import annotations

import asyncio
import json
import logging
from functools import lru_cache
from typing import Any

from starlette.types import Receive, Scope, Send
from uvicorn.protocols.http.auto import AutoHTTPProtocol

from twinserver.errors import PROBLEM_MEDIA_TYPE, OverloadedError, problem_for, problem_response
from twinserver.settings import Settings

__all__ = ["HeaderTimeoutProtocol", "header_timeout_s"]

_BASE: Any = AutoHTTPProtocol
logger = logging.getLogger("uvicorn.error")


@lru_cache(maxsize=1)
def header_timeout_s() -> float:
    """The header timeout, s, from the ``TWINSERVER_*`` environment (read once)."""
    return Settings().header_timeout_s


def _raw_problem(status: int, reason: str, slug: str, title: str, detail: str) -> bytes:
    """A whole HTTP/1.1 response (then the connection closes) with a problem body."""
    body = json.dumps(
        {
            "type": f"https://firetwin.dev/problems/{slug}",
            "title": title,
            "status": status,
            "detail": detail,
        }
    ).encode()
    head = (
        f"HTTP/1.1 {status} {reason}\r\n"
        f"content-type: {PROBLEM_MEDIA_TYPE}\r\n"
        f"content-length: {len(body)}\r\n"
        "connection: close\r\n\r\n"
    )
    return head.encode("latin-1") + body


def _timeout_response(timeout_s: float) -> bytes:
    detail = f"the request's headers did not arrive within {timeout_s:g} s"
    return _raw_problem(408, "Request Timeout", "request-timeout", "Request timeout", detail)


class HeaderTimeoutProtocol(_BASE):  # type: ignore[misc]
    """uvicorn's HTTP protocol, closing connections that do not send headers in time."""

    limit_concurrency: int | None  # uvicorn's, set by its __init__
    app: Any  # the ASGI app uvicorn runs for each request

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._header_timer: asyncio.TimerHandle | None = None
        self._header_bytes = 0
        self._timeout_s = header_timeout_s()
        # uvicorn swaps in its plain-text 503 app when limit_concurrency is reached; leave it
        # no limit and check the same condition in front of the app instead.
        if self.limit_concurrency is not None:
            self._max_open: int = self.limit_concurrency
            self.limit_concurrency = None
            self._app = self.app
            self.app = self._limited_app

    async def _limited_app(self, scope: Scope, receive: Receive, send: Send) -> None:
        limit = self._max_open
        # uvicorn checks before it adds the request's task; here the task is in self.tasks.
        if len(self.connections) >= limit or len(self.tasks) > limit:
            logger.warning("Exceeded concurrency limit.")
            problem = problem_for(
                OverloadedError(
                    f"this server is at its limit of {limit} open connections or running "
                    "requests (TWINSERVER_MAX_CONNECTIONS); retry after a second"
                )
            )
            headers = {"Retry-After": "1", "Connection": "close"}
            await problem_response(problem, headers)(scope, receive, send)
            return
        await self._app(scope, receive, send)

    def _arm(self) -> None:
        if self._header_timer is None:
            self._header_bytes = 0
            self._header_timer = self.loop.call_later(self._timeout_s, self._header_timeout)

    def _disarm(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _waiting_for_headers(self) -> bool:
        cycle = self.cycle
        return cycle is None or bool(cycle.response_complete)

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        """Start the clock: the first request's headers are due."""
        super().connection_made(transport)
        self._arm()

    def data_received(self, data: bytes) -> None:
        """Feed the parser; the clock runs from a request's first byte to its last header."""
        waiting = self._waiting_for_headers()
        if waiting:
            self._arm()
            self._header_bytes += len(data)
        before = self.cycle
        super().data_received(data)
        upgraded = self.transport.get_protocol() is not self
        if upgraded or (waiting and self.cycle is not before) or not self._waiting_for_headers():
            self._disarm()

    def connection_lost(self, exc: Exception | None) -> None:
        """Stop the clock."""
        self._disarm()
        super().connection_lost(exc)

    def send_400_response(self, msg: str) -> None:
        """Answer a request uvicorn cannot parse with a problem body, then close."""
        self._disarm()
        detail = f"the request is not valid HTTP/1.1 ({msg.rstrip('.')})"
        self.transport.write(_raw_problem(400, "Bad Request", "http", "Bad request", detail))
        self.transport.close()

    def _header_timeout(self) -> None:
        self._header_timer = None
        transport = self.transport
        if transport.is_closing() or not self._waiting_for_headers():
            return
        if self._header_bytes:
            transport.write(_timeout_response(self._timeout_s))
        transport.close()
