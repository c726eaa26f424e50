"""The static dashboard: frontend/ at content-hashed URLs; vendored libraries by their own hash.

URLs and caching:

- ``/`` is ``frontend/index.html`` with every ``/static/...`` reference rewritten to
  ``/static/<build>/...``, where ``<build>`` is a hash of the content of every file
  under ``frontend/``. It is sent with ``Cache-Control: no-cache`` and an ETag.
- ``/static/<build>/<path>`` serves a frontend file with ``Cache-Control: public,
  max-age=31536000, immutable``. ES modules import each other by relative paths
  (``./api.js``), which resolve under the same ``<build>`` prefix, so imports are
  cache-busted with no rewriting of JavaScript and no import map (which would be an
  inline script under the CSP). A request for another build's hash is a 404.
- ``/static/vendor/<name>`` in the index page (the vendored partial Plotly.js bundle,
  ``frontend/vendor/``, see its README) becomes ``/static/vendor/<hash>/<name>``, where
  ``<hash>`` is that file's own content hash: an edit of the dashboard's modules leaves
  the 1.2 MB library cached in the browser. It is served immutable, gzip-compressed once at
  level 9 per content (the GZip middleware skips answers that already carry a
  Content-Encoding); the first page load starts the compression in the background.

The manifest is recomputed when a file under ``frontend/`` changes (checked by size
and modification time on each page load), so editing the frontend needs no restart.
"""

from __future__ import annotations

import gzip
import hashlib
import re
import threading
from dataclasses import dataclass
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
VENDOR = "vendor/"
_STATIC_REF = re.compile(r"""(["'(])/static/(?!vendor/)""")
_VENDOR_REF = re.compile(r"""(["'(])/static/vendor/([\w.-]+)""")
_MODULEPRELOAD = "<!-- modulepreload -->"


def content_hash(body: bytes) -> str:
    return hashlib.sha256(body).hexdigest()[:16]


@dataclass(frozen=True)
class Build:
    """One snapshot of frontend/: its hash, its files and the rewritten index page.

    ``vendor``: ``name -> content hash`` of the files under ``frontend/vendor/``.
    """

    signature: tuple
    hash: str
    files: dict[str, bytes]
    vendor: dict[str, str]
    index: bytes
    etag: str


class Frontend:
    """Serves a frontend folder; see the module docstring for the URL scheme."""

    def __init__(self, root: Path):
        self.root = root
        self._build: Build | None = None
        self._lock = threading.Lock()
        self._gzipped: dict[str, bytes] = {}  # content hash -> level-9 gzip of a vendor file
        self._gzip_lock = threading.Lock()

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
            hashes = {name: hashlib.sha256(body).digest() for name, body in files.items()}
            digest = hashlib.sha256()
            for name in sorted(files):
                digest.update(name.encode() + b"\0" + hashes[name])
            build_hash = digest.hexdigest()[:16]
            vendor = {
                name.removeprefix(VENDOR): hashes[name].hex()[:16]
                for name in files
                if name.startswith(VENDOR)
            }
            index = self._rewrite_index(files.get("index.html", b""), build_hash, files, vendor)
            with self._gzip_lock:  # only the current contents stay compressed in memory
                keep = set(vendor.values())
                self._gzipped = {h: gz for h, gz in self._gzipped.items() if h in keep}
            self._build = Build(
                signature,
                build_hash,
                files,
                vendor,
                index,
                '"' + hashlib.sha256(index).hexdigest()[:20] + '"',
            )
            return self._build

    @staticmethod
    def _rewrite_index(
        raw: bytes, build_hash: str, files: dict[str, bytes], vendor: dict[str, str]
    ) -> bytes:
        text = raw.decode("utf-8")
        # A reference to a file not under frontend/vendor/ is left as it is (and answers 404).
        text = _VENDOR_REF.sub(
            lambda m: (
                f"{m.group(1)}/static/vendor/{vendor[m.group(2)]}/{m.group(2)}"
                if m.group(2) in vendor
                else m.group(0)
            ),
            text,
        )
        text = _STATIC_REF.sub(lambda m: f"{m.group(1)}/static/{build_hash}/", text)
        # Every module preloaded at once: no import waterfall on the first visit. Vendored
        # scripts are not: they load when a view first needs them.
        preload = "\n  ".join(
            f'<link rel="modulepreload" href="/static/{build_hash}/{name}">'
            for name in sorted(files)
            if name.endswith(".js") and not name.startswith(VENDOR)
        )
        return text.replace(_MODULEPRELOAD, preload).encode("utf-8")

    def gzipped(self, body: bytes, file_hash: str) -> bytes:
        """A vendor file compressed once per content (about 0.1 s for Plotly), then kept."""
        gz = self._gzipped.get(file_hash)
        if gz is None:
            with self._gzip_lock:
                gz = self._gzipped.get(file_hash)
                if gz is None:
                    gz = gzip.compress(body, 9, mtime=0)
                    self._gzipped[file_hash] = gz
        return gz

    def warm(self, build: Build) -> None:
        """Compress the vendor files in the background, so no visitor waits for it."""
        todo = [(n, h) for n, h in build.vendor.items() if h not in self._gzipped]
        if todo and not self._gzip_lock.locked():

            def run() -> None:
                for name, file_hash in todo:
                    self.gzipped(build.files[VENDOR + name], file_hash)

            threading.Thread(target=run, name="vendor-gzip", daemon=True).start()

    def router(self) -> APIRouter:
        """Routes for ``/`` and ``/static/...`` (kept out of the OpenAPI schema)."""
        r = APIRouter(include_in_schema=False)

        @r.api_route("/", methods=["GET", "HEAD"])
        def index(request: Request) -> Response:
            build = self.build()
            self.warm(build)
            headers = {"Cache-Control": "no-cache", "ETag": build.etag}
            if request.headers.get("if-none-match") == build.etag:
                return Response(status_code=304, headers=headers)
            return Response(build.index, media_type="text/html; charset=utf-8", headers=headers)

        @r.api_route("/static/vendor/{file_hash}/{name}", methods=["GET", "HEAD"])
        def vendor(file_hash: str, name: str, request: Request) -> Response:
            build = self.build()
            if build.vendor.get(name) != file_hash:
                raise not_found("static file", f"vendor/{file_hash}/{name}")
            body = build.files[VENDOR + name]
            media_type = CONTENT_TYPES[Path(name).suffix]
            headers = {"Cache-Control": IMMUTABLE, "Vary": "Accept-Encoding"}
            if "gzip" in request.headers.get("accept-encoding", ""):
                headers["Content-Encoding"] = "gzip"
                body = self.gzipped(body, file_hash)
            return Response(body, media_type=media_type, headers=headers)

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
