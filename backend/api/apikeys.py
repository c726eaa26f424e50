"""API keys for clinic tools (admins only: scope ``keys:admin``)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response, status

from backend.api.deps import IdPath, PageDep, SessionDep
from backend.api.responses import errors
from backend.auth import service
from backend.auth.schemas import ApiKeyCreate, ApiKeyCreated, ApiKeyOut
from backend.schemas import Page

router = APIRouter(prefix="/api-keys", tags=["api-keys"])


@router.post(
    "", status_code=status.HTTP_201_CREATED, response_model=ApiKeyCreated, responses=errors(422)
)
def create_key(body: ApiKeyCreate, request: Request, db: SessionDep) -> ApiKeyCreated:
    """Create a key with scopes; its secret is in this answer only."""
    p = request.state.principal
    secret, key = service.create_key(
        body.name, list(body.scopes), db=db, created_by=p.id if p.kind == "user" else None
    )
    return ApiKeyCreated(**ApiKeyOut.model_validate(key).model_dump(), key=secret)


@router.get("", response_model=Page[ApiKeyOut], responses=errors(422))
def list_keys(db: SessionDep, page: PageDep) -> Page[ApiKeyOut]:
    """List the keys, revoked ones included, never their secrets."""
    rows, total = service.get_all_keys(db=db, limit=page.limit, offset=page.offset)
    return Page(items=[ApiKeyOut.model_validate(k) for k in rows], total=total)


@router.delete("/{key_id}", status_code=status.HTTP_204_NO_CONTENT, responses=errors(404, 422))
def revoke_key(key_id: IdPath, db: SessionDep) -> Response:
    """Revoke a key: refused from the next request on."""
    service.revoke_key(service.get_key(key_id, db=db), db=db)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
