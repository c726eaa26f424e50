"""Who is calling: a signed-in user (session cookie or bearer token) or an API key."""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterable
from dataclasses import dataclass, field

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.auth import tokens
from backend.auth.scopes import KEY_SCOPES, ROLE_SCOPES
from backend.db import ApiKeyRow, AuthSessionRow, UserRow, utcnow
from backend.settings import Settings

COOKIE = "exotune_session"
CSRF_HEADER = "X-CSRF-Token"
# Rows are touched at most this often: a write per request would serialise SQLite.
TOUCH_EVERY = dt.timedelta(seconds=30)


@dataclass(frozen=True)
class Principal:
    kind: str  # "user" | "key"
    id: int
    name: str
    scopes: frozenset[str]
    role: str | None = None  # users only
    session_id: int | None = None  # users only
    via: str = "bearer"  # "bearer" | "cookie" | "key"
    token: str | None = field(default=None, repr=False)  # the session secret (CSRF derivation)

    @property
    def actor(self) -> str:
        """``user:3`` / ``key:2``: how jobs, applied settings and the audit name the caller."""
        return f"{self.kind}:{self.id}"

    @property
    def sees_all_patients(self) -> bool:
        """Admins and API keys see every patient; clinicians and viewers their granted ones."""
        return self.kind == "key" or self.role == "admin"


def actor_names(actors: Iterable[str | None], *, db: Session) -> dict[str, str]:
    """Display names of actors (:attr:`Principal.actor`), in one query per kind.

    ``user:3`` -> the user's name, ``key:2`` -> "API key <name>"; deleted ones say so.
    Actors of another shape are left out (callers show them as they are).
    """
    ids: dict[str, set[int]] = {"user": set(), "key": set()}
    for a in actors:
        kind, _, ident = (a or "").partition(":")
        if kind in ids and ident.isdigit():
            ids[kind].add(int(ident))
    users: dict[int, str] = {}
    keys: dict[int, str] = {}
    if ids["user"]:
        users = dict(
            db.execute(
                select(UserRow.id, UserRow.username).where(UserRow.id.in_(ids["user"]))
            ).all()
        )
    if ids["key"]:
        keys = dict(
            db.execute(
                select(ApiKeyRow.id, ApiKeyRow.name).where(ApiKeyRow.id.in_(ids["key"]))
            ).all()
        )
    out = {}
    for uid in ids["user"]:
        out[f"user:{uid}"] = users.get(uid, f"a deleted user (id {uid})")
    for kid in ids["key"]:
        out[f"key:{kid}"] = f"API key {keys[kid]}" if kid in keys else f"a deleted API key ({kid})"
    return out


class AuthFailure(Exception):
    def __init__(self, message: str):
        super().__init__(message)
        self.message = message


def as_utc(t: dt.datetime) -> dt.datetime:
    """SQLite hands back naive datetimes; every stored time is UTC."""
    return t.replace(tzinfo=dt.UTC) if t.tzinfo is None else t


def session_expiry(s: AuthSessionRow, settings: Settings) -> dt.datetime:
    """When ``s`` ends if unused from now on: idle limit, capped by the absolute one."""
    idle = as_utc(s.last_seen_at) + dt.timedelta(minutes=settings.session_idle_minutes)
    return min(idle, as_utc(s.expires_at))


def user_principal(user: UserRow, s: AuthSessionRow, token: str, via: str) -> Principal:
    return Principal(
        kind="user",
        id=user.id,
        name=user.username,
        role=user.role,
        scopes=ROLE_SCOPES.get(user.role, frozenset()),
        session_id=s.id,
        via=via,
        token=token,
    )


def from_session_token(token: str, via: str, *, db: Session, settings: Settings) -> Principal:
    row = db.execute(
        select(AuthSessionRow, UserRow)
        .join(UserRow, UserRow.id == AuthSessionRow.user_id)
        .where(AuthSessionRow.token_sha256 == tokens.digest(token))
    ).first()
    if row is None:
        raise AuthFailure("the sign-in is not valid; sign in again")
    s, user = row
    now = utcnow()
    if s.ended_at is not None:
        raise AuthFailure("the sign-in has ended; sign in again")
    if user.disabled:
        s.ended_at, s.end_reason = now, "disabled"
        raise AuthFailure("the account is disabled")
    if now >= session_expiry(s, settings):
        s.ended_at, s.end_reason = now, "expired"
        raise AuthFailure("the sign-in expired after inactivity; sign in again")
    if now - as_utc(s.last_seen_at) > TOUCH_EVERY:
        s.last_seen_at = now
    return user_principal(user, s, token, via)


def from_api_key(secret: str, *, db: Session) -> Principal:
    key = db.scalar(select(ApiKeyRow).where(ApiKeyRow.secret_sha256 == tokens.digest(secret)))
    if key is None or key.revoked_at is not None:
        raise AuthFailure("the API key is not valid or has been revoked")
    now = utcnow()
    if key.last_used_at is None or now - as_utc(key.last_used_at) > TOUCH_EVERY:
        key.last_used_at = now
    return Principal(
        kind="key",
        id=key.id,
        name=key.name,
        scopes=frozenset(s for s in key.scopes if s in KEY_SCOPES),
        via="key",
    )


def credentials(headers: dict[str, str], cookies: dict[str, str]) -> tuple[str, str] | None:
    """(kind, secret) from a request: ``Authorization: Bearer``, ``X-API-Key`` or the cookie.

    An Authorization or X-API-Key header wins over the cookie, so a tool's call never
    rides on a browser's sign-in. A header that is present but malformed is an error,
    not a fall-back to the cookie.
    """
    auth = headers.get("authorization")
    if auth is not None:
        scheme, _, value = auth.partition(" ")
        value = value.strip()
        if scheme.lower() != "bearer" or not value:
            raise AuthFailure("the Authorization header must be 'Bearer <token or API key>'")
        return ("key" if value.startswith(tokens.KEY_PREFIX) else "bearer", value)
    key = headers.get("x-api-key")
    if key is not None:
        return ("key", key.strip())
    cookie = cookies.get(COOKIE)
    if cookie:
        return ("cookie", cookie)
    return None


def authenticate(kind: str, secret: str, *, db: Session, settings: Settings) -> Principal:
    if kind == "key":
        return from_api_key(secret, db=db)
    return from_session_token(secret, kind, db=db, settings=settings)
