"""The fitting report as one HTML page: the PDF's content, figures as inline SVG.

Served under the app's CSP: no script at all, inline styles only (``style-src
'unsafe-inline'`` is allowed, ``script-src`` is ``'self'``). A print stylesheet puts
each task on its own page; the browser's Print makes the paper copy.
"""

from __future__ import annotations

from collections.abc import Callable
from html import escape

from backend.report import content, figures, fonts
from backend.report.collect import Report, TaskReport

CSS = """
:root { color-scheme: light; --ink: #1f2328; --muted: #59636e; --line: #d0d7de; --accent: #e8f1fb; }
* { box-sizing: border-box; }
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, Helvetica, Arial,
  "exotune sans", "exotune CJK", sans-serif;
  color: var(--ink); background: #f6f8fa; margin: 0; }
.bar { display: flex; gap: 1rem; align-items: center; padding: .6rem 1.2rem; background: #fff;
  border-bottom: 1px solid var(--line); }
.bar a { color: #0969da; }
.bar .hint { color: var(--muted); font-size: 12px; margin-left: auto; }
.page { background: #fff; max-width: 210mm; margin: 1rem auto; padding: 12mm 14mm;
  border: 1px solid var(--line); }
h1 { font-size: 20px; margin: 0; }
h2 { font-size: 14px; margin: 1rem 0 .3rem; }
.sub { color: var(--muted); margin: .1rem 0 .6rem; }
.rec { background: var(--accent); padding: .5rem .8rem; border-radius: 4px; }
.rec .head { font-size: 17px; font-weight: 700; margin: 0 0 .2rem; }
.rec p { margin: .1rem 0; }
.home { border: 2px solid var(--ink); padding: .4rem .8rem; margin-top: .5rem; border-radius: 4px; }
.home h2 { margin: 0 0 .1rem; }
.home .head { font-size: 17px; font-weight: 700; margin: 0 0 .2rem; }
.home p { margin: .1rem 0; }
.signature { display: grid; grid-template-columns: 3fr 4fr 2fr; gap: 1.5rem; margin-top: 2rem; }
.signature > div { display: flex; gap: .4rem; align-items: flex-end; }
.signature span { flex: 1; border-bottom: 1px solid var(--ink); min-height: 1.6em; }
table { border-collapse: collapse; width: 100%; font-size: 12px; }
th { text-align: left; border-bottom: 1px solid var(--muted); padding: 2px 4px; }
td { border-bottom: 1px solid var(--line); padding: 2px 4px; vertical-align: top; }
.small { font-size: 11px; color: var(--muted); }
.two { display: grid; grid-template-columns: 1fr 1fr; gap: 1rem; }
.fig svg { width: 100%; height: auto; display: block; }
.mono { font-family: ui-monospace, SFMono-Regular, Menlo, Consolas, monospace; word-break: break-all; }
@media (max-width: 700px) { .two { grid-template-columns: 1fr; } .page { padding: 1rem; } }
@media print {
  @page { size: A4; margin: 10mm 12mm; }
  body { background: #fff; font-size: 9.5px; line-height: 1.3; }
  .bar { display: none; }
  .page { border: 0; margin: 0; padding: 0; max-width: none; break-after: page; }
  .page:last-child { break-after: auto; }
  h1 { font-size: 15px; }
  h2 { font-size: 10.5px; margin: .45rem 0 .15rem; }
  p { margin: .15rem 0; }
  .sub { margin-bottom: .3rem; }
  .rec { padding: .3rem .5rem; -webkit-print-color-adjust: exact; print-color-adjust: exact; }
  .rec .head, .home .head { font-size: 12.5px; }
  .home { padding: .3rem .5rem; }
  .signature { margin-top: .9rem; }
  table { font-size: 8.5px; }
  th, td { padding: 1px 3px; }
  .small { font-size: 8px; }
  .two { gap: .6rem; }
  .fig { break-inside: avoid; }
  .fig svg { max-height: 62mm; }
  p.small { margin: 0; }
}
"""


def _e(s: str) -> str:
    return escape(s, quote=True)


def _table(header: list[str], rows: list[list[str]], testid: str) -> str:
    head = "".join(f'<th scope="col">{_e(h)}</th>' for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in r) + "</tr>" for r in rows)
    return (
        f'<table data-testid="{testid}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'
    )


def _byline(report: Report) -> str:
    return (
        f'<p class="sub" data-testid="byline">{_e(content.author_line(report))} '
        f"{_e(content.device_line(report))}</p>"
    )


def _signature(report: Report) -> str:
    sign, date = content.SIGNATURE_LABELS
    return (
        '<div class="signature" data-testid="signature">'
        f"<div>{_e(content.signature_clinician(report))}</div>"
        f'<div>{_e(sign)}: <span aria-label="{_e(sign)}"></span></div>'
        f'<div>{_e(date)}: <span aria-label="{_e(date)}"></span></div></div>'
    )


