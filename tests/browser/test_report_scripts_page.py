"""The HTML report of a patient coded in CJK: Chromium draws the code with the served font.

This machine's Chromium has no CJK font of its own (Debian's fonts-dejavu only), so
without the report's ``@font-face`` the code would be boxes (ADR 0016).
"""

from __future__ import annotations

import pytest

from tests.browser.conftest import sign_in

pytestmark = pytest.mark.browser

CODE = "患者-测试-002"

CREATE = """async (code) => {
  const r = await fetch('/api/v1/patients', {
    method: 'POST',
    headers: {'Content-Type': 'application/json',
              'X-CSRF-Token': sessionStorage.getItem('exotune.csrf')},
    body: JSON.stringify({code}),
  });
  return [r.status, (await r.json()).id];
}"""


def test_the_report_page_draws_a_cjk_code_with_the_served_font(page, server):
    sign_in(page, server)
    p = page.page
    status, pid = p.evaluate(CREATE, CODE)
    assert status == 201, status
    fonts_fetched: list[str] = []
    p.on("response", lambda r: "/report/fonts/" in r.url and fonts_fetched.append(r.url))
    p.goto(f"{server.base}/api/v1/patients/{pid}/report?format=html")
    p.wait_for_load_state("load")
    sub = p.locator("p.sub").first
    assert sub.inner_text().startswith(f"Patient {CODE}")
    statuses = p.evaluate(
        """async () => {
          await document.fonts.load("14px 'exotune CJK'", '患者');
          return [...document.fonts]
            .filter((f) => f.family.replace(/['"]/g, '') === 'exotune CJK')
            .map((f) => f.status);
        }"""
    )
    assert statuses == ["loaded"], statuses
    assert any(u.endswith("/DroidSansFallbackFull.ttf") for u in fonts_fetched), fonts_fetched
