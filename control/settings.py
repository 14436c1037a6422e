"""Settings: one pydantic-settings object, read from CLAB_* environment variables.

Embedded defaults make `make run` work with no setup: SQLite in ./var, loopback only.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Annotated

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1", "[::1]")
TOKEN_MIN_CHARS = 16


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and 'localhost' — the only binds that need no token."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Everything the app and the worker share. Env prefix: CLAB_ (e.g. CLAB_PORT=8001)."""

    model_config = SettingsConfigDict(env_prefix="CLAB_", env_file=".env", extra="ignore")

    data_dir: Path = Field(default=Path("./var"), description="Artifacts, stores and the SQLite DB")
    database_url: str | None = Field(
        default=None, description="SQLAlchemy URL; default: SQLite file in data_dir"
    )
    host: str = Field(default="127.0.0.1", description="Bind address of the web app")
    port: int = Field(default=8000, ge=1, le=65535)
    api_token: str | None = Field(
        default=None,
        description=f"Required for mutating requests when host is not loopback; at least "
        f"{TOKEN_MIN_CHARS} characters, no whitespace",
    )
    protect_reads: bool = Field(
        default=False, description="Require the token for reads too (pages and GET /api)"
    )
    allowed_hosts: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Host header values the app answers (DNS rebinding guard); the bind "
        "address and the loopback names are always allowed",
    )
    max_body_bytes: int = Field(default=1_000_000, ge=1024, description="Request body limit")
    http_threads: int = Field(
        default=40, ge=4, le=512, description="Threads serving requests (the DB pool matches)"
    )
    session_hours: float = Field(default=12.0, gt=0, description="Login cookie lifetime")
    login_attempts_per_minute: int = Field(default=10, ge=1, description="Per client address")
    lease_seconds: float = Field(default=30.0, gt=0, description="Job lease length")
    max_attempts: int = Field(default=3, ge=1, description="Claims per job before it fails")
    worker_poll_seconds: float = Field(default=0.5, gt=0)
    teleop_port_range: tuple[int, int] = (8080, 8099)
    ray_address: str | None = Field(
        default=None,
        description="Run evaluation trials and training on a Ray cluster: 'auto' (the node's "
        "cluster), 'ray://head:10001' (a client), or 'local' (an in-process cluster); unset: "
        "the local process pool, and nothing imports ray (docs/SCALE.md)",
    )

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _comma_separated(cls, value: object) -> object:
        if isinstance(value, str):
            return [h.strip() for h in value.split(",") if h.strip()]
        return value

    @field_validator("ray_address")
    @classmethod
    def _ray_address_shape(cls, value: str | None) -> str | None:
        if value is None or not value.strip():
            return None
        value = value.strip()
        if value in ("auto", "local") or "://" in value or ":" in value:
            return value
        raise ValueError(
            "CLAB_RAY_ADDRESS must be 'auto', 'local', 'ray://host:port' or 'host:port'"
        )

    @field_validator("api_token")
    @classmethod
    def _token_strong_enough(cls, value: str | None) -> str | None:
        if value is None:
            return None
        if len(value) < TOKEN_MIN_CHARS or any(c.isspace() for c in value):
            raise ValueError(
                f"CLAB_API_TOKEN must be at least {TOKEN_MIN_CHARS} characters with no whitespace"
            )
        return value

    @model_validator(mode="after")
    def _token_beyond_loopback(self) -> Settings:
        if not is_loopback(self.host) and not self.api_token:
            raise ValueError(
                f"host {self.host!r} is not loopback: set CLAB_API_TOKEN so that mutating "
                "requests can be authenticated"
            )
        return self

    @property
    def db_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'constraint_lab.db').resolve()}"

    @property
    def requires_token(self) -> bool:
        return not is_loopback(self.host)

    @property
    def trusted_hosts(self) -> set[str]:
        """Host names (no port) a request may address: loopback, the bind address, and
        CLAB_ALLOWED_HOSTS."""
        names = {*LOOPBACK_NAMES, *(h.lower() for h in self.allowed_hosts)}
        if self.host not in ("0.0.0.0", "::"):
            names.add(self.host.lower())
        return names

    def ensure_dirs(self) -> None:
        self.data_dir.mkdir(parents=True, exist_ok=True)
