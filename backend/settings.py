"""The one ``Settings`` object: environment variables prefixed ``EXOTUNE_`` or ``.env``.

The defaults make a laptop install work with no server: a SQLite file and an
embedded broker file under ``./data``.
"""

from __future__ import annotations

import ipaddress
import secrets
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

PLACEHOLDER_SECRETS = {"", "changeme", "change-me", "secret", "dev", "development", "password"}


class Settings(BaseSettings):
    """Every setting of exotune (see ``docs/design/api.md``, "Settings")."""

    model_config = SettingsConfigDict(env_prefix="EXOTUNE_", env_file=".env", extra="ignore")

    env: Literal["development", "production", "test"] = "development"
    data_dir: Path = Path("./data")
    database_url: str = ""  # default: sqlite:///<data_dir>/exotune.db
    broker_url: str = ""  # default: sqla+sqlite:///<data_dir>/broker.db
    secret_key: str = ""  # default: generated once into <data_dir>/secret_key
    admin_password: str = ""  # default: generated and printed once
    max_upload_mb: Annotated[float, Field(gt=0)] = 200
    min_episode_s: Annotated[float, Field(ge=0)] = 2.0
    session_idle_minutes: Annotated[int, Field(gt=0)] = 20
    session_max_hours: Annotated[float, Field(gt=0)] = (
        12  # a sign-in ends after this however active
    )
    job_heartbeat_s: Annotated[float, Field(gt=0)] = 15
    workers: Annotated[int, Field(ge=0)] = 1
    # training jobs one requester may have queued or running at once (backend.training.service):
    # more are refused with 429, so one clinician cannot fill the queue ahead of the others
    jobs_per_requester: Annotated[int, Field(ge=1)] = 10
    # torch threads per training job, and of the web process (proposals, policy): on a busy
    # machine more intra-op threads than cores are an order of magnitude slower
    torch_threads: Annotated[int, Field(ge=1)] = 1
    queue: Annotated[str, Field(min_length=1, max_length=64)] = (
        "exotune"  # broker queue of training jobs
    )
    # a fitting's round (backend.rounds, ADR 0023): a task's uploads at most this many
    # seconds apart; recording one pair (two 40 s episodes) takes longer
    round_gap_s: Annotated[float, Field(gt=0)] = 60
    cookie_secure: bool = False
    # Proxies whose X-Forwarded-For / -Proto are believed: comma-separated addresses or
    # networks, or "*". Empty (the default): the headers are ignored and the client
    # address is the peer's, so nobody can claim another address to the audit or throttle.
    forwarded_allow_ips: str = ""

    @field_validator("data_dir")
    @classmethod
    def _absolute(cls, v: Path) -> Path:
        return v.expanduser().resolve()

    @field_validator("forwarded_allow_ips")
    @classmethod
    def _proxies(cls, v: str) -> str:
        items = [x.strip() for x in v.split(",") if x.strip()]
        for x in items:
            if x == "*":
                continue
            try:
                ipaddress.ip_network(x, strict=False)
            except ValueError:
                raise ValueError(
                    f"EXOTUNE_FORWARDED_ALLOW_IPS: {x!r} is not an IP address or network "
                    "(give the reverse proxy's address, e.g. 10.0.0.5 or 10.0.0.0/24, or *)"
                ) from None
        return ",".join(items)

    @model_validator(mode="after")
    def _derive(self) -> Settings:
        if not self.database_url:
            self.database_url = f"sqlite:///{self.data_dir / 'exotune.db'}"
        if not self.broker_url:
            self.broker_url = f"sqla+sqlite:///{self.data_dir / 'broker.db'}"
        if self.env == "production":
            if self.secret_key.strip().lower() in PLACEHOLDER_SECRETS or len(self.secret_key) < 32:
                raise ValueError(
                    "EXOTUNE_SECRET_KEY must be set to a random value of at least 32 characters "
                    "when EXOTUNE_ENV=production"
                )
            if not self.cookie_secure:
                raise ValueError("EXOTUNE_COOKIE_SECURE must be true when EXOTUNE_ENV=production")
            pw = self.admin_password
            if pw and (
                pw.strip().lower() in PLACEHOLDER_SECRETS or pw.lower() == "admin" or len(pw) < 12
            ):
                raise ValueError(
                    "EXOTUNE_ADMIN_PASSWORD must be unset (a random one is generated) or at least "
                    "12 characters and not a placeholder when EXOTUNE_ENV=production"
                )
        return self

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)

    @property
    def is_sqlite(self) -> bool:
        return self.database_url.startswith("sqlite")

    def ensure_data_dir(self) -> None:
        self.data_dir.mkdir(parents=True, exist_ok=True)

    def resolved_secret_key(self) -> str:
        """The configured secret, else one generated once into the data directory."""
        if self.secret_key:
            return self.secret_key
        self.ensure_data_dir()
        path = self.data_dir / "secret_key"
        if not path.exists():
            path.write_text(secrets.token_urlsafe(48))
            path.chmod(0o600)
        return path.read_text().strip()


@lru_cache
def get_settings() -> Settings:
    """The process-wide settings (cached; tests clear the cache)."""
    return Settings()
