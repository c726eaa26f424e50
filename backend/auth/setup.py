"""What ``create_app`` calls once: hooks, the first admin, audit middleware, headers, docs."""

from __future__ import annotations

from fastapi import FastAPI

from backend.auth import access, audit, bootstrap, web


def install_security(app: FastAPI) -> None:
    """Call after the routers are included and before the other middleware is added.

    The audit middleware then sits inside the request-id middleware (entries carry
    the request id), and the security headers wrap everything, 500s included.
    """
    settings, db = app.state.settings, app.state.db
    access.install()
    audit.install()
    app.state.secret_key = settings.resolved_secret_key()
    bootstrap.ensure_admin(db, settings)
    web.install_docs(app)
    app.add_middleware(audit.AuditMiddleware)
    web.wrap_outermost(app, hsts=settings.cookie_secure)
