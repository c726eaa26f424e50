"""The fitting report as a PDF: one A4 page per task, laid out with ReportLab's platypus."""

from __future__ import annotations

import io
from typing import Any

from reportlab.lib import colors
from reportlab.lib.enums import TA_LEFT
from reportlab.lib.pagesizes import A4
from reportlab.lib.styles import ParagraphStyle
from reportlab.lib.units import mm
from reportlab.platypus import (
    KeepInFrame,
    PageBreak,
    Paragraph,
    SimpleDocTemplate,
    Spacer,
    Table,
    TableStyle,
)
from reportlab.platypus.flowables import Flowable

from backend.report import content, figures, fonts
from backend.report.collect import Report, TaskReport

MARGIN = 14 * mm
FOOTER = 9 * mm
INK = colors.HexColor("#1f2328")
MUTED = colors.HexColor("#59636e")
LINE = colors.HexColor("#d0d7de")
ACCENT = colors.HexColor("#e8f1fb")

fonts.register()
_BASE = ParagraphStyle("base", fontName=fonts.FONT, fontSize=8, leading=10, textColor=INK)
STYLES = {
    "title": ParagraphStyle("title", _BASE, fontName=fonts.BOLD, fontSize=14, leading=17),
    "sub": ParagraphStyle("sub", _BASE, textColor=MUTED, fontSize=8.5, leading=11),
    "h2": ParagraphStyle(
        "h2",
        _BASE,
        fontName=fonts.BOLD,
        fontSize=9.5,
        leading=12,
        spaceBefore=5,
        spaceAfter=2,
    ),
    "head": ParagraphStyle("head", _BASE, fontName=fonts.BOLD, fontSize=12, leading=15),
    "body": _BASE,
    "small": ParagraphStyle("small", _BASE, fontSize=7, leading=8.6, textColor=MUTED),
    "cell": ParagraphStyle("cell", _BASE, fontSize=7.5, leading=9, alignment=TA_LEFT),
}


def _p(text: str, style: str = "body") -> Paragraph:
    """Plain ``text`` as a paragraph: every script in a font that has it (``fonts.markup``)."""
    s = STYLES[style]
    return Paragraph(fonts.markup(text, s.fontName), s)


def _two_columns(left: Any, right: Any, half: float) -> Table:
    """``left`` and ``right`` side by side, each in a column ``half`` wide (and 4 pt apart)."""
    cols = Table([[left, right]], colWidths=[half + 4, half + 4], hAlign="LEFT")
    cols.setStyle(
        _style([("LEFTPADDING", (0, 0), (-1, -1), 0), ("VALIGN", (0, 0), (-1, -1), "TOP")])
    )
    return cols


def _style(commands: list[tuple[Any, ...]]) -> TableStyle:
    """A table style whose cells default to the report's font (a table's own is Helvetica)."""
    return TableStyle([("FONT", (0, 0), (-1, -1), fonts.FONT), *commands])


def _table(
    header: list[str], rows: list[list[str]], width: float, shares: tuple[float, ...]
) -> Table:
    """A table ``width`` wide, its columns taking the ``shares`` of it."""
    data = [[_p(h, "cell") for h in header]] + [[_p(c, "cell") for c in r] for r in rows]
    t = Table(data, colWidths=[width * s for s in shares], repeatRows=1, hAlign="LEFT")
    t.setStyle(
        _style(
            [
                ("FONT", (0, 0), (-1, 0), fonts.BOLD),
                ("LINEBELOW", (0, 0), (-1, 0), 0.6, MUTED),
                ("LINEBELOW", (0, 1), (-1, -1), 0.25, LINE),
                ("VALIGN", (0, 0), (-1, -1), "TOP"),
                ("TOPPADDING", (0, 0), (-1, -1), 1.5),
                ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
                ("LEFTPADDING", (0, 0), (-1, -1), 2),
                ("RIGHTPADDING", (0, 0), (-1, -1), 2),
            ]
        )
    )
    return t


def _home_box(t: TaskReport, width: float) -> Table:
    """The box "Settings to set at home": framed, the pair in large type."""
    head, lines = content.home_lines(t)
    rows = [[_p(content.HOME_TITLE, "h2")], [_p(head, "head")]] + [[_p(x)] for x in lines]
    box = Table(rows, colWidths=[width], hAlign="LEFT")
    box.setStyle(
        _style(
            [
                ("BOX", (0, 0), (-1, -1), 1.2, INK),
                ("LEFTPADDING", (0, 0), (-1, -1), 6),
                ("TOPPADDING", (0, 0), (-1, -1), 1),
                ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
                ("BOTTOMPADDING", (0, -1), (-1, -1), 5),
            ]
        )
    )
    return box


def _signature(report: Report, width: float) -> Table:
    """The signature and date line the paper copy is signed on."""
    sign, date = content.SIGNATURE_LABELS
    row = [_p(content.signature_clinician(report)), _p(f"{sign}:"), "", _p(f"{date}:"), ""]
    line = Table([row], colWidths=[width * w for w in (0.3, 0.11, 0.33, 0.07, 0.19)], hAlign="LEFT")
    line.setStyle(
        _style(
            [
                ("VALIGN", (0, 0), (-1, -1), "BOTTOM"),
                ("TOPPADDING", (0, 0), (-1, -1), 14),
                ("LINEBELOW", (2, 0), (2, 0), 0.6, INK),
                ("LINEBELOW", (4, 0), (4, 0), 0.6, INK),
                ("LEFTPADDING", (0, 0), (-1, -1), 0),
            ]
        )
    )
    return line


