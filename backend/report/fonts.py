"""The report's fonts, embedded in every PDF, and text made ready for them (ADR 0016).

ReportLab's standard fonts (Helvetica) know only WinAnsi: a patient code such as
``患者-测试-001`` or a Cyrillic or Arabic task label came out as boxes. The report
embeds two TrueType fonts shipped in ``backend/report/fonts/`` with their licences:

- DejaVu Sans (regular and bold): Latin, Greek, Cyrillic, Arabic, Hebrew,
  Armenian, Georgian and the symbols the report uses;
- Droid Sans Fallback: CJK (Han, kana, hangul), for what DejaVu Sans lacks.

:func:`runs` cuts a text into runs by the first of these fonts that has each
character's glyph (a combining mark stays with its base). :func:`markup` gives a
platypus ``Paragraph`` those runs as ``<font>`` tags; ``figures._text`` draws one
``String`` per run.

Right-to-left text (Arabic, Hebrew) is put into display order first
(:func:`visual`): Arabic letters take their joined forms (``arabic_reshaper``:
presentation forms, which DejaVu Sans has) and each line is reordered by the
Unicode bidirectional algorithm (``python-bidi``); ReportLab then draws left to
right. A label or code set among other words is a bidi isolate (:func:`isolate`).
A paragraph that wraps inside a right-to-left run keeps the run's order per line
of the whole text, not per wrapped line: labels and codes are short.

The HTML page gets the same files as ``@font-face`` rules (:func:`font_faces`,
served by ``GET /api/v1/report/fonts/{name}``). ReportLab is imported on first use.
"""

from __future__ import annotations

import unicodedata
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Literal
from xml.sax.saxutils import escape

if TYPE_CHECKING:
    from reportlab.pdfbase.ttfonts import TTFont

DIR = Path(__file__).with_name("fonts")
#: The font files, also served to the HTML page (``GET /report/fonts/{name}``).
FontFile = Literal["DejaVuSans.ttf", "DejaVuSans-Bold.ttf", "DroidSansFallbackFull.ttf"]
#: The registered names: the main font, its bold, and the CJK fallback (no bold of its own).
FONT = "DejaVuSans"
BOLD = "DejaVuSans-Bold"
CJK = "DroidSansFallback"
_FILES: dict[str, FontFile] = {
    FONT: "DejaVuSans.ttf",
    BOLD: "DejaVuSans-Bold.ttf",
    CJK: "DroidSansFallbackFull.ttf",
}
#: The font families the HTML page's figures ask the browser for, in the same order; the
#: last two are the served files (:func:`font_faces`), for a browser without such fonts.
CSS_FAMILIES = (
    "'DejaVu Sans', 'Noto Sans', Helvetica, Arial, 'Noto Sans CJK SC', 'Droid Sans Fallback', "
    "'WenQuanYi Micro Hei', 'Microsoft YaHei', 'PingFang SC', 'exotune sans', 'exotune CJK', "
    "sans-serif"
)
#: What the CJK font is for: a browser fetches it only for a page with such a character.
_CJK_RANGE = "U+2E80-33FF, U+3400-9FFF, U+AC00-D7AF, U+F900-FAFF, U+FE30-FE4F, U+FF00-FFEF"


def font_faces(url: Callable[[FontFile], str]) -> str:
    """``@font-face`` rules for the served fonts at ``url(file)``: the HTML page shows
    every script the PDF does even where the browser's machine has no such font."""
    faces = [
        ("exotune sans", _FILES[FONT], "400", ""),
        ("exotune sans", _FILES[BOLD], "700", ""),
        ("exotune CJK", _FILES[CJK], "400 700", f" unicode-range: {_CJK_RANGE};"),
    ]
    return "\n".join(
        f"@font-face {{ font-family: '{family}'; src: url('{url(file)}') format('truetype'); "
        f"font-weight: {weight}; font-display: swap;{extra} }}"
        for family, file, weight, extra in faces
    )


@cache
def _font(name: str) -> TTFont:
    from reportlab.pdfbase import pdfmetrics
    from reportlab.pdfbase.ttfonts import TTFont

    font = TTFont(name, str(DIR / _FILES[name]))
    pdfmetrics.registerFont(font)
    return font


def register() -> None:
    """Register DejaVu Sans and its bold with ReportLab (once per process).

    The CJK font (4 MB, about 0.4 s to read) is registered on the first character
    DejaVu Sans lacks: a report without one never reads it.
    """
    _font(FONT)
    _font(BOLD)


@cache
def _cmap(name: str) -> frozenset[int]:
    return frozenset(_font(name).face.charToGlyph)


def has_glyph(name: str, ch: str) -> bool:
    """Whether the registered font ``name`` has a glyph for the character ``ch``."""
    return ord(ch) in _cmap(name)


def missing(text: str) -> list[str]:
    """The characters of ``text`` that no report font can draw (spaces aside)."""
    return [
        ch for ch in text if not ch.isspace() and not any(has_glyph(f, ch) for f in (FONT, CJK))
    ]


def _font_for(ch: str, base: str) -> str:
    if has_glyph(base, ch) or not has_glyph(CJK, ch):
        return base
    return CJK


def runs(text: str, base: str = FONT) -> list[tuple[str, str]]:
    """``text`` as (font name, piece) runs: ``base`` wherever it has the glyph, else the CJK font.

    A character neither has stays with ``base`` (its box shows what is missing).
    Combining marks and spaces join the run before them.
    """
    out: list[tuple[str, str]] = []
    for ch in text:
        font = _font_for(ch, base)
        if out and (font == out[-1][0] or unicodedata.combining(ch) or ch == " "):
            out[-1] = (out[-1][0], out[-1][1] + ch)
        else:
            out.append((font, ch))
    return out


def _rtl(text: str) -> bool:
    return any(unicodedata.bidirectional(ch) in ("R", "AL") for ch in text)


_FSI, _PDI = "\u2068", "\u2069"
_ISOLATES = dict.fromkeys(map(ord, "\u2066\u2067\u2068\u2069"))


def isolate(text: str) -> str:
    """``text`` as a bidi isolate (FSI ... PDI, UAX #9) when it holds right-to-left letters.

    Wraps a label or code set among other words: an Arabic task label then cannot
    pull the date after it into its run. :func:`visual` drops the marks after use;
    the HTML page keeps them (browsers honour them, they show nothing).
    """
    return f"{_FSI}{text}{_PDI}" if _rtl(text) else text


def visual(text: str) -> str:
    """``text`` in display order for a left-to-right drawing: Arabic joined, each line reordered.

    Text without right-to-left characters is returned as it is.
    """
    if not _rtl(text):
        return text
    import arabic_reshaper
    from bidi import get_display

    lines = (get_display(arabic_reshaper.reshape(line)) for line in text.split("\n"))
    return "\n".join(lines).translate(_ISOLATES)


def markup(text: str, base: str = FONT) -> str:
    """Paragraph markup for plain ``text``: escaped, in display order, CJK runs in their font."""
    return "".join(
        escape(piece) if font == base else f'<font face="{font}">{escape(piece)}</font>'
        for font, piece in runs(visual(text), base)
    )


def width(text: str, base: str, size: float) -> float:
    """The width of ``text`` drawn in runs from ``base`` at ``size`` points."""
    from reportlab.pdfbase import pdfmetrics

    return sum(pdfmetrics.stringWidth(p, f, size) for f, p in runs(visual(text), base))
