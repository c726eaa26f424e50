"""The one shape of exotune's pure ASGI middlewares: HTTP requests are theirs, the rest passes.

Pure ASGI (not Starlette's ``BaseHTTPMiddleware``) so that a streamed upload and its
answer are not buffered; each middleware writes ``http`` and leaves lifespan and
websocket scopes to the app untouched.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Receive, Scope, Send


class HttpMiddleware:
    """Calls ``http`` for HTTP scopes; every other scope goes to the app as it came."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        await self.http(scope, receive, send)

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        raise NotImplementedError
