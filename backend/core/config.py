"""Service configuration: one `Settings` read from the environment (`EXO_` prefix) and `.env`.

Every part of the service reads its configuration from here. Other parts add their own fields (viewer port,
runtime limits, ...) next to the ones below; keep them named with their units.

In `production` the settings refuse a missing, placeholder or low-entropy secret key (`secret_entropy_bits`
under `MIN_PRODUCTION_SECRET_BITS`), and demo data is never seeded.
This module imports nothing else from `backend`.
"""

from __future__ import annotations

import math
from collections import Counter
from functools import lru_cache
from typing import Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

#: The development secret. Good enough to sign tokens on a laptop; refused in production.
DEV_SECRET_KEY = "exorehab-development-secret-change-me"
_PLACEHOLDER_SECRETS = {"", "change-me", "changeme", "secret", "please-change", DEV_SECRET_KEY}
MIN_PRODUCTION_SECRET_LEN = 32
#: Estimated entropy (`secret_entropy_bits`) a production key needs. `secrets.token_urlsafe(32)` gives
#: 188-240 bits by that estimate, `openssl rand -hex 32` 220-260; 40 times "a" gives 0.
MIN_PRODUCTION_SECRET_BITS = 128
SECRET_KEY_HINT = 'python -c "import secrets; print(secrets.token_urlsafe(32))"'


def _shannon_bits_per_symbol(symbols) -> float:
    counts = Counter(symbols)
    n = sum(counts.values())
    return -sum(c / n * math.log2(c / n) for c in counts.values()) if n else 0.0


def secret_entropy_bits(key: str) -> float:
    """An estimate of the entropy of `key` in bits, from its own statistics: the Shannon entropy of its
    characters, or of the steps between neighbouring characters when lower (so that `abcdef...` or `0123...`
    scores low), times its length; a key that repeats a shorter block is scored as that block. It catches
    keys typed by hand from few characters, runs and repetitions; it cannot tell a random key from a long
    sentence, so a key should still come from a random generator."""
    n = len(key)
    for period in range(1, n // 2 + 1):
        if all(key[i] == key[i - period] for i in range(period, n)):
            key, n = key[:period], period
            break
    if n == 0:
        return 0.0
    per_symbol = _shannon_bits_per_symbol(key)
    if n > 1:
        per_symbol = min(
            per_symbol, _shannon_bits_per_symbol(ord(b) - ord(a) for a, b in zip(key, key[1:], strict=False))
        )
    return abs(per_symbol * n)  # not -0.0


class Settings(BaseSettings):
    """The service's settings. Environment variables are the field names upper-cased with `EXO_` in front
    (`EXO_DATABASE_URL`, `EXO_SECRET_KEY`, ...)."""

    model_config = SettingsConfigDict(env_prefix="EXO_", env_file=".env", extra="ignore")

    environment: Literal["development", "test", "production"] = "development"
    #: SQLAlchemy URL. The default is an embedded SQLite file under `var/` relative to the working directory;
    #: PostgreSQL as `postgresql+psycopg://user:pass@host:5432/db`.
    database_url: str = "sqlite:///var/exo.db"
    #: Connection pool of the PostgreSQL engine (per server process). Sized near the worker-thread count
    #: (40) so that bursts do not open and close overflow connections, which costs more than the queries.
    db_pool_size: int = Field(default=20, ge=1, le=200)
    db_max_overflow: int = Field(default=20, ge=0, le=200)
    #: HS256 key for the access tokens.
    secret_key: str = DEV_SECRET_KEY
    access_token_expire_minutes: int = Field(default=8 * 60, ge=1, le=7 * 24 * 60)
    #: The user row behind a bearer token is cached this long (per server process; 0 = read it on every
    #: request). A deactivated user or changed role takes effect within it in other worker processes and
    #: after direct database edits; a change through `PATCH /users/{id}` at once in its process.
    auth_user_cache_ttl_s: float = Field(default=5.0, ge=0, le=60)
    #: Failed logins for one account: after `login_max_failures` in a row the account is locked for
    #: `login_lockout_s`, doubling with every further failure up to `login_lockout_max_s`.
    login_max_failures: int = Field(default=5, ge=1, le=100)
    login_lockout_s: float = Field(default=60.0, ge=0)
    login_lockout_max_s: float = Field(default=15 * 60.0, ge=0)
    #: Unsuccessful logins from one client address: after `login_address_max_failures` within
    #: `login_address_window_s` the address is refused (429) until the oldest of them is that old.
    login_address_max_failures: int = Field(default=20, ge=1, le=10_000)
    login_address_window_s: float = Field(default=300.0, gt=0, le=24 * 3600.0)
    #: Where `exo serve` listens.
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    #: What the session runtime drives: the MuJoCo simulation, or the real device behind the hardware bridge.
    plant: Literal["sim", "bridge"] = "sim"
    #: host:port of the hardware bridge when `plant == "bridge"`.
    bridge_addr: str | None = None
    #: A live session whose controlling clients all stay silent this long pauses to its safe state.
    heartbeat_timeout_s: float = Field(default=5.0, gt=0, le=3600)
    #: Built web app served at `/` when the directory exists (None: `backend/static/`).
    static_dir: str | None = None

    @field_validator("database_url")
    @classmethod
    def _known_database(cls, v: str) -> str:
        if not v.startswith(("sqlite", "postgresql")):
            raise ValueError("database_url must be a sqlite:/// or postgresql+psycopg:// URL")
        if v.startswith(("postgresql://", "postgres://")):
            # psycopg 3 is the driver installed; the bare scheme would ask SQLAlchemy for psycopg2.
            v = "postgresql+psycopg://" + v.split("://", 1)[1]
        return v

    @model_validator(mode="after")
    def _production_needs_a_secret(self) -> Settings:
        if self.environment == "production":
            key = self.secret_key.strip()
            if key.lower() in _PLACEHOLDER_SECRETS or len(key) < MIN_PRODUCTION_SECRET_LEN:
                raise ValueError(
                    "EXO_SECRET_KEY must be set to a random string of at least "
                    f"{MIN_PRODUCTION_SECRET_LEN} characters in production (not a placeholder); "
                    f"generate one with: {SECRET_KEY_HINT}"
                )
            bits = secret_entropy_bits(key)
            if bits < MIN_PRODUCTION_SECRET_BITS:
                raise ValueError(
                    f"EXO_SECRET_KEY looks guessable: about {bits:.0f} bits of entropy estimated, production "
                    f"needs {MIN_PRODUCTION_SECRET_BITS} (a random key, not repeated or sequential characters "
                    f"or a phrase of few letters); generate one with: {SECRET_KEY_HINT}"
                )
        if self.plant == "bridge" and not self.bridge_addr:
            raise ValueError("plant 'bridge' needs bridge_addr (EXO_BRIDGE_ADDR=host:port)")
        return self

    @property
    def is_sqlite(self) -> bool:
        return self.database_url.startswith("sqlite")

    @property
    def may_seed_demo(self) -> bool:
        """Demo data is for development and tests, never for production."""
        return self.environment != "production"


@lru_cache
def get_settings() -> Settings:
    """The process-wide settings from the environment (cached; `get_settings.cache_clear()` re-reads)."""
    return Settings()
