"""The audit trail: who read or changed which record, and when (`audit_log` table).

`record()` adds an entry to the caller's transaction, so the entry and the change it describes commit (or
roll back) together. Details hold what a reviewer needs (changed field names, search terms, reasons), never
passwords or tokens.

Imports `backend.models` only.
"""
from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from backend.models import AuditLog, User


def record(session: Session, user: User | int | None, action: str, entity: str | None = None,
           entity_id: int | None = None, **detail: Any) -> AuditLog:
    """Add an audit entry for `action` by `user` (a `User`, a user id, or None) on `entity` / `entity_id`."""
    user_id = user.id if isinstance(user, User) else user
    entry = AuditLog(user_id=user_id, action=action, entity=entity, entity_id=entity_id, detail=detail)
    session.add(entry)
    return entry
