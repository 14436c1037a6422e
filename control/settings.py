"""Settings: one pydantic-settings object, read from CLAB_* environment variables.

Embedded defaults make `make run` work with no setup: SQLite in ./var, loopback only.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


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
        default=None, description="Required for mutating requests when host is not loopback"
    )
    lease_seconds: float = Field(default=30.0, gt=0, description="Job lease length")
    max_attempts: int = Field(default=3, ge=1, description="Claims per job before it fails")
    worker_poll_seconds: float = Field(default=0.5, gt=0)
    teleop_port_range: tuple[int, int] = (8080, 8099)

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

    def ensure_dirs(self) -> None:
        self.data_dir.mkdir(parents=True, exist_ok=True)
