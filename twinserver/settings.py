"""Server settings, from ``TWINSERVER_*`` environment variables (and the CLI's flags).

Nested limits use a double underscore: ``TWINSERVER_LIMITS__MAX_WINDOW_CELLS=1000000``.
Lists are JSON: ``TWINSERVER_CORS_ORIGINS='["https://example.org"]'``.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, Field, SecretStr
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["Limits", "Settings"]


class Limits(BaseModel):
    """Request limits; every one is answered with a 4xx problem body when exceeded.

    Attributes:
        max_window_cells: Most cells (after stride) per variable in one binary (npy, nc)
            window; over it is 413.
        max_json_cells: Most cells per variable in one JSON or CoverageJSON response; over it
            is 413 (ask for ``format=npy`` or a larger ``stride``).
        max_frames: Most instants in one time series or EDR query, and in one push stream;
            over it is 413.
        max_stream_frames: Most frames one lock-step stream answers before it is closed.
        max_query_length: Longest query string, characters; over it is 414.
        max_wkt_points: Most vertices in an EDR ``coords`` geometry; over it is 413.
        max_concurrent_streams: Most WebSocket streams open at once; the next is refused
            (close code 4429).
        rate_limit_per_s: Sustained requests per second per client address (0 disables).
        rate_limit_burst: Requests a client may send at once above the sustained rate.
        max_loaded_versions: Twin versions open at once (least recently used closed).
        max_message_bytes: Longest lock-step WebSocket message, bytes; a longer one gets an
            error message (the stream goes on). Past 1 MiB uvicorn closes with 1009.
    """

    max_window_cells: int = Field(1_048_576, ge=1)
    max_json_cells: int = Field(65_536, ge=1)
    max_frames: int = Field(10_000, ge=1)
    max_stream_frames: int = Field(1_000_000, ge=1)
    max_query_length: int = Field(8_192, ge=64)
    max_wkt_points: int = Field(10_000, ge=1)
    max_concurrent_streams: int = Field(32, ge=1)
    rate_limit_per_s: float = Field(2_000.0, ge=0.0)
    rate_limit_burst: int = Field(4_000, ge=1)
    max_loaded_versions: int = Field(8, ge=1)
    max_message_bytes: int = Field(16_384, ge=64, le=1 << 20)


class Settings(BaseSettings):
    """twinserver settings.

    Attributes:
        twins_dir: Folder of twin packages, ``<id>/<version>/manifest.json`` + ``twin.nc``.
        host: Address to bind.
        port: Port to bind.
        workers: uvicorn worker processes (each loads the twins it serves).
        limits: Request limits.
        cors_origins: Origins allowed by CORS (none by default).
        api_key: When set, every route but ``/healthz`` and ``/readyz`` needs it in the
            ``X-API-Key`` header (or ``Authorization: Bearer``).
        catalog_refresh_s: Seconds after which a lookup rescans the twins folder for new
            versions; an unknown id or version rescans at once (at most once a second).
        latest_max_age_s: ``Cache-Control`` max-age for responses through ``latest``.
        chunk_cache_mb: Bound on the decoded ``twin.nc`` chunks kept in memory, MiB, for
            every version together (least recently used dropped).
        trusted_proxies: Addresses whose ``X-Forwarded-For``/``X-Forwarded-Proto`` are
            believed (uvicorn's ``forwarded_allow_ips``); none by default, so the rate limit
            keys on the socket's peer address and a client cannot choose its own.
        header_timeout_s: Seconds a connection may take to send a request's headers (from
            its first byte, or from connecting); then it is closed (slow clients, slowloris).
        keep_alive_s: Seconds an idle keep-alive connection stays open.
        max_connections: Open connections or running requests at which the next request gets a
            503 problem (`twinserver.protocol`; uvicorn's own 503 would be plain text).
    """

    model_config = SettingsConfigDict(
        env_prefix="TWINSERVER_", env_nested_delimiter="__", extra="ignore"
    )

    twins_dir: Path = Path("twins")
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    workers: int = Field(1, ge=1)
    limits: Limits = Field(default_factory=Limits)
    cors_origins: list[str] = Field(default_factory=list)
    api_key: SecretStr | None = None
    catalog_refresh_s: float = Field(5.0, ge=0.0)
    latest_max_age_s: int = Field(5, ge=0)
    chunk_cache_mb: float = Field(256.0, gt=0.0)
    trusted_proxies: list[str] = Field(default_factory=list)
    header_timeout_s: float = Field(10.0, gt=0.0)
    keep_alive_s: int = Field(5, ge=1)
    max_connections: int = Field(1024, ge=1)
