"""Security headers on every response, and the API docs page served offline under the CSP.

FastAPI's own docs page loads Swagger UI from a CDN and starts it with an inline
script: neither works here (no internet; the CSP allows no inline script). The
page below loads Swagger UI from the installed ``swagger-ui-bundle-v2`` package
(the files of the npm package ``swagger-ui-dist``, same version) and starts it
from an external script.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
from typing import Any

from fastapi import FastAPI
from fastapi.responses import HTMLResponse, Response
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.asgi import HttpMiddleware
from backend.settings import Settings

CSP = "; ".join(
    [
        "default-src 'self'",
        "script-src 'self'",  # no 'unsafe-inline', no 'unsafe-eval'
        "style-src 'self' 'unsafe-inline'",  # Plotly and Swagger UI set inline styles
        "img-src 'self' data: blob:",
        "font-src 'self' data:",
        "connect-src 'self'",
        "worker-src 'self' blob:",
        "object-src 'none'",
        "base-uri 'none'",
        "form-action 'self'",
        "frame-ancestors 'none'",
    ]
)
HEADERS = [
    (b"content-security-policy", CSP.encode()),
    (b"x-frame-options", b"DENY"),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"cross-origin-resource-policy", b"same-origin"),
    (b"permissions-policy", b"camera=(), microphone=(), geolocation=(), usb=(), payment=()"),
]
HSTS = (b"strict-transport-security", b"max-age=31536000")


class SecurityHeaders(HttpMiddleware):
    """Adds the headers to every HTTP response, errors and 413s included.

    API answers are health data: ``Cache-Control: no-store`` unless the route set
    its own caching.
    """

    def __init__(self, app: ASGIApp, *, hsts: bool = False):
        super().__init__(app)
        self.hsts = hsts

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        api = scope.get("path", "").startswith("/api/v1/")

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                present = {k.lower() for k, _ in headers}
                headers += [(k, v) for k, v in HEADERS if k not in present]
                if self.hsts or scope.get("scheme") == "https":
                    headers.append(HSTS)
                if api and b"cache-control" not in present:
                    headers.append((b"cache-control", b"no-store"))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)


def proxy_options(settings: Settings) -> dict[str, Any]:
    """uvicorn's proxy-header options: ``X-Forwarded-*`` only from ``forwarded_allow_ips``.

    uvicorn believes those headers from 127.0.0.1 by default, so any local client
    could claim any address to the audit log and the sign-in throttle. Here they
    are ignored unless ``EXOTUNE_FORWARDED_ALLOW_IPS`` names the reverse proxy.
    """
    if not settings.forwarded_allow_ips:
        return {"proxy_headers": False}
    return {"proxy_headers": True, "forwarded_allow_ips": settings.forwarded_allow_ips}


def wrap_outermost(app: FastAPI, hsts: bool) -> None:
    """Put ``SecurityHeaders`` outside Starlette's error middleware, so 500s get them too."""
    build = app.build_middleware_stack

    def build_with_headers() -> ASGIApp:
        return SecurityHeaders(build(), hsts=hsts)

    app.build_middleware_stack = build_with_headers  # type: ignore[method-assign]


# --- the API docs page ---------------------------------------------------------------------

DOCS_INIT_JS = """\
// Starts Swagger UI (external script: the CSP forbids inline ones).
"use strict";
let csrf = null;
// Signed in through the dashboard (cookie)? Then unsafe methods need the CSRF token.
fetch("/api/v1/auth/me", { credentials: "same-origin" })
  .then((r) => (r.ok ? r.json() : null))
  .then((me) => { csrf = me && me.csrf_token; })
  .catch(() => {});
window.addEventListener("load", () => {
  window.ui = SwaggerUIBundle({
    url: "/api/v1/openapi.json",
    dom_id: "#swagger-ui",
    presets: [SwaggerUIBundle.presets.apis, SwaggerUIBundle.SwaggerUIStandalonePreset],
    layout: "BaseLayout",
    deepLinking: true,
    showExtensions: true,
    showCommonExtensions: true,
    requestInterceptor: (req) => {
      if (csrf && !req.headers["X-CSRF-Token"]) req.headers["X-CSRF-Token"] = csrf;
      return req;
    },
  });
});
"""


def swagger_version() -> str:
    try:
        return version("swagger-ui-bundle-v2")
    except PackageNotFoundError:  # pragma: no cover - the original package
        return version("swagger-ui-bundle")


def install_docs(app: FastAPI, path: str = "/api/docs") -> None:
    """``path``: the docs page; ``path/assets/<version>/``: Swagger UI; ``path/init.js``."""
    from swagger_ui_bundle import swagger_ui_path

    assets = f"{path}/assets/{swagger_version()}"
    page = f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>exotune API</title>
<link rel="stylesheet" href="{assets}/swagger-ui.css">
<link rel="icon" type="image/png" href="{assets}/favicon-32x32.png">
</head>
<body>
<div id="swagger-ui"></div>
<script src="{assets}/swagger-ui-bundle.js"></script>
<script src="{assets}/swagger-ui-standalone-preset.js"></script>
<script src="{path}/init.js"></script>
</body>
</html>
"""

    @app.get(path, include_in_schema=False)
    def docs_page() -> HTMLResponse:
        return HTMLResponse(page, headers={"Cache-Control": "no-cache"})

    @app.get(f"{path}/init.js", include_in_schema=False)
    def docs_init() -> Response:
        return Response(
            DOCS_INIT_JS,
            media_type="text/javascript; charset=utf-8",
            headers={"Cache-Control": "no-cache"},
        )

    app.mount(assets, StaticFiles(directory=str(swagger_ui_path)), name="swagger-ui")
