"""Use cases on users, API keys, sign-in sessions and patient-access grants.

The API routes and the CLI both call these. Every function takes the database
session as the keyword-only ``db``.
"""

from __future__ import annotations

import datetime as dt
import re
from typing import cast

from sqlalchemy import CursorResult, func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.auth import passwords, tokens
from backend.auth.scopes import invalid_key_scopes
from backend.db import (
    USER_ROLES,
    ApiKeyRow,
    AuthSessionRow,
    PatientAccessRow,
    PatientRow,
    UserRow,
    utcnow,
)
from backend.errors import Conflict, Invalid, not_found
from backend.settings import Settings

USERNAME = re.compile(r"^[a-z0-9][a-z0-9._@-]{0,63}$")


def normalize_username(name: str) -> str:
    return name.strip().lower()


# --- users ---------------------------------------------------------------------------------


def get_user(user_id: int, *, db: Session) -> UserRow:
    u = db.get(UserRow, user_id)
    if u is None:
        raise not_found("user", user_id)
    return u


def get_user_by_name(username: str, *, db: Session) -> UserRow | None:
    return db.scalar(select(UserRow).where(UserRow.username == normalize_username(username)))


def get_all_users(*, db: Session, limit: int = 50, offset: int = 0) -> tuple[list[UserRow], int]:
    total = db.scalar(select(func.count()).select_from(UserRow)) or 0
    rows = db.scalars(select(UserRow).order_by(UserRow.username).limit(limit).offset(offset)).all()
    return list(rows), total


def _check_password(password: str) -> None:
    why = passwords.check_policy(password)
    if why:
        raise Invalid(why, column="password", code="weak_password")


def create_user(username: str, password: str, role: str, *, db: Session) -> UserRow:
    """A new user; 409 when the name is taken, 422 for a bad name, role or password."""
    name = normalize_username(username)
    if not USERNAME.match(name):
        raise Invalid(
            "username: 1-64 characters of a-z, 0-9, '.', '_', '@', '-', starting with a letter or digit",
            column="username",
        )
    if role not in USER_ROLES:
        raise Invalid(f"role must be one of {', '.join(USER_ROLES)}", column="role")
    _check_password(password)
    if get_user_by_name(name, db=db) is not None:
        raise Conflict(f"a user named {name!r} already exists", column="username")
    u = UserRow(username=name, password_hash=passwords.hash_password(password), role=role)
    db.add(u)
    try:
        with db.begin_nested():
            db.flush()
    except IntegrityError as exc:
        raise Conflict(f"a user named {name!r} already exists", column="username") from exc
    return u


def end_sessions(user: UserRow, reason: str, *, db: Session, keep: int | None = None) -> int:
    """End every open sign-in of ``user`` (but ``keep``); returns how many."""
    stmt = (
        update(AuthSessionRow)
        .where(AuthSessionRow.user_id == user.id, AuthSessionRow.ended_at.is_(None))
        .values(ended_at=utcnow(), end_reason=reason)
    )
    if keep is not None:
        stmt = stmt.where(AuthSessionRow.id != keep)
    return cast(CursorResult, db.execute(stmt)).rowcount or 0


def set_password(
    user: UserRow, password: str, *, db: Session, keep_session: int | None = None
) -> None:
    """Change the password and end the user's other sign-ins."""
    _check_password(password)
    user.password_hash = passwords.hash_password(password)
    user.password_changed_at = utcnow()
    end_sessions(user, "password_changed", db=db, keep=keep_session)
    db.flush()


def set_disabled(user: UserRow, disabled: bool, *, db: Session) -> None:
    user.disabled = disabled
    if disabled:
        end_sessions(user, "disabled", db=db)
    db.flush()


def set_role(user: UserRow, role: str, *, db: Session) -> None:
    if role not in USER_ROLES:
        raise Invalid(f"role must be one of {', '.join(USER_ROLES)}", column="role")
    user.role = role
    db.flush()


def active_admins(*, db: Session) -> int:
    return (
        db.scalar(
            select(func.count())
            .select_from(UserRow)
            .where(UserRow.role == "admin", UserRow.disabled.is_(False))
        )
        or 0
    )


# --- sign-in sessions ----------------------------------------------------------------------


