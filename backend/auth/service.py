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
from backend.db import USER_ROLES, ApiKey, AuthSession, Patient, PatientAccess, User, utcnow
from backend.errors import Conflict, Invalid, not_found
from backend.settings import Settings

USERNAME = re.compile(r"^[a-z0-9][a-z0-9._@-]{0,63}$")


def normalize_username(name: str) -> str:
    return name.strip().lower()


# --- users ---------------------------------------------------------------------------------


def get_user(user_id: int, *, db: Session) -> User:
    u = db.get(User, user_id)
    if u is None:
        raise not_found("user", user_id)
    return u


def get_user_by_name(username: str, *, db: Session) -> User | None:
    return db.scalar(select(User).where(User.username == normalize_username(username)))


def get_all_users(*, db: Session, limit: int = 50, offset: int = 0) -> tuple[list[User], int]:
    total = db.scalar(select(func.count()).select_from(User)) or 0
    rows = db.scalars(select(User).order_by(User.username).limit(limit).offset(offset)).all()
    return list(rows), total


def _check_password(password: str) -> None:
    why = passwords.check_policy(password)
    if why:
        raise Invalid(why, column="password", code="weak_password")


def create_user(username: str, password: str, role: str, *, db: Session) -> User:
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
    u = User(username=name, password_hash=passwords.hash_password(password), role=role)
    db.add(u)
    try:
        with db.begin_nested():
            db.flush()
    except IntegrityError as exc:
        raise Conflict(f"a user named {name!r} already exists", column="username") from exc
    return u


def end_sessions(user: User, reason: str, *, db: Session, keep: int | None = None) -> int:
    """End every open sign-in of ``user`` (but ``keep``); returns how many."""
    stmt = (
        update(AuthSession)
        .where(AuthSession.user_id == user.id, AuthSession.ended_at.is_(None))
        .values(ended_at=utcnow(), end_reason=reason)
    )
    if keep is not None:
        stmt = stmt.where(AuthSession.id != keep)
    return cast(CursorResult, db.execute(stmt)).rowcount or 0


def set_password(
    user: User, password: str, *, db: Session, keep_session: int | None = None
) -> None:
    """Change the password and end the user's other sign-ins."""
    _check_password(password)
    user.password_hash = passwords.hash_password(password)
    user.password_changed_at = utcnow()
    end_sessions(user, "password_changed", db=db, keep=keep_session)
    db.flush()


def set_disabled(user: User, disabled: bool, *, db: Session) -> None:
    user.disabled = disabled
    if disabled:
        end_sessions(user, "disabled", db=db)
    db.flush()


def set_role(user: User, role: str, *, db: Session) -> None:
    if role not in USER_ROLES:
        raise Invalid(f"role must be one of {', '.join(USER_ROLES)}", column="role")
    user.role = role
    db.flush()


def active_admins(*, db: Session) -> int:
    return (
        db.scalar(
            select(func.count())
            .select_from(User)
            .where(User.role == "admin", User.disabled.is_(False))
        )
        or 0
    )


# --- sign-in sessions ----------------------------------------------------------------------


def start_session(
    user: User, *, db: Session, settings: Settings, client: str | None = None
) -> tuple[str, AuthSession]:
    """A new sign-in for ``user``: (the secret, shown once; its row)."""
    token = tokens.new_secret(tokens.SESSION_PREFIX)
    now = utcnow()
    s = AuthSession(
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
    s = db.get(AuthSession, session_id)
    if s is not None and s.ended_at is None:
        s.ended_at, s.end_reason = utcnow(), reason
        db.flush()


# --- API keys ------------------------------------------------------------------------------


def create_key(
    name: str, scopes: list[str], *, db: Session, created_by: int | None = None
) -> tuple[str, ApiKey]:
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
    key = ApiKey(
        name=name[:100],
        prefix=secret[: len(tokens.KEY_PREFIX) + 6],
        secret_sha256=tokens.digest(secret),
        scopes=sorted(set(scopes)),
        created_by=created_by,
    )
    db.add(key)
    db.flush()
    return secret, key


def get_key(key_id: int, *, db: Session) -> ApiKey:
    k = db.get(ApiKey, key_id)
    if k is None:
        raise not_found("API key", key_id)
    return k


def get_all_keys(*, db: Session, limit: int = 50, offset: int = 0) -> tuple[list[ApiKey], int]:
    total = db.scalar(select(func.count()).select_from(ApiKey)) or 0
    rows = db.scalars(select(ApiKey).order_by(ApiKey.id).limit(limit).offset(offset)).all()
    return list(rows), total


def revoke_key(key: ApiKey, *, db: Session) -> None:
    """Refused from the next request on; the row stays so the audit log can name it."""
    if key.revoked_at is None:
        key.revoked_at = utcnow()
        db.flush()


# --- patient access ------------------------------------------------------------------------


def grant(user: User, patient_id: int, *, db: Session, granted_by: int | None) -> bool:
    """Give ``user`` access to the patient; False when it already had it.

    409 when the user already sees another patient with the same code: codes are
    unique among the patients one user sees (ADR 0004).
    """
    if db.get(PatientAccess, {"user_id": user.id, "patient_id": patient_id}) is not None:
        return False
    code = db.scalar(select(Patient.code).where(Patient.id == patient_id))
    twin = db.scalar(
        select(Patient.id)
        .join(PatientAccess, PatientAccess.patient_id == Patient.id)
        .where(PatientAccess.user_id == user.id, Patient.code == code, Patient.id != patient_id)
        .limit(1)
    )
    if twin is not None:
        raise Conflict(
            f"{user.username} already sees patient {twin} with the code {code!r}; "
            "rename one of the two first",
            column="code",
        )
    db.add(PatientAccess(user_id=user.id, patient_id=patient_id, granted_by=granted_by))
    db.flush()
    return True


def revoke(user: User, patient_id: int, *, db: Session) -> bool:
    row = db.get(PatientAccess, {"user_id": user.id, "patient_id": patient_id})
    if row is None:
        return False
    db.delete(row)
    db.flush()
    return True


def patient_users(patient_id: int, *, db: Session) -> list[tuple[User, PatientAccess]]:
    return list(
        db.execute(
            select(User, PatientAccess)
            .join(PatientAccess, PatientAccess.user_id == User.id)
            .where(PatientAccess.patient_id == patient_id)
            .order_by(User.username)
        ).all()
    )  # type: ignore[arg-type]
