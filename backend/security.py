"""Passwords (argon2), access tokens (JWT, HS256, expiring) and the login check with per-account lockout.

Failed logins are counted per account: after `settings.login_max_failures` in a row the account is locked for
`settings.login_lockout_s`, doubling with each further failure up to `settings.login_lockout_max_s`. Every
failed or refused login writes an `auth.*` audit entry. A successful login resets the counter.

Imports `backend.config`, `backend.db`, `backend.models`, `backend.audit`; never the app or the routes.
"""
from __future__ import annotations

import datetime as dt
import time
from dataclasses import dataclass

import jwt
from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError, VerifyMismatchError
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend import audit
from backend.config import Settings
from backend.db import utcnow
from backend.models import User

ALGORITHM = "HS256"
MIN_PASSWORD_LEN = 8
MAX_PASSWORD_LEN = 128

_hasher = PasswordHasher()
# Verified against when the username does not exist, so that unknown and known accounts take the same time.
_DUMMY_HASH = _hasher.hash("exorehab-no-such-user")


def hash_password(password: str) -> str:
    """argon2id hash of `password` (argon2-cffi's default cost)."""
    return _hasher.hash(password)


def verify_password(password_hash: str, password: str) -> bool:
    try:
        return _hasher.verify(password_hash, password)
    except (VerifyMismatchError, VerificationError, InvalidHashError):
        return False


def check_password_policy(password: str) -> None:
    """Raise ValueError when `password` is too short or too long."""
    if not (MIN_PASSWORD_LEN <= len(password) <= MAX_PASSWORD_LEN):
        raise ValueError(f"password must be {MIN_PASSWORD_LEN}-{MAX_PASSWORD_LEN} characters long")


# --- tokens -----------------------------------------------------------------------------------------------

class InvalidToken(Exception):
    """The token is malformed, badly signed or expired (the message says which)."""


@dataclass(frozen=True)
class TokenPayload:
    user_id: int
    role: str
    expires_at: dt.datetime


def create_access_token(user: User, settings: Settings, *, expires_minutes: float | None = None) -> str:
    """A signed JWT for `user`: `sub` = user id, `role`, `iat`, `exp`."""
    now = utcnow()
    minutes = settings.access_token_expire_minutes if expires_minutes is None else expires_minutes
    payload = {
        "sub": str(user.id),
        "role": user.role,
        "iat": int(now.timestamp()),
        "exp": now + dt.timedelta(minutes=minutes),
        "typ": "access",
    }
    return jwt.encode(payload, settings.secret_key, algorithm=ALGORITHM)


def decode_access_token(token: str, settings: Settings) -> TokenPayload:
    try:
        payload = jwt.decode(token, settings.secret_key, algorithms=[ALGORITHM],
                             options={"require": ["exp", "sub"]})
    except jwt.ExpiredSignatureError as exc:
        raise InvalidToken("token expired") from exc
    except jwt.PyJWTError as exc:
        raise InvalidToken("invalid token") from exc
    try:
        user_id = int(payload["sub"])
    except (TypeError, ValueError) as exc:
        raise InvalidToken("invalid token subject") from exc
    if payload.get("typ") != "access":
        raise InvalidToken("not an access token")
    return TokenPayload(user_id=user_id, role=str(payload.get("role", "")),
                        expires_at=dt.datetime.fromtimestamp(payload["exp"], dt.UTC))


class VerifiedTokens:
    """Access tokens whose signature this process has verified, with their payload (at most `max_size`).

    A client sends the same token with every request; checking the same bytes against the same key again
    gives the same answer, so a token seen before skips the HMAC and JSON parsing. Its expiry is still
    checked on every use (`check`), and a token never verified (or verified under another key) goes through
    `decode_access_token`. Thread-safe enough: a lost race only costs one more verification."""

    def __init__(self, settings: Settings, max_size: int = 4096):
        self._settings = settings
        self._max_size = max_size
        self._payloads: dict[str, tuple[float, TokenPayload]] = {}

    def check(self, token: str) -> TokenPayload:
        """The payload of `token`; `InvalidToken` when it is malformed, badly signed or expired."""
        held = self._payloads.get(token)
        if held is not None and time.time() < held[0]:
            return held[1]
        payload = decode_access_token(token, self._settings)  # raises "token expired" for a cached one too
        if len(self._payloads) >= self._max_size:
            self._payloads.clear()
        self._payloads[token] = (payload.expires_at.timestamp(), payload)
        return payload


# --- login ------------------------------------------------------------------------------------------------

class LoginFailed(Exception):
    """Wrong username or password, or an inactive account (deliberately not told apart)."""


class AccountLocked(Exception):
    """Too many failed logins for this account; `retry_after_s` until the next attempt is heard."""

    def __init__(self, retry_after_s: float):
        super().__init__(f"account temporarily locked after repeated failed logins; retry in "
                         f"{int(retry_after_s) + 1} s")
        self.retry_after_s = retry_after_s


def _lockout_s(failures: int, settings: Settings) -> float:
    extra = failures - settings.login_max_failures
    if extra < 0:
        return 0.0
    return min(settings.login_lockout_s * (2.0 ** min(extra, 30)), settings.login_lockout_max_s)


def authenticate(session: Session, username: str, password: str, settings: Settings) -> User:
    """Check a login; return the user, or raise `LoginFailed` / `AccountLocked`.

    Updates the account's failure counter and lock, writes the audit entry and commits.
    """
    now = utcnow()
    user = None
    if 0 < len(username) <= 64 and "\x00" not in username:
        user = session.scalars(select(User).where(User.username == username)).first()
    if user is None:
        verify_password(_DUMMY_HASH, password)
        audit.record(session, None, "auth.login_failed", "user", None,
                     username=username[:64].replace("\x00", ""), reason="unknown user")
        session.commit()
        raise LoginFailed()
    if user.locked_until is not None and user.locked_until > now:
        retry = (user.locked_until - now).total_seconds()
        audit.record(session, user, "auth.login_refused", "user", user.id, reason="locked",
                     retry_after_s=round(retry, 1))
        session.commit()
        raise AccountLocked(retry)
    if not verify_password(user.password_hash, password) or not user.is_active:
        user.failed_login_count += 1
        lock = _lockout_s(user.failed_login_count, settings)
        if lock > 0:
            user.locked_until = now + dt.timedelta(seconds=lock)
        audit.record(session, user, "auth.login_failed", "user", user.id,
                     reason="inactive account" if user.is_active is False else "wrong password",
                     failures=user.failed_login_count, locked_for_s=lock)
        session.commit()
        raise LoginFailed()
    if _hasher.check_needs_rehash(user.password_hash):
        user.password_hash = hash_password(password)
    user.failed_login_count = 0
    user.locked_until = None
    user.last_login_at = now
    audit.record(session, user, "auth.login", "user", user.id)
    session.commit()
    return user
