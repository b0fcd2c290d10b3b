"""Issue 19, items 1-7, 13, 14: the defects a hostile but fair client found, each reproduced.

Against the live servers of conftest (the main one, and the strict one with a low rate limit
and a 1 s header timeout); item 3 (the catch-all) also in process, with a route that fails;
the connection limit against a server of its own.
"""

from __future__ import annotations

import asyncio
import json
import socket
import time
from collections import Counter
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient
from server_support import TWIN_ID, LiveServer, assert_problem
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import InvalidStatus

from tests.helpers.live_server import serving
from twinserver import Settings, create_app

BASE = f"/twins/{TWIN_ID}/1.0.0"
POINT = f"/collections/{TWIN_ID}/position"


def _ws_refusal(url: str) -> tuple[int, dict[str, Any]]:
    async def go() -> tuple[int, dict[str, Any]]:
        try:
            async with connect(url):
                pass
        except InvalidStatus as exc:
            response = exc.response
            assert response.headers["content-type"].startswith("application/problem+json")
            return response.status_code, json.loads(response.body or b"{}")
        raise AssertionError(f"{url} was accepted")

    return asyncio.run(go())


# -- item 1: Unicode digits --------------------------------------------------------------


@pytest.mark.parametrize(
    "path",
    [
        f"{BASE}/state?t=0&stride=%C2%B2&vars=smoke&format=npy",  # superscript two
        f"{BASE}/static?stride=%C2%B2&vars=elevation&format=npy",
        f"{BASE}/state?t=0&stride=%D9%A3&vars=smoke&format=npy",  # Arabic-Indic three
    ],
)
def test_unicode_digit_integer_is_a_400(client: httpx.Client, path: str) -> None:
    assert_problem(client.get(path), 400, "stride", "digits 0-9")


@pytest.mark.parametrize(
    ("path", "name"),
    [
        (f"{BASE}/state?t=%D9%A1%D9%A2%D9%A3&vars=smoke&format=npy", "t"),  # t=١٢٣
        (f"{BASE}/timeseries?x=%EF%BC%97%EF%BC%90&y=4295500", "x"),  # full-width 70
        (f"{POINT}?coords=POINT(-120.6%20%EF%BC%93%EF%BC%98.78)", "coords"),  # ３８.78
    ],
)
def test_unicode_digits_are_not_numbers(client: httpx.Client, path: str, name: str) -> None:
    assert_problem(client.get(path), 400, name)


def test_unicode_digit_stride_on_a_stream_is_a_400(server: LiveServer) -> None:
    status, body = _ws_refusal(f"{server.ws_url}{BASE}/stream?stride=%C2%B2")
    assert status == 400
    assert "stride" in body["detail"]


# -- item 2: a tiny step -----------------------------------------------------------------


def test_tiny_step_is_a_413(client: httpx.Client) -> None:
    url = f"{BASE}/timeseries?x=708300&y=4295500&step=1e-320"
    assert_problem(client.get(url), 413, "more than", "instants")


def test_tiny_step_on_a_stream_is_a_413(server: LiveServer) -> None:
    status, body = _ws_refusal(f"{server.ws_url}{BASE}/stream?step=1e-320")
    assert status == 413, body


def test_tiny_speed_on_a_stream_is_refused(server: LiveServer) -> None:
    status, body = _ws_refusal(f"{server.ws_url}{BASE}/stream?speed=1e-300")
    assert status == 422
    assert "speed" in body["detail"]


# -- item 3: the catch-all ---------------------------------------------------------------


def test_unexpected_errors_are_problem_500s_without_internals(twins_dir: Path) -> None:
    app = create_app(Settings(twins_dir=twins_dir))

    async def boom() -> None:
        raise RuntimeError(f"secret internals at {twins_dir}")

    app.add_api_route("/boom", boom)
    with TestClient(app, raise_server_exceptions=False) as http:
        response = http.get("/boom")
    body = assert_problem(response, 500, "unexpected error", "reference")
    assert body["title"] == "Internal server error"
    assert "secret" not in response.text
    assert str(twins_dir) not in response.text