def start_session(
    user: UserRow, *, db: Session, settings: Settings, client: str | None = None
) -> tuple[str, AuthSessionRow]:
    """A new sign-in for ``user``: (the secret, shown once; its row)."""
    token = tokens.new_secret(tokens.SESSION_PREFIX)
    now = utcnow()
    s = AuthSessionRow(
        user_id=user.id,
        token_sha256=tokens.digest(token),
        client=(client or None) and client[:64],
        created_at=now,
        last_seen_at=now,
        expires_at=now + dt.timedelta(hours=settings.session_max_hours),
    )
    db.add(s)
    db.flush()
    return token, s


def end_session(session_id: int, reason: str, *, db: Session) -> None:
    s = db.get(AuthSessionRow, session_id)
    if s is not None and s.ended_at is None:
        s.ended_at, s.end_reason = utcnow(), reason
        db.flush()


# --- API keys ------------------------------------------------------------------------------


def create_key(
    name: str, scopes: list[str], *, db: Session, created_by: int | None = None
) -> tuple[str, ApiKeyRow]:
    """A new key: (its secret, shown once; its row, which keeps only the digest)."""
    bad = invalid_key_scopes(scopes)
    if bad:
        raise Invalid(f"unknown scopes: {', '.join(bad)}", column="scopes")
    if not scopes:
        raise Invalid("a key needs at least one scope", column="scopes")
    name = name.strip()
    if not name:
        raise Invalid("name must not be blank", column="name")
    secret = tokens.new_secret(tokens.KEY_PREFIX)
    key = ApiKeyRow(
        name=name[:100],
        prefix=secret[: len(tokens.KEY_PREFIX) + 6],
        secret_sha256=tokens.digest(secret),
        scopes=sorted(set(scopes)),
        created_by=created_by,
    )
    db.add(key)
    db.flush()
    return secret, key


def get_key(key_id: int, *, db: Session) -> ApiKeyRow:
    k = db.get(ApiKeyRow, key_id)
    if k is None:
        raise not_found("API key", key_id)
    return k


def get_all_keys(*, db: Session, limit: int = 50, offset: int = 0) -> tuple[list[ApiKeyRow], int]:
    total = db.scalar(select(func.count()).select_from(ApiKeyRow)) or 0
    rows = db.scalars(select(ApiKeyRow).order_by(ApiKeyRow.id).limit(limit).offset(offset)).all()
    return list(rows), total


def revoke_key(key: ApiKeyRow, *, db: Session) -> None:
    """Refused from the next request on; the row stays so the audit log can name it."""
    if key.revoked_at is None:
        key.revoked_at = utcnow()
        db.flush()


# --- patient access ------------------------------------------------------------------------


def grant(user: UserRow, patient_id: int, *, db: Session, granted_by: int | None) -> bool:
    """Give ``user`` access to the patient; False when it already had it.

    409 when the user already sees another patient with the same code: codes are
    unique among the patients one user sees (ADR 0004).
    """
    if db.get(PatientAccessRow, {"user_id": user.id, "patient_id": patient_id}) is not None:
        return False
    code = db.scalar(select(PatientRow.code).where(PatientRow.id == patient_id))
    twin = db.scalar(
        select(PatientRow.id)
        .join(PatientAccessRow, PatientAccessRow.patient_id == PatientRow.id)
        .where(
            PatientAccessRow.user_id == user.id,
            PatientRow.code == code,
            PatientRow.id != patient_id,
        )
        .limit(1)
    )
    if twin is not None:
        raise Conflict(
            f"{user.username} already sees patient {twin} with the code {code!r}; "
            "rename one of the two first",
            column="code",
        )
    db.add(PatientAccessRow(user_id=user.id, patient_id=patient_id, granted_by=granted_by))
    db.flush()
    return True


def revoke(user: UserRow, patient_id: int, *, db: Session) -> bool:
    row = db.get(PatientAccessRow, {"user_id": user.id, "patient_id": patient_id})
    if row is None:
        return False
    db.delete(row)
    db.flush()
    return True


def patient_users(patient_id: int, *, db: Session) -> list[tuple[UserRow, PatientAccessRow]]:
    return list(
        db.execute(
            select(UserRow, PatientAccessRow)
            .join(PatientAccessRow, PatientAccessRow.user_id == UserRow.id)
            .where(PatientAccessRow.patient_id == patient_id)
            .order_by(UserRow.username)
        ).all()
    )  # type: ignore[arg-type]