def _task_page(report: Report, t: TaskReport, width: float) -> list[Flowable]:
    out: list[Flowable] = [
        _p(content.TITLE, "title"),
        _p(content.subtitle(report, t), "sub"),
        _p(content.author_line(report) + " " + content.device_line(report), "sub"),
        Spacer(1, 4),
    ]
    box = [[_p(content.headline(t), "head")]] + [
        [_p(line)] for line in content.recommendation_lines(t)
    ]
    rec = Table(box, colWidths=[width], hAlign="LEFT")
    rec.setStyle(
        _style(
            [
                ("BACKGROUND", (0, 0), (-1, -1), ACCENT),
                ("LEFTPADDING", (0, 0), (-1, -1), 6),
                ("TOPPADDING", (0, 0), (-1, -1), 1.5),
                ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
                ("TOPPADDING", (0, 0), (-1, 0), 5),
                ("BOTTOMPADDING", (0, -1), (-1, -1), 5),
            ]
        )
    )
    out += [
        rec,
        Spacer(1, 3),
        _home_box(t, width),
        _p("What changes for the patient", "h2"),
        _p(content.current_line(t)),
    ]
    if t.comparison and (t.recommended_evidence or t.current_evidence):
        out.append(Spacer(1, 2))
        out.append(
            _table(
                content.comparison_header(t),
                content.comparison_rows(t),
                width,
                (0.37, 0.22, 0.22, 0.19),
            )
        )
        out += [_p(n, "small") for n in content.comparison_notes(t)]
    half = (width - 8) / 2
    out += [
        Spacer(1, 4),
        _two_columns(figures.heatmap(t, half, 215), figures.traces(t.traces, half, 215), half),
    ]

    sessions, more = content.session_rows(t)
    left: list[Flowable] = [
        _p("Sessions included", "h2"),
        _p(content.sessions_summary(t), "small"),
        _table(content.SESSION_HEADER, sessions, half, (0.14, 0.3, 0.15, 0.24, 0.17)),
    ]
    if more:
        left.append(_p(more, "small"))
    if side := content.side_note(report, t):
        left.append(_p(side, "small"))
    applied, earlier = content.applied_rows(t)
    right: list[Flowable] = [_p("Settings applied", "h2")]
    if applied:
        right.append(
            _table(["When", "Pair", "Source", "By"], applied, half, (0.36, 0.16, 0.22, 0.26))
        )
        if earlier:
            right.append(_p(earlier, "small"))
    else:
        right.append(_p("None recorded yet.", "small"))
    notes = content.note_lines(t)
    if notes:  # beside the sessions, under the settings (the shorter column)
        right += [_p("Session notes", "h2"), *(_p(n, "small") for n in notes)]
    said = content.preference_lines(t)
    if said:
        right += [_p(content.PREFERENCES_TITLE, "h2"), *(_p(x, "small") for x in said)]
    out.append(_two_columns(left, right, half))
    out += [
        _p("How this was chosen", "h2"),
        _p(content.method_text(t), "small"),
        _p("Provenance", "h2"),
    ]
    out += [_p(line, "small") for line in content.provenance_lines(report, t)]
    return out


def _empty_page(report: Report) -> list[Flowable]:
    return [
        _p(content.TITLE, "title"),
        _p(
            f"Patient {fonts.isolate(report.patient_code)} · {content.fmt_date(report.generated_at)}",
            "sub",
        ),
        _p(content.author_line(report) + " " + content.device_line(report), "sub"),
        Spacer(1, 8),
        _p("No sessions yet", "head"),
        _p(
            "This patient has no recorded sessions, so there is no evidence and no recommendation "
            "yet. Upload sessions, train a model, and print the report again."
        ),
        Spacer(1, 8),
        _p(
            f"exotune {report.version}; generated {content.fmt_date(report.generated_at)}.", "small"
        ),
    ]


def render(report: Report) -> bytes:
    """The PDF bytes: one page per task of ``report`` (one page when it has none)."""
    buf = io.BytesIO()
    doc = SimpleDocTemplate(
        buf,
        pagesize=A4,
        leftMargin=MARGIN,
        rightMargin=MARGIN,
        topMargin=MARGIN,
        bottomMargin=MARGIN + FOOTER,
        title=f"exotune fitting report {report.patient_code}",
        author="exotune",
        subject="MyoPro 2 threshold recommendation",
        creator=f"exotune {report.version}",
        initialFontName=fonts.FONT,  # not Helvetica: every font in the file is embedded
    )
    width, height = doc.width, doc.height
    story: list[Flowable] = []
    pages = [_task_page(report, t, width) for t in report.tasks] or [_empty_page(report)]
    pages[-1].append(_signature(report, width))  # the report ends on the signature
    for i, flowables in enumerate(pages):
        if i:
            story.append(PageBreak())
        # Shrinks a page's content to fit rather than spill onto a second page.
        story.append(KeepInFrame(width, height - 2, flowables, mode="shrink"))

    def footer(canvas: Any, doc_: Any) -> None:
        canvas.saveState()
        canvas.setFillColor(MUTED)
        line = (
            f"exotune {report.version} · patient {fonts.isolate(report.patient_code)} · "
            f"generated {content.fmt_date(report.generated_at)}"
        )
        x = MARGIN
        for font, piece in fonts.runs(fonts.visual(line)):
            canvas.setFont(font, 7)
            canvas.drawString(x, MARGIN, piece)
            x += canvas.stringWidth(piece, font, 7)
        canvas.setFont(fonts.FONT, 7)
        canvas.drawRightString(A4[0] - MARGIN, MARGIN, f"page {doc_.page} of {len(pages)}")
        canvas.restoreState()

    doc.build(story, onFirstPage=footer, onLaterPages=footer)
    return buf.getvalue()