def test_unexpected_stream_errors_end_with_an_error_and_1011(
    twins_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import twinserver.stream

    def broken(*args: Any, **kwargs: Any) -> Any:
        raise ZeroDivisionError("internals")

    monkeypatch.setattr(twinserver.stream, "state_at", broken)
    app = create_app(Settings(twins_dir=twins_dir))
    with (
        TestClient(app) as http,
        http.websocket_connect(f"{BASE}/stream?mode=lockstep&vars=smoke") as ws,
    ):
        assert ws.receive_json()["type"] == "hello"
        ws.send_text("next")
        error = ws.receive_json()
        assert error["type"] == "error"
        assert error["status"] == 500
        assert "internals" not in json.dumps(error)
        closed = ws.receive()
    assert closed["type"] == "websocket.close"
    assert closed["code"] == 1011


# -- item 4: an encoded slash ------------------------------------------------------------


@pytest.mark.parametrize(
    "path",
    [f"/twins/{TWIN_ID}%2f1.0.0", f"/twins/{TWIN_ID}%2F1.0.0/metadata", f"{BASE}%2Fstate?t=0"],
)
def test_encoded_slash_is_refused(client: httpx.Client, path: str) -> None:
    assert_problem(client.get(path), 400, "encoded slash")


# -- items 5-7: lock-step messages and JSON streams --------------------------------------


async def _lockstep(server: LiveServer, messages: list[str | bytes]) -> list[dict[str, Any]]:
    """Send each message, then a good request; return each answer (the stream goes on)."""
    url = f"{server.ws_url}{BASE}/stream?mode=lockstep&vars=smoke&format=json&stride=5"
    answers = []
    async with connect(url, max_size=None) as ws:
        assert json.loads(await ws.recv())["type"] == "hello"
        for message in messages:
            await ws.send(message)
            answers.append(json.loads(await ws.recv()))
            await ws.send(json.dumps({"t": 900}))
            frame = json.loads(await ws.recv())
            assert frame["type"] == "frame", frame
        await ws.send("close")
        await _closed_cleanly(ws)
    return answers


async def _closed_cleanly(ws: ClientConnection) -> None:
    await ws.wait_closed()
    assert ws.close_code == 1000, (ws.close_code, ws.close_reason)


def test_binary_and_nested_messages_get_errors(server: LiveServer) -> None:
    answers = asyncio.run(
        _lockstep(server, [b"\x00\x01binary", "[" * 5000, "[" * 50_000, '{"t": "١٢٣"}'])
    )
    assert [a["type"] for a in answers] == ["error"] * 4
    assert [a["status"] for a in answers] == [400, 400, 413, 400]
    assert "binary" in answers[0]["detail"]
    assert "nests" in answers[1]["detail"]
    assert "limit" in answers[2]["detail"]


def test_json_streams_keep_the_json_cell_limit(server: LiveServer) -> None:
    # The main server's JSON limit is 8000 values: 6 variables x 40 x 50 is over it.
    status, body = _ws_refusal(f"{server.ws_url}{BASE}/stream?stride=1&format=json")
    assert status == 413
    assert "JSON limit" in body["detail"]

    async def moved_window() -> dict[str, Any]:
        bbox = "707700,4295000,708600,4296000"
        url = f"{server.ws_url}{BASE}/stream?mode=lockstep&format=json&stride=1&bbox={bbox}"
        async with connect(url) as ws:
            assert json.loads(await ws.recv())["type"] == "hello"
            await ws.send(json.dumps({"t": 0, "bbox": [0, 0, 1e9, 1e9]}))
            return dict(json.loads(await ws.recv()))

    error = asyncio.run(moved_window())
    assert error["type"] == "error"
    assert error["status"] == 413


# -- item 13: X-Forwarded-For ------------------------------------------------------------


def test_forwarded_for_does_not_escape_the_rate_limit(strict_server: LiveServer) -> None:
    # 20 requests/s, burst 40 per address; every request claims another client address.
    with httpx.Client(base_url=strict_server.url, headers={"X-API-Key": "s3cret"}) as http:
        time.sleep(2.0)  # a full bucket
        codes = Counter(
            http.get(
                "/twins", headers={"X-Forwarded-For": f"10.0.{i // 250}.{i % 250}"}
            ).status_code
            for i in range(120)
        )
        time.sleep(2.0)  # and leave it full
    assert codes[429] >= 40, codes


# -- item 14: slow headers ---------------------------------------------------------------


def test_slow_headers_are_cut_off(strict_server: LiveServer) -> None:
    # The strict server's header timeout is 1 s.
    host, port = strict_server.url.removeprefix("http://").split(":")
    sockets = []
    for _ in range(50):
        sock = socket.create_connection((host, int(port)), timeout=5.0)
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: ")
        sockets.append(sock)
    silent = socket.create_connection((host, int(port)), timeout=5.0)
    began = time.monotonic()
    answers = []
    for sock in [*sockets, silent]:
        data = b""
        while chunk := sock.recv(4096):  # until the server closes (a timeout fails the test)
            data += chunk
        answers.append(data)
        sock.close()
    assert time.monotonic() - began < 4.0
    assert all(a.startswith(b"HTTP/1.1 408") for a in answers[:-1]), answers[0][:200]
    assert b"application/problem+json" in answers[0]
    assert answers[-1] == b""  # connected, sent nothing: closed without an answer
    with httpx.Client(base_url=strict_server.url) as http:
        assert http.get("/healthz").status_code == 200  # nothing else suffered


def test_the_header_timeout_spares_slow_clients_between_requests(
    strict_server: LiveServer,
) -> None:
    """The 1 s header timeout runs from a request's first byte: an idle keep-alive connection
    (up to the 5 s keep-alive timeout) and an open WebSocket are not cut."""
    headers = {"X-API-Key": "s3cret"}
    with httpx.Client(base_url=strict_server.url, headers=headers) as http:
        assert http.get("/twins").status_code == 200
        time.sleep(1.6)
        assert http.get("/twins").status_code == 200

    async def slow_stream() -> int:
        url = f"{strict_server.ws_url}{BASE}/stream?mode=lockstep&vars=smoke&stride=5"
        async with connect(url, additional_headers=headers) as ws:
            assert json.loads(await ws.recv())["type"] == "hello"
            await asyncio.sleep(1.6)
            await ws.send("next")
            frame = json.loads(await ws.recv())
            await ws.recv()  # the smoke array
            await ws.send("close")
            await ws.wait_closed()
            assert frame["type"] == "frame"
            return int(ws.close_code or 0)

    assert asyncio.run(slow_stream()) == 1000


# -- past TWINSERVER_MAX_CONNECTIONS -------------------------------------------------------


def test_past_the_connection_limit_is_a_503_problem(twins_dir: Path, tmp_path: Path) -> None:
    """uvicorn's own answer past ``limit_concurrency`` is a plain-text 503; twinserver's is a
    problem saying which limit, with ``Retry-After``, and the server answers again once
    connections close."""
    env = {"TWINSERVER_MAX_CONNECTIONS": "3", "TWINSERVER_HEADER_TIMEOUT_S": "30"}
    with serving(twins_dir, env, tmp_path / "server.log") as live:
        host, port = live.url.removeprefix("http://").split(":")
        idle = [socket.create_connection((host, int(port)), timeout=5.0) for _ in range(2)]
        try:
            with httpx.Client(base_url=live.url, timeout=10.0) as http:
                busy = http.get("/healthz")
        finally:
            for sock in idle:
                sock.close()
        body = assert_problem(busy, 503, "limit of 3 open connections", "MAX_CONNECTIONS")
        assert body["type"].endswith("/overloaded")
        assert busy.headers["retry-after"] == "1"
        assert busy.headers["connection"] == "close"
        statuses = []
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:  # the server sees the idle sockets close
            statuses.append(httpx.get(f"{live.url}/healthz", timeout=5.0).status_code)
            if statuses[-1] == 200:
                break
            time.sleep(0.05)
        assert statuses[-1] == 200, statuses
