"""`POST /api/v1/auth/token`: the OAuth2 password flow. Wrong credentials are 401; an account locked after
repeated failures is 429 with `Retry-After`. Both are logged in the audit trail (see `backend.security`)."""
from __future__ import annotations

import math
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, status
from fastapi.security import OAuth2PasswordRequestForm

from backend.deps import SessionDep, SettingsDep
from backend.schemas import ErrorResponse, Token
from backend.security import AccountLocked, LoginFailed, authenticate, create_access_token

router = APIRouter(prefix="/auth", tags=["auth"])


@router.post(
    "/token",
    response_model=Token,
    responses={
        401: {"model": ErrorResponse, "description": "wrong username or password"},
        429: {"model": ErrorResponse, "description": "account locked after repeated failed logins"},
    },
)
def login(form: Annotated[OAuth2PasswordRequestForm, Depends()], db: SessionDep,
          settings: SettingsDep) -> Token:
    """Exchange a username and password for a bearer access token."""
    try:
        form.password.encode("utf-8")
        user = authenticate(db, form.username, form.password, settings)
    except (LoginFailed, UnicodeEncodeError):
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, detail="incorrect username or password",
                            headers={"WWW-Authenticate": "Bearer"}) from None
    except AccountLocked as exc:
        raise HTTPException(status.HTTP_429_TOO_MANY_REQUESTS, detail=str(exc),
                            headers={"Retry-After": str(math.ceil(exc.retry_after_s))}) from None
    return Token(access_token=create_access_token(user, settings),
                 expires_in=settings.access_token_expire_minutes * 60)
