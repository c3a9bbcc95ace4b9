"""FastAPI dependencies as `Annotated` aliases, so that a route reads like its signature:

    def read_patient(patient_id: int, db: SessionDep, user: CurrentUser) -> PatientPublic: ...

- `SettingsDep`: the app's `Settings` (`app.state.settings`).
- `SessionDep`: a SQLAlchemy session for the request (closed afterwards; routes commit what they change).
- `CurrentUser`: the active user of the bearer token (401 for a missing, malformed or expired token).
- `AdminUser`: the same, and 403 unless the user is an admin.

Imports config, db, models and security; never the routers.
"""
from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.security import OAuth2PasswordBearer
from sqlalchemy.orm import Session

from backend.config import Settings
from backend.models import User
from backend.security import InvalidToken, decode_access_token

TOKEN_URL = "/api/v1/auth/token"
oauth2_scheme = OAuth2PasswordBearer(tokenUrl=TOKEN_URL, auto_error=False)


# `async` so that FastAPI runs these on the event loop instead of hopping to a worker thread for each:
# neither does I/O on the common path. A session connects lazily, in the route's thread; routes commit,
# which hands the connection back, so closing has nothing to release. A session still in a transaction
# (a read-only route, an error) is closed in a worker thread: its rollback is I/O and must never block
# the event loop that also carries the live-session streams.
async def get_settings_dep(request: Request) -> Settings:
    return request.app.state.settings


async def get_db(request: Request) -> AsyncIterator[Session]:
    session = request.app.state.sessionmaker()
    try:
        yield session
    finally:
        if session.in_transaction():
            await run_in_threadpool(session.close)
        else:
            session.close()


SettingsDep = Annotated[Settings, Depends(get_settings_dep)]
SessionDep = Annotated[Session, Depends(get_db)]


def _unauthorized(detail: str) -> HTTPException:
    return HTTPException(status.HTTP_401_UNAUTHORIZED, detail=detail, headers={"WWW-Authenticate": "Bearer"})


def get_current_user(token: Annotated[str | None, Depends(oauth2_scheme)], db: SessionDep,
                     settings: SettingsDep) -> User:
    if not token:
        raise _unauthorized("not authenticated")
    try:
        payload = decode_access_token(token, settings)
    except InvalidToken as exc:
        raise _unauthorized(str(exc)) from exc
    user = db.get(User, payload.user_id)
    if user is None or not user.is_active:
        raise _unauthorized("user unknown or inactive")
    return user


CurrentUser = Annotated[User, Depends(get_current_user)]


def get_admin_user(user: CurrentUser) -> User:
    if not user.is_admin:
        raise HTTPException(status.HTTP_403_FORBIDDEN, detail="admin role required")
    return user


AdminUser = Annotated[User, Depends(get_admin_user)]
