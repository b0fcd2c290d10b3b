"""Pure parts of twinserver, without a server: public API, replay, WKT, ids, caching, limits."""

from __future__ import annotations

import numpy as np
import pytest

from twinserver.caching import etag_for, etag_matches
from twinserver.catalog import semver_key, validate_twin_id, validate_version
from twinserver.errors import (
    ERROR_TABLE,
    InvalidRequestError,
    LimitExceededError,
    MalformedRequestError,
    problem_for,
)
from twinserver.guard import RateLimiter
from twinserver.query import parse_bbox, parse_float
from twinserver.replay import ReplaySource, bracket, state_at
from twinserver.wkt import parse_wkt


def test_bracket() -> None:
    frames = np.array([0.0, 600.0, 1800.0])
    assert bracket(frames, 0.0) == (0, 0, 0.0)
    assert bracket(frames, 600.0) == (1, 1, 0.0)
    assert bracket(frames, 300.0) == (0, 1, 0.5)
    i0, i1, w = bracket(frames, 1500.0)
    assert (i0, i1) == (1, 2)
    assert w == pytest.approx(0.75)
    assert bracket(frames, 1800.0) == (2, 2, 0.0)


def test_state_at_interpolates_and_derives() -> None:
    ta = np.array([[0.0, 100.0, np.nan]])
    tr = np.array([[50.0, 50.0, 50.0]])
    frames = {"smoke": np.stack([np.zeros((1, 3)), np.full((1, 3), 4.0)]).astype(np.float32)}
    source = ReplaySource(ta, tr, np.full((1, 3), 1000.0), np.array([0.0, 200.0]), frames)
    out = state_at(source, 120.0, ["fire_state", "smoke", "heat_flux"], (slice(None), slice(None)))
    assert out["fire_state"].tolist() == [[2, 1, 0]]
    np.testing.assert_allclose(out["smoke"], [[2.4, 2.4, 2.4]], rtol=1e-6)
    assert out["heat_flux"][0, 2] == 0.0
    assert out["heat_flux"][0, 1] > out["heat_flux"][0, 0] > 0.0


def test_wkt_reader() -> None:
    assert parse_wkt("POINT(1 2)").xy.tolist() == [[1.0, 2.0]]
    path = parse_wkt("LINESTRINGM(1 2 10, 3 4 20)")
    assert path.m is not None
    assert path.m.tolist() == [10.0, 20.0]
    assert parse_wkt("LINESTRING M (1 2 10, 3 4 20)").xy.tolist() == [[1.0, 2.0], [3.0, 4.0]]
    assert parse_wkt("LINESTRING ZM (1 2 5 10, 3 4 5 20)").m.tolist() == [10.0, 20.0]  # type: ignore[union-attr]
    poly = parse_wkt("POLYGON((0 0, 1 0, 1 1, 0 0), (0.1 0.1, 0.2 0.1, 0.2 0.2, 0.1 0.1))")
    assert len(poly.holes) == 1
    for bad in ("POINT(1)", "POINT(1 2", "POLYGON((0 0, 1 1))", "LINE(1 2)", "POINT(1 2),(3 4)"):
        with pytest.raises(MalformedRequestError):
            parse_wkt(bad)
    with pytest.raises(LimitExceededError):
        parse_wkt("LINESTRING(" + ",".join("1 2" for _ in range(11)) + ")", max_points=10)


@pytest.mark.parametrize("good", ["king_fire", "A-1", "x" * 128])
def test_good_ids(good: str) -> None:
    assert validate_twin_id(good) == good


@pytest.mark.parametrize(
    "bad", ["", "..", ".", "a/b", "a\\b", "a\x00", "%2e%2e", "-a", "_a", "x" * 129, "é", "a b"]
)
def test_bad_ids(bad: str) -> None:
    with pytest.raises(MalformedRequestError):
        validate_twin_id(bad)


def test_versions() -> None:
    for good in ("1.0.0", "10.20.30", "1.0.0-rc.1", "latest"):
        assert validate_version(good) == good
    for bad in ("1.0", "01.0.0", "1.0.0/..", "v1.0.0", "1.0.0\x00", "١.0.0"):
        with pytest.raises(MalformedRequestError):
            validate_version(bad)
    ordered = sorted(["1.10.0", "1.2.0", "1.2.0-rc.1", "0.9.9", "2.0.0"], key=semver_key)
    assert ordered == ["0.9.9", "1.2.0-rc.1", "1.2.0", "1.10.0", "2.0.0"]


def test_etags() -> None:
    a = etag_for("h1", "state", [("t", "1"), ("vars", "x")])
    assert a == etag_for("h1", "state", [("vars", "x"), ("t", "1")])
    assert a != etag_for("h2", "state", [("t", "1"), ("vars", "x")])
    assert a != etag_for("h1", "static", [("t", "1"), ("vars", "x")])
    assert etag_for("h", "r", [("a=b", "c")]) != etag_for("h", "r", [("a", "b=c")])
    assert etag_matches(a, a)
    assert etag_matches(f'"x", W/{a}', a)
    assert etag_matches("*", a)
    assert not etag_matches('"other"', a)
    assert not etag_matches(None, a)


def test_numbers_and_bboxes() -> None:
    assert parse_float("x", " 1.5e3 ") == 1500.0
    for bad in ("nan", "inf", "-Infinity", "1_000", "0x10", "", "1,2"):
        with pytest.raises(MalformedRequestError):
            parse_float("x", bad)
    assert parse_bbox("0,1,2,3") == (0.0, 1.0, 2.0, 3.0)
    with pytest.raises(InvalidRequestError):
        parse_bbox("2,1,0,3")


def test_error_table_statuses() -> None:
    assert {cls.__name__: status for cls, (status, _, _) in ERROR_TABLE.items()} == {
        "NotFoundError": 404,
        "MalformedRequestError": 400,
        "InvalidRequestError": 422,
        "QueryTooLongError": 414,
        "LimitExceededError": 413,
        "UnauthorizedError": 401,
        "RateLimitedError": 429,
        "TooManyStreamsError": 429,
        "OverloadedError": 503,
        "PackageReadError": 500,
        "PackageIntegrityError": 500,
    }
    problem = problem_for(MalformedRequestError("bbox='x' is not a number"))
    assert problem.body() == {
        "type": "https://firetwin.dev/problems/malformed-request",
        "title": "Malformed request",
        "status": 400,
        "detail": "bbox='x' is not a number",
    }


def test_rate_limiter() -> None:
    limiter = RateLimiter(rate=10.0, burst=5)
    assert [limiter.allow("a", now=0.0) for _ in range(6)] == [True] * 5 + [False]
    assert limiter.allow("b", now=0.0)
    assert not limiter.allow("a", now=0.05)
    assert limiter.allow("a", now=0.2)
    assert RateLimiter(rate=0.0, burst=1).allow("a")
