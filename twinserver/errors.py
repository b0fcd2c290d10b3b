"""Errors raised by twinserver, and the one table that turns them into HTTP responses.

The tree is shallow; builtins are mixed in so callers can catch what they know::

    TwinServerError
    ├── NotFoundError (LookupError)          unknown twin, version or variable        404
    ├── InvalidRequestError (ValueError)     a parameter that makes no sense           422
    │   └── MalformedRequestError            a parameter that cannot be parsed         400
    ├── LimitExceededError                   a window or frame count over a limit      413
    │   └── QueryTooLongError                a query string over the length limit      414
    ├── UnauthorizedError                    missing or wrong API key                  401
    ├── RateLimitedError                     over the request-rate limit               429
    ├── TooManyStreamsError                  over the concurrent-stream limit          429
    ├── OverloadedError                      over the open-connection/request limit    503
    └── PackageReadError (OSError)           a package on disk that cannot be read     500
        └── PackageIntegrityError            a package that does not match its manifest,
                                             or that changed on disk while served      500

Every error becomes an RFC 9457 problem body (``application/problem+json``) with ``type``,
``title``, ``status`` and ``detail``; ``detail`` names the parameter, the bad value and what
to do. FastAPI's own request validation errors and Starlette's routing errors go through the
same shape (`add_exception_handlers`), and so does any other exception: a 500 problem whose
detail says only that it was logged, with a reference to find it in the log (`internal_problem`;
no exception text, path or traceback reaches the client).
"""

from __future__ import annotations

import json
import logging
import secrets
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response

__all__ = [
    "ERROR_TABLE",
    "PROBLEM_MEDIA_TYPE",
    "InvalidRequestError",
    "LimitExceededError",
    "MalformedRequestError",
    "NotFoundError",
    "OverloadedError",
    "PackageIntegrityError",
    "PackageReadError",
    "Problem",
    "QueryTooLongError",
    "RateLimitedError",
    "TooManyStreamsError",
    "TwinServerError",
    "UnauthorizedError",
    "add_exception_handlers",
    "error_response",
    "internal_problem",
    "problem_for",
    "problem_response",
]

logger = logging.getLogger(__name__)

PROBLEM_MEDIA_TYPE = "application/problem+json"
_TYPE_BASE = "https://firetwin.dev/problems/"


class TwinServerError(Exception):
    """Root of every error twinserver raises on purpose."""


class NotFoundError(TwinServerError, LookupError):
    """An unknown twin, version or variable."""


class InvalidRequestError(TwinServerError, ValueError):
    """A parameter that parses but makes no sense (inverted bbox, time outside the twin)."""


class MalformedRequestError(InvalidRequestError):
    """A parameter that cannot be parsed (bad WKT, bad number, bad id pattern)."""


class LimitExceededError(TwinServerError):
    """A window, frame count or point count over a configured limit."""


class QueryTooLongError(LimitExceededError):
    """A query string over the configured length limit."""


class UnauthorizedError(TwinServerError):
    """A missing or wrong API key."""


class RateLimitedError(TwinServerError):
    """A client over the request-rate limit."""


class TooManyStreamsError(TwinServerError):
    """More concurrent WebSocket streams than the limit allows."""


class OverloadedError(TwinServerError):
    """More open connections or running requests than ``TWINSERVER_MAX_CONNECTIONS``."""


class PackageReadError(TwinServerError, OSError):
    """A twin package on disk that cannot be read (corrupt or missing file)."""


class PackageIntegrityError(PackageReadError):
    """A package whose files do not match its manifest, or that changed on disk."""


@dataclass(frozen=True)
class Problem:
    """An RFC 9457 problem description.

    Attributes:
        status: HTTP status code.
        title: Short, fixed summary of the problem type.
        detail: What went wrong in this request and what to do.
        type: URI naming the problem type.
    """

    status: int
    title: str
    detail: str
    type: str

    def body(self) -> dict[str, Any]:
        """The JSON body."""
        return {
            "type": self.type,
            "title": self.title,
            "status": self.status,
            "detail": self.detail,
        }