def _task(report: Report, t: TaskReport, n: int, last: bool) -> str:
    """Task ``t``'s page (the ``last`` one ends on the signature, so it prints with it)."""
    head, home = content.home_lines(t)
    parts = [
        f'<section class="page" data-task="{_e(t.task)}" aria-labelledby="t{n}-h">',
        f'<h1 id="t{n}-h">{_e(content.TITLE)}</h1>',
        f'<p class="sub">{_e(content.subtitle(report, t))}</p>',
        _byline(report),
        '<div class="rec" data-testid="recommendation">',
        f'<p class="head">{_e(content.headline(t))}</p>',
        *(f"<p>{_e(line)}</p>" for line in content.recommendation_lines(t)),
        "</div>",
        f'<div class="home" data-testid="home" aria-labelledby="t{n}-home">',
        f'<h2 id="t{n}-home">{_e(content.HOME_TITLE)}</h2>',
        f'<p class="head">{_e(head)}</p>',
        *(f"<p>{_e(line)}</p>" for line in home),
        "</div>",
        "<h2>What changes for the patient</h2>",
        f"<p>{_e(content.current_line(t))}</p>",
    ]
    if t.comparison and (t.recommended_evidence or t.current_evidence):
        parts.append(_table(content.comparison_header(t), content.comparison_rows(t), "changes"))
        parts += [f'<p class="small">{_e(note)}</p>' for note in content.comparison_notes(t)]
    heat = figures.to_svg(
        figures.heatmap(t),
        f"t{n}-heat",
        f"Heatmap of {t.heatmap_metric.label if t.heatmap_metric else 'the evidence'} over the threshold grid, task {t.task}",
    )
    lines = figures.to_svg(
        figures.traces(t.traces), f"t{n}-traces", f"Elbow angle traces with 95% band, task {t.task}"
    )
    parts.append(
        f'<div class="two"><div class="fig" data-testid="heatmap">{heat}</div>'
        f'<div class="fig" data-testid="traces">{lines}</div></div>'
    )
    sessions, more = content.session_rows(t)
    applied, earlier = content.applied_rows(t)
    parts.append('<div class="two"><div>')
    parts += [
        "<h2>Sessions included</h2>",
        f'<p class="small">{_e(content.sessions_summary(t))}</p>',
        _table(content.SESSION_HEADER, sessions, "sessions"),
    ]
    if more:
        parts.append(f'<p class="small">{_e(more)}</p>')
    if side := content.side_note(report, t):
        parts.append(f'<p class="small">{_e(side)}</p>')
    parts.append("</div><div><h2>Settings applied</h2>")
    if applied:
        parts.append(_table(["When", "Pair", "Source", "By"], applied, "applied"))
        if earlier:
            parts.append(f'<p class="small">{_e(earlier)}</p>')
    else:
        parts.append('<p class="small">None recorded yet.</p>')
    notes = content.note_lines(t)
    if notes:  # beside the sessions, under the settings (the shorter column)
        parts += [
            '<h2>Session notes</h2><div data-testid="session-notes">',
            *(f'<p class="small">{_e(x)}</p>' for x in notes),
            "</div>",
        ]
    said = content.preference_lines(t)
    if said:
        parts += [
            f'<h2>{_e(content.PREFERENCES_TITLE)}</h2><div data-testid="preferences">',
            *(f'<p class="small">{_e(x)}</p>' for x in said),
            "</div>",
        ]
    parts.append("</div></div>")
    parts += [
        "<h2>How this was chosen</h2>",
        f'<p class="small">{_e(content.method_text(t))}</p>',
        "<h2>Provenance</h2>",
        *(f'<p class="small mono">{_e(line)}</p>' for line in content.provenance_lines(report, t)),
        _signature(report) if last else "",
        "</section>",
    ]
    return "\n".join(parts)


def render(
    report: Report,
    *,
    pdf_url: str,
    back_url: str,
    font_url: Callable[[fonts.FontFile], str] | None = None,
) -> str:
    """The whole page; ``pdf_url`` links the same report as a PDF; ``font_url(file)`` is where
    the report's fonts are served (``@font-face``: every script shows without local fonts)."""
    faces = fonts.font_faces(font_url) if font_url else ""
    if report.tasks:
        last = len(report.tasks)
        pages = "\n".join(_task(report, t, i, i == last) for i, t in enumerate(report.tasks, 1))
    else:
        pages = (
            '<section class="page"><h1>' + _e(content.TITLE) + "</h1>"
            f'<p class="sub">Patient {_e(fonts.isolate(report.patient_code))} · '
            f"{_e(content.fmt_date(report.generated_at))}</p>"
            + _byline(report)
            + '<div class="rec" data-testid="recommendation"><p class="head">No sessions yet</p>'
            "<p>This patient has no recorded sessions, so there is no evidence and no "
            "recommendation yet.</p></div>"
            f'<p class="small">exotune {_e(report.version)}</p>' + _signature(report) + "</section>"
        )
    return f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>Fitting report {_e(report.patient_code)} · exotune</title>
<link rel="icon" href="data:,">
<style>{faces}{CSS}</style>
</head>
<body>
<nav class="bar" aria-label="Report">
<a href="{_e(back_url)}">Back to the patient</a>
<a href="{_e(pdf_url)}" data-testid="pdf-link">Download the PDF</a>
<span class="hint">Print with your browser (Ctrl+P): one page per task.</span>
</nav>
<main>
{pages}
</main>
</body>
</html>
"""
