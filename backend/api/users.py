"""Users and patient-access grants (admins only: scope ``users:admin``)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Request, Response, status

from backend.api.deps import IdPath, PageDep, PatientDep, SessionDep
from backend.api.responses import errors
from backend.auth import service
from backend.auth.schemas import AccessList, AccessOut, UserCreate, UserOut, UserUpdate
from backend.db import UserRow
from backend.errors import ApiError
from backend.schemas import Page

router = APIRouter(tags=["users"])


def valid_user(user_id: IdPath, db: SessionDep) -> UserRow:
    return service.get_user(user_id, db=db)


UserDep = Annotated[UserRow, Depends(valid_user)]


@router.get("/users", response_model=Page[UserOut], responses=errors(422))
def list_users(db: SessionDep, page: PageDep) -> Page[UserOut]:
    """List the users (never their password hashes)."""
    rows, total = service.get_all_users(db=db, limit=page.limit, offset=page.offset)
    return Page(items=[UserOut.model_validate(u) for u in rows], total=total)


@router.post(
    "/users",
    status_code=status.HTTP_201_CREATED,
    response_model=UserOut,
    responses=errors(409, 422),
)
def create_user(body: UserCreate, db: SessionDep) -> UserOut:
    """Create a user with a role: admin, clinician or viewer."""
    return UserOut.model_validate(
        service.create_user(body.username, body.password, body.role, db=db)
    )


@router.get("/users/{user_id}", response_model=UserOut, responses=errors(404, 422))
def get_user(user: UserDep) -> UserOut:
    """Read one user."""
    return UserOut.model_validate(user)


@router.patch("/users/{user_id}", response_model=UserOut, responses=errors(404, 409, 422))
def update_user(user: UserDep, body: UserUpdate, request: Request, db: SessionDep) -> UserOut:
    """Change a user's role, disable or enable them, or set a new password (ends their sign-ins)."""
    me = request.state.principal
    is_me = me.kind == "user" and me.id == user.id
    fields = body.model_fields_set
    if is_me and (
        ("disabled" in fields and body.disabled) or ("role" in fields and body.role != user.role)
    ):
        raise ApiError(409, "conflict", "you cannot disable yourself or change your own role")
    demoted = ("role" in fields and body.role not in (None, "admin")) or (
        "disabled" in fields and body.disabled
    )
    if user.role == "admin" and not user.disabled and demoted and service.active_admins(db=db) <= 1:
        raise ApiError(409, "conflict", "this is the last active admin")
    if "role" in fields and body.role is not None:
        service.set_role(user, body.role, db=db)
    if "disabled" in fields and body.disabled is not None:
        service.set_disabled(user, body.disabled, db=db)
    if "password" in fields and body.password is not None:
        service.set_password(
            user, body.password, db=db, keep_session=me.session_id if is_me else None
        )
    return UserOut.model_validate(user)


@router.get("/patients/{patient_id}/access", response_model=AccessList, responses=errors(404, 422))
def list_access(patient: PatientDep, db: SessionDep) -> AccessList:
    """The clinicians and viewers who may see this patient (admins and API keys see all)."""
    rows = service.patient_users(patient.id, db=db)
    items = [
        AccessOut(
            user_id=u.id,
            username=u.username,
            role=u.role,  # type: ignore[arg-type]
            granted_by=a.granted_by,
            created_at=a.created_at,
        )
        for u, a in rows
    ]
    return AccessList(items=items, total=len(items))


@router.post(
    "/patients/{patient_id}/access/{user_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    responses=errors(404, 409, 422),
)
def grant_access(patient: PatientDep, user: UserDep, request: Request, db: SessionDep) -> Response:
    """Let a clinician or viewer see this patient."""
    service.grant(user, patient.id, db=db, granted_by=request.state.principal.id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.delete(
    "/patients/{patient_id}/access/{user_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    responses=errors(404, 422),
)
def revoke_access(patient: PatientDep, user: UserDep, db: SessionDep) -> Response:
    """Take away a user's access to this patient (from the next request on)."""
    service.revoke(user, patient.id, db=db)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
