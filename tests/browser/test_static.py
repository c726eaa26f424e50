"""Serving the frontend (no browser needed): hashed URLs, caching, compression, vendored Plotly."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

FRONTEND = Path(__file__).resolve().parents[2] / "frontend"


def asset_urls(html: str) -> list[str]:
    return re.findall(r'(?:href|src|content)="(/static/[^"]+)"', html)


def test_index_points_at_hashed_assets(client):
    r = client.get("/")
    assert r.status_code == 200
    assert r.headers["cache-control"] == "no-cache"
    assert r.headers["content-type"].startswith("text/html")
    urls = asset_urls(r.text)
    assert any(u.endswith("/js/main.js") for u in urls)
    build = {u.split("/")[2] for u in urls if "/vendor/" not in u}
    assert len(build) == 1 and re.fullmatch(r"[0-9a-f]{16}", build.pop())
    assert "/static/css/" not in r.text and "/static/js/" not in r.text  # all rewritten
    again = client.get("/", headers={"If-None-Match": r.headers["etag"]})
    assert again.status_code == 304


def test_assets_are_immutable_and_compressed(client):
    urls = asset_urls(client.get("/").text)
    for url in urls:
        if "/vendor/" in url:
            continue
        r = client.get(url, headers={"Accept-Encoding": "gzip"})
        assert r.status_code == 200, url
        assert r.headers["cache-control"] == "public, max-age=31536000, immutable"
        if len(r.content) > 1024:
            assert r.headers.get("content-encoding") == "gzip", url
    js = client.get(next(u for u in urls if u.endswith("/js/main.js")))
    assert js.headers["content-type"].startswith("text/javascript")
    # relative imports resolve under the same hashed prefix
    assert 'from "./api.js"' in js.text


def test_a_stale_or_unknown_path_is_404(client):
    build = asset_urls(client.get("/").text)[0].split("/")[2]
    assert client.get("/static/0123456789abcdef/js/main.js").status_code == 404
    assert client.get(f"/static/{build}/js/nothing.js").status_code == 404
    assert client.get(f"/static/{build}/../backend/app.py").status_code == 404
    assert client.get("/static/vendor/plotly-0.0.0.min.js").status_code == 404
    body = client.get(f"/static/{build}/js/nothing.js").json()
    assert body["errors"][0]["code"] == "not_found"


def pinned_plotly() -> tuple[str, str]:
    """(file name, sha256) of the vendored Plotly bundle, as recorded in its README."""
    readme = (FRONTEND / "vendor" / "README.md").read_text()
    name = re.search(r"- file: `(plotly-exotune-[\w.-]+\.min\.js)`", readme)
    sha = re.search(r"- sha256: `([0-9a-f]{64})`", readme)
    assert name and sha, "frontend/vendor/README.md records the file and its sha256"
    return name.group(1), sha.group(1)


def test_the_vendored_plotly_is_the_pinned_file():
    """The partial bundle built by tools/plotly-bundle, byte for byte, with its licence."""
    name, sha = pinned_plotly()
    body = (FRONTEND / "vendor" / name).read_bytes()
    assert hashlib.sha256(body).hexdigest() == sha, f"frontend/vendor/{name} is not the pinned file"
    version = re.fullmatch(r"plotly-exotune-(.+)\.min\.js", name).group(1)
    assert f"plotly.js (exotune partial: scatter - minified) v{version}".encode() in body[:200]
    assert "MIT License" in (FRONTEND / "vendor" / "LICENSE.plotly").read_text()
    assert f"plotly.js@{version}" in (FRONTEND / "vendor" / "README.md").read_text()
    # The recipe pins that version, and its lock file the sources it was built from.
    recipe = FRONTEND.parent / "tools" / "plotly-bundle"
    assert (
        json.loads((recipe / "package.json").read_text())["devDependencies"]["plotly.js"] == version
    )
    lock = json.loads((recipe / "package-lock.json").read_text())
    assert lock["packages"]["node_modules/plotly.js"]["version"] == version
    # Only that bundle of Plotly in the frontend, and index.html names it.
    assert sorted(p.name for p in FRONTEND.rglob("*plotly*.js")) == [name]
    assert f'content="/static/vendor/{name}"' in (FRONTEND / "index.html").read_text()


def test_plotly_is_served_by_its_content_hash_and_compressed(client):
    name, sha = pinned_plotly()
    html = client.get("/").text
    m = re.search(r'content="(/static/vendor/([0-9a-f]{16})/([\w.-]+))"', html)
    assert m, "the Plotly URL carries the file's content hash"
    assert m.group(3) == name and sha.startswith(m.group(2))
    assert not re.search(r'rel="modulepreload" href="[^"]*vendor', html)
    body = (FRONTEND / "vendor" / name).read_bytes()
    r = client.get(m.group(1), headers={"Accept-Encoding": "gzip"})
    assert r.status_code == 200
    assert r.headers["content-encoding"] == "gzip"
    assert r.headers["content-type"].startswith("text/javascript")
    assert r.headers["cache-control"] == "public, max-age=31536000, immutable"
    assert r.content == body  # httpx decodes the gzip
    assert int(r.headers["content-length"]) < len(body) / 2.5  # level 9: about 2.9x
    plain = client.get(m.group(1), headers={"Accept-Encoding": "identity"})
    assert plain.content == body and "content-encoding" not in plain.headers
    # Another content's hash, or a file that is not vendored: 404.
    assert client.get(f"/static/vendor/{'0' * 16}/{name}").status_code == 404
    assert client.get(f"/static/vendor/{m.group(2)}/plotly.min.js").status_code == 404


def test_the_hash_follows_the_content(tmp_path):
    from backend.static import Frontend

    (tmp_path / "js").mkdir()
    (tmp_path / "index.html").write_text(
        '<script type="module" src="/static/js/a.js"></script><!-- modulepreload -->'
    )
    (tmp_path / "js" / "a.js").write_text('import "./b.js";')
    (tmp_path / "js" / "b.js").write_text("export const x = 1;")
    f = Frontend(tmp_path)
    first = f.build()
    assert f.build() is first  # unchanged files: the same snapshot
    assert f'src="/static/{first.hash}/js/a.js"' in first.index.decode()
    assert f'<link rel="modulepreload" href="/static/{first.hash}/js/b.js">' in first.index.decode()
    (tmp_path / "js" / "b.js").write_text("export const x = 22;")  # an imported module changes
    assert f.build().hash != first.hash


def test_a_vendored_file_keeps_its_url_until_its_content_changes(tmp_path):
    from backend.static import Frontend

    (tmp_path / "js").mkdir()
    (tmp_path / "vendor").mkdir()
    (tmp_path / "index.html").write_text(
        '<meta name="lib" content="/static/vendor/lib-1.0.min.js"><!-- modulepreload -->'
    )
    (tmp_path / "js" / "a.js").write_text("export const a = 1;")
    (tmp_path / "vendor" / "lib-1.0.min.js").write_text("var lib = 1;")
    f = Frontend(tmp_path)

    def lib_url() -> str:
        return re.search(r'content="([^"]+)"', f.build().index.decode()).group(1)

    first = lib_url()
    assert (
        first == f"/static/vendor/{hashlib.sha256(b'var lib = 1;').hexdigest()[:16]}/lib-1.0.min.js"
    )
    assert 'modulepreload" href="/static/' in f.build().index.decode()
    assert not re.search(r'modulepreload" href="[^"]*vendor', f.build().index.decode())
    (tmp_path / "js" / "a.js").write_text("export const a = 2;")  # the app changes
    assert lib_url() == first
    (tmp_path / "vendor" / "lib-1.0.min.js").write_text("var lib = 22;")  # the library changes
    assert lib_url() != first


def test_no_inline_script_or_handlers_in_the_frontend():
    """The CSP allows script-src 'self' only: no inline scripts, handlers, eval or innerHTML."""
    html = (FRONTEND / "index.html").read_text()
    for tag in re.findall(r"<script\b[^>]*>(.*?)</script>", html, re.S):
        assert not tag.strip(), "inline script in index.html"
    assert not re.search(r"\son[a-z]+=", html)
    # The dashboard's own code; the vendored Plotly (pinned by its hash above) uses innerHTML
    # for its own markup but neither eval nor new Function, which the CSP would refuse.
    plotly = (FRONTEND / "vendor" / pinned_plotly()[0]).read_text()
    assert not re.search(r"\beval\(|new Function\(", plotly)
    for js in (FRONTEND / "js").rglob("*.js"):
        text = js.read_text()
        assert (
            "innerHTML" not in text and "outerHTML" not in text and "insertAdjacentHTML" not in text
        ), js
        assert not re.search(r"\beval\(|new Function\(", text), js


def test_the_page_is_served_under_a_strict_csp(client):
    """The dashboard is tested under the CSP the server sends: scripts from 'self' only."""
    csp = client.get("/").headers.get("content-security-policy", "")
    directives = dict((d.strip().split(" ", 1) + [""])[:2] for d in csp.split(";") if d.strip())
    assert directives.get("script-src", directives.get("default-src")) == "'self'"
    assert "unsafe-eval" not in csp and "unsafe-inline" not in directives.get("script-src", "")
