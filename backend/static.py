"""The static dashboard: frontend/ at content-hashed URLs, and Plotly.js from the installed package.

URLs and caching:

- ``/`` is ``frontend/index.html`` with every ``/static/...`` reference rewritten to
  ``/static/<build>/...``, where ``<build>`` is a hash of the content of every file
  under ``frontend/``. It is sent with ``Cache-Control: no-cache`` and an ETag.
- ``/static/<build>/<path>`` serves a frontend file with ``Cache-Control: public,
  max-age=31536000, immutable``. ES modules import each other by relative paths
  (``./api.js``), which resolve under the same ``<build>`` prefix, so imports are
  cache-busted with no rewriting of JavaScript and no import map (which would be an
  inline script under the CSP). A request for another build's hash is a 404.
- ``/static/vendor/plotly-<version>.min.js`` serves ``plotly/package_data/plotly.min.js``
  of the installed ``plotly`` package, gzip-compressed once at level 9 (the GZip
  middleware skips answers that already carry a Content-Encoding).

The manifest is recomputed when a file under ``frontend/`` changes (checked by size
and modification time on each page load), so editing the frontend needs no restart.
"""

from __future__ import annotations

import gzip
import hashlib
import re
import threading
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import Response

from backend.errors import not_found

IMMUTABLE = "public, max-age=31536000, immutable"
CONTENT_TYPES = {
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".html": "text/html; charset=utf-8",
    ".svg": "image/svg+xml",
    ".png": "image/png",
    ".ico": "image/x-icon",
    ".json": "application/json",
    ".woff2": "font/woff2",
    ".txt": "text/plain; charset=utf-8",
}
PLOTLY_PLACEHOLDER = "/static/vendor/plotly.min.js"
_STATIC_REF = re.compile(r"""(["'(])/static/(?!vendor/)""")
_MODULEPRELOAD = "<!-- modulepreload -->"


@dataclass(frozen=True)
class Build:
    """One snapshot of frontend/: its hash, its files and the rewritten index page."""

    signature: tuple
    hash: str
    files: dict[str, bytes]
    index: bytes
    etag: str


class Frontend:
    """Serves a frontend folder; see the module docstring for the URL scheme."""

    def __init__(self, root: Path):
        self.root = root
        self._build: Build | None = None
        self._lock = threading.Lock()
        self.plotly = Plotly()

    def _paths(self) -> list[Path]:
        return sorted(
            p
            for p in self.root.rglob("*")
            if p.is_file()
            and not any(part.startswith(".") for part in p.relative_to(self.root).parts)
            and p.suffix in CONTENT_TYPES
        )

    def build(self) -> Build:
        """The current snapshot, rebuilt when a file was added, removed or changed."""
        paths = self._paths()
        signature = tuple((str(p), p.stat().st_size, p.stat().st_mtime_ns) for p in paths)
        current = self._build
        if current is not None and current.signature == signature:
            return current
        with self._lock:
            files = {p.relative_to(self.root).as_posix(): p.read_bytes() for p in paths}
            digest = hashlib.sha256()
            for name in sorted(files):
                digest.update(name.encode() + b"\0" + hashlib.sha256(files[name]).digest())
            build_hash = digest.hexdigest()[:16]
            index = self._rewrite_index(files.get("index.html", b""), build_hash, files)
            self._build = Build(
                signature,
                build_hash,
                files,
                index,
                '"' + hashlib.sha256(index).hexdigest()[:20] + '"',
            )
            return self._build

    def _rewrite_index(self, raw: bytes, build_hash: str, files: dict[str, bytes]) -> bytes:
        text = raw.decode("utf-8")
        text = text.replace(PLOTLY_PLACEHOLDER, self.plotly.url)
        text = _STATIC_REF.sub(lambda m: f"{m.group(1)}/static/{build_hash}/", text)
        # Every module preloaded at once: no import waterfall on the first visit.
        preload = "\n  ".join(
            f'<link rel="modulepreload" href="/static/{build_hash}/{name}">'
            for name in sorted(files)
            if name.endswith(".js") and not name.startswith("vendor/")
        )
        return text.replace(_MODULEPRELOAD, preload).encode("utf-8")

    def router(self) -> APIRouter:
        """Routes for ``/`` and ``/static/...`` (kept out of the OpenAPI schema)."""
        r = APIRouter(include_in_schema=False)

        @r.api_route("/", methods=["GET", "HEAD"])
        def index(request: Request) -> Response:
            build = self.build()
            self.plotly.warm()
            headers = {"Cache-Control": "no-cache", "ETag": build.etag}
            if request.headers.get("if-none-match") == build.etag:
                return Response(status_code=304, headers=headers)
            return Response(build.index, media_type="text/html; charset=utf-8", headers=headers)

        @r.api_route("/static/vendor/{name}", methods=["GET", "HEAD"])
        def vendor(name: str, request: Request) -> Response:
            if name != self.plotly.file_name:
                raise not_found("static file", name)
            return self.plotly.response(request)

        @r.api_route("/static/{build_hash}/{path:path}", methods=["GET", "HEAD"])
        def asset(build_hash: str, path: str) -> Response:
            build = self.build()
            body = build.files.get(path)
            if build_hash != build.hash or body is None:
                raise not_found("static file", f"{build_hash}/{path}")
            return Response(
                body,
                media_type=CONTENT_TYPES[Path(path).suffix],
                headers={"Cache-Control": IMMUTABLE},
            )

        return r


class Plotly:
    """plotly.min.js of the installed ``plotly`` package, with its version in the URL."""

    def __init__(self) -> None:
        self.path = Path(str(resources.files("plotly") / "package_data" / "plotly.min.js"))
        with self.path.open("rb") as f:
            head = f.read(512).decode("latin-1")
        m = re.search(r"plotly\.js v(\d+\.\d+\.\d+[\w.-]*)", head)
        if m:
            self.version = m.group(1)
        else:  # no banner: the content hash stands in for the version
            self.version = hashlib.sha256(self.path.read_bytes()).hexdigest()[:12]
        self.file_name = f"plotly-{self.version}.min.js"
        self.url = f"/static/vendor/{self.file_name}"
        self._gz: bytes | None = None
        self._lock = threading.Lock()

    def gzipped(self) -> bytes:
        """The bundle compressed once (about 0.3 s), then kept in memory (1.5 of 4.8 MB)."""
        if self._gz is None:
            with self._lock:
                if self._gz is None:
                    self._gz = gzip.compress(self.path.read_bytes(), 9, mtime=0)
        return self._gz

    def warm(self) -> None:
        """Compress in the background, so the first dashboard visit does not wait for it."""
        if self._gz is None and not self._lock.locked():
            threading.Thread(target=self.gzipped, name="plotly-gzip", daemon=True).start()

    def response(self, request: Request) -> Response:
        headers = {"Cache-Control": IMMUTABLE, "Vary": "Accept-Encoding"}
        if "gzip" in request.headers.get("accept-encoding", ""):
            headers["Content-Encoding"] = "gzip"
            return Response(self.gzipped(), media_type=CONTENT_TYPES[".js"], headers=headers)
        return Response(self.path.read_bytes(), media_type=CONTENT_TYPES[".js"], headers=headers)
