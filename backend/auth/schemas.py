"""Request and response shapes of sign-in, users, API keys and the audit log."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from backend.auth.scopes import KEY_SCOPES


def _utc(t: dt.datetime) -> dt.datetime:
    return t.replace(tzinfo=dt.UTC) if t.tzinfo is None else t


#: A UTC time (SQLite hands stored times back without their zone).
Utc = Annotated[dt.datetime, AfterValidator(_utc)]

Role = Literal["admin", "clinician", "viewer"]
KeyScope = Literal[KEY_SCOPES]  # type: ignore[valid-type]  # the one list, in backend.auth.scopes


class LoginRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    username: str = Field(min_length=1, max_length=100)
    password: str = Field(min_length=1, max_length=1024)


class LoginOut(BaseModel):
    access_token: str = Field(
        description="send as `Authorization: Bearer ...`; the cookie holds the same"
    )
    token_type: Literal["bearer"] = "bearer"
    expires_at: Utc = Field(description="when the sign-in ends if unused; each use extends it")
    csrf_token: str = Field(
        description="send as X-CSRF-Token with unsafe methods when using the cookie"
    )
    user: UserOut


class Me(BaseModel):
    kind: Literal["user", "key"]
    id: int
    name: str
    role: Role | None = None
    scopes: list[str]
    expires_at: Utc | None = None
    csrf_token: str | None = Field(None, description="only when signed in through the cookie")


class UserOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    username: str
    role: Role
    disabled: bool
    created_at: Utc
    password_changed_at: Utc


class UserCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    username: str = Field(min_length=1, max_length=64)
    password: str = Field(min_length=1, max_length=1024)
    role: Role


class UserUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    role: Role | None = None
    disabled: bool | None = None
    password: str | None = Field(None, min_length=1, max_length=1024)


class AccessOut(BaseModel):
    user_id: int
    username: str
    role: Role
    granted_by: int | None = Field(
        description="the admin who granted it; null: the user created the patient"
    )
    created_at: Utc


class AccessList(BaseModel):
    items: list[AccessOut]
    total: int


class ApiKeyCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=100)
    scopes: list[KeyScope] = Field(min_length=1, max_length=20)


class ApiKeyOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    prefix: str = Field(description="the key's first characters, to tell keys apart")
    scopes: list[str]
    created_by: int | None
    created_at: Utc
    last_used_at: Utc | None
    revoked_at: Utc | None


class ApiKeyCreated(ApiKeyOut):
    key: str = Field(
        description="the secret: shown only in this answer; exotune keeps only a digest"
    )


class AuditOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    at: Utc
    request_id: str | None
    actor_type: Literal["user", "key", "anonymous"]
    actor_id: int | None
    actor_name: str | None
    action: str
    method: str | None
    path: str | None
    resource: str | None
    patient_id: int | None
    patient_code: str | None
    status: int
    outcome: Literal["success", "denied", "failure", "throttled"]
    client: str | None


LoginOut.model_rebuild()
