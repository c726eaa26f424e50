"""Serving the frontend (no browser needed): hashed URLs, caching, compression, Plotly."""

from __future__ import annotations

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


def test_plotly_from_the_installed_package_with_its_version(client):
    import plotly

    html = client.get("/").text
    m = re.search(r'content="(/static/vendor/plotly-([\w.-]+)\.min\.js)"', html)
    assert m, "the Plotly URL names its version"
    path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    assert f"plotly.js v{m.group(2)}" in path.read_text(errors="replace")[:400]
    r = client.get(m.group(1), headers={"Accept-Encoding": "gzip"})
    assert r.status_code == 200
    assert r.headers["content-encoding"] == "gzip"
    assert r.headers["cache-control"] == "public, max-age=31536000, immutable"
    assert r.content == path.read_bytes()  # httpx decodes the gzip
    assert int(r.headers["content-length"]) < path.stat().st_size / 2.5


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


def test_no_inline_script_or_handlers_in_the_frontend():
    """The CSP allows script-src 'self' only: no inline scripts, handlers, eval or innerHTML."""
    html = (FRONTEND / "index.html").read_text()
    for tag in re.findall(r"<script\b[^>]*>(.*?)</script>", html, re.S):
        assert not tag.strip(), "inline script in index.html"
    assert not re.search(r"\son[a-z]+=", html)
    for js in FRONTEND.rglob("*.js"):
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
