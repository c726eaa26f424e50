"""Sign-in: login (public), logout, who am I."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, Response, status

from backend import writable
from backend.api.deps import UNWRITABLE, SessionDep, SettingsDep
from backend.api.responses import errors
from backend.auth import passwords, service, throttle, tokens
from backend.auth.audit import STATE_KEY, AuditContext
from backend.auth.guard import WWW_AUTHENTICATE, client_of, server_secret, unauthorized
from backend.auth.principal import COOKIE, Principal, session_expiry
from backend.auth.schemas import LoginOut, LoginRequest, Me, UserOut
from backend.db import AuthSessionRow
from backend.errors import ApiError, ErrorResponse

#: Public: included without the guard (only this route and health are).
public_router = APIRouter(prefix="/auth", tags=["auth"])
router = APIRouter(prefix="/auth", tags=["auth"])


@public_router.post(
    "/login",
    response_model=LoginOut,
    responses={
        401: {"model": ErrorResponse, "description": "Wrong user name or password"},
        429: {
            "model": ErrorResponse,
            "description": "Too many failed sign-ins: wait Retry-After s",
        },
        **errors(422),
        503: {"model": ErrorResponse, "description": UNWRITABLE},
    },
)
def login(
    body: LoginRequest, request: Request, response: Response, db: SessionDep, settings: SettingsDep
) -> LoginOut:
    """Sign in: sets the session cookie and returns the same secret as a bearer token."""
    name = service.normalize_username(body.username)[:100]
    client = client_of(request)
    ctx = AuditContext(
        action="login", method="POST", path=request.url.path, actor_name=name, client=client
    )
    setattr(request.state, STATE_KEY, ctx)
    why = request.app.state.write_health.reason()
    if why:  # a sign-in is stored (its token, the attempt): nothing to check the password for
        raise ApiError(503, "database_unwritable", f"{writable.message(why)}; cannot sign in")
    wait, release = throttle.reserve(name, client, db=db)  # counted before the check
    ctx.after_write.append(release)
    if wait:
        ctx.outcome = "throttled"
        raise HTTPException(
            429,
            detail=f"too many failed sign-ins; try again in {wait} s",
            headers={"Retry-After": str(wait)},
        )
    user = service.get_user_by_name(name, db=db)
    # nothing written yet: the pooled connection goes back for the argon2 check's time, so
    # that a burst of sign-ins does not hold the pool while hashing
    db.commit()
    ok = passwords.verify_password(user.password_hash if user else None, body.password)
    if user is None or not ok or user.disabled:
        ctx.outcome = "failure"
        raise HTTPException(401, detail="wrong user name or password", headers=WWW_AUTHENTICATE)
    if passwords.needs_rehash(user.password_hash):
        user.password_hash = passwords.hash_password(body.password)
    ctx.actor_type, ctx.actor_id, ctx.actor_name = "user", user.id, user.username
    ctx.outcome = "success"
    token, s = service.start_session(user, db=db, settings=settings, client=client)
    response.set_cookie(
        COOKIE,
        token,
        httponly=True,
        samesite="strict",
        secure=settings.cookie_secure or request.url.scheme == "https",
        path="/",
    )
    return LoginOut(
        access_token=token,
        expires_at=session_expiry(s, settings),
        csrf_token=tokens.csrf_token(server_secret(request), token),
        user=UserOut.model_validate(user),
    )


def _principal(request: Request) -> Principal:
    p = getattr(request.state, "principal", None)
    if p is None:  # the guard guarantees one; refuse rather than assume
        raise unauthorized("not signed in")
    return p


@router.post("/logout", status_code=status.HTTP_204_NO_CONTENT)
def logout(request: Request, db: SessionDep) -> Response:
    """End this sign-in (its token and cookie stop working at once); nothing to do for a key."""
    p = _principal(request)
    if p.session_id is not None:
        service.end_session(p.session_id, "logout", db=db)
    response = Response(status_code=status.HTTP_204_NO_CONTENT)
    response.delete_cookie(COOKIE, path="/", httponly=True, samesite="strict")
    return response


@router.get("/me", response_model=Me)
def me(request: Request, db: SessionDep, settings: SettingsDep) -> Me:
    """Who is calling: user or key, role, scopes; for the cookie, also its CSRF token."""
    p = _principal(request)
    expires = None
    if p.session_id is not None:
        s = db.get(AuthSessionRow, p.session_id)
        expires = session_expiry(s, settings) if s is not None else None
    return Me(
        kind=p.kind,  # type: ignore[arg-type]
        id=p.id,
        name=p.name,
        role=p.role,  # type: ignore[arg-type]
        scopes=sorted(p.scopes),
        expires_at=expires,
        csrf_token=tokens.csrf_token(server_secret(request), p.token)
        if p.via == "cookie" and p.token
        else None,
    )