#: Domain error -> (HTTP status, title, problem-type slug). Most specific classes first.
ERROR_TABLE: Mapping[type[TwinServerError], tuple[int, str, str]] = {
    NotFoundError: (404, "Not found", "not-found"),
    PackageIntegrityError: (500, "Twin package failed its integrity check", "package-integrity"),
    MalformedRequestError: (400, "Malformed request", "malformed-request"),
    InvalidRequestError: (422, "Invalid request", "invalid-request"),
    QueryTooLongError: (414, "Query too long", "query-too-long"),
    LimitExceededError: (413, "Limit exceeded", "limit-exceeded"),
    UnauthorizedError: (401, "Unauthorized", "unauthorized"),
    RateLimitedError: (429, "Too many requests", "rate-limited"),
    TooManyStreamsError: (429, "Too many streams", "too-many-streams"),
    OverloadedError: (503, "Server busy", "overloaded"),
    PackageReadError: (500, "Twin package unreadable", "package-unreadable"),
}


def problem_for(exc: TwinServerError) -> Problem:
    """The problem description of a domain error (via `ERROR_TABLE`)."""
    for cls in type(exc).__mro__:
        if cls in ERROR_TABLE:
            status, title, slug = ERROR_TABLE[cls]
            return Problem(status, title, str(exc), _TYPE_BASE + slug)
    return Problem(500, "Internal server error", str(exc), _TYPE_BASE + "internal")


def internal_problem(request_line: str, exc: BaseException) -> Problem:
    """The 500 problem of an unexpected exception, logged with a traceback and a reference.

    Args:
        request_line: What was being answered (``GET /path`` or ``WS /path``), for the log.
        exc: The exception (logged, never shown).
    """
    reference = secrets.token_hex(6)
    logger.error("unexpected error [%s] answering %s", reference, request_line, exc_info=exc)
    return Problem(
        500,
        "Internal server error",
        f"the server hit an unexpected error; it was logged with reference {reference}",
        _TYPE_BASE + "internal",
    )


def problem_response(problem: Problem, headers: Mapping[str, str] | None = None) -> Response:
    """A ``application/problem+json`` response for a problem."""
    return Response(
        json.dumps(problem.body()),
        status_code=problem.status,
        media_type=PROBLEM_MEDIA_TYPE,
        headers=dict(headers or {}),
    )


def _validation_detail(exc: RequestValidationError) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err.get("loc", ()) if p not in ("query", "path"))
        parts.append(f"{loc or 'request'}: {err.get('msg', 'invalid')}")
    return "; ".join(parts) or "invalid request"


def error_response(request: Request, exc: TwinServerError) -> Response:
    """The problem response of a domain error (server errors are logged)."""
    problem = problem_for(exc)
    if problem.status >= 500:
        logger.error("%s %s: %s", request.method, request.url.path, exc)
    headers = {"Retry-After": "1"} if problem.status == 429 else None
    if problem.status == 401:
        headers = {"WWW-Authenticate": 'ApiKey header="X-API-Key"'}
    return problem_response(problem, headers)


def add_exception_handlers(app: FastAPI) -> None:
    """Register the one translation from errors to problem responses on an app."""

    async def domain(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, TwinServerError)
        return error_response(request, exc)

    async def validation(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, RequestValidationError)
        return problem_response(
            Problem(422, "Invalid request", _validation_detail(exc), _TYPE_BASE + "invalid-request")
        )

    async def http(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, StarletteHTTPException)
        detail = exc.detail if isinstance(exc.detail, str) else json.dumps(exc.detail)
        if exc.status_code == 404:
            detail = f"no route for {request.url.path!r}; see /docs for the API"
        title = {404: "Not found", 405: "Method not allowed"}.get(exc.status_code, "HTTP error")
        return problem_response(
            Problem(exc.status_code, title, detail, _TYPE_BASE + "http"),
            headers=getattr(exc, "headers", None),
        )

    async def internal(request: Request, exc: Exception) -> Response:
        return problem_response(internal_problem(f"{request.method} {request.url.path}", exc))

    app.add_exception_handler(TwinServerError, domain)
    app.add_exception_handler(RequestValidationError, validation)
    app.add_exception_handler(StarletteHTTPException, http)
    # Any other exception: Starlette's outermost middleware answers with this handler.
    app.add_exception_handler(Exception, internal)
