"""The report's pictures, drawn once with ReportLab graphics for both formats.

A ``Drawing`` is a PDF flowable as it is, and ``renderSVG`` turns the same drawing
into the inline SVG of the HTML page: one drawing code path, no browser, no Plotly.
Colours: viridis for the heatmap, Okabe-Ito for the lines (as on the dashboard).
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Sequence

import numpy as np
from reportlab.graphics.shapes import Circle, Drawing, Group, Line, Polygon, PolyLine, Rect, String
from reportlab.lib import colors
from reportlab.pdfbase.pdfmetrics import stringWidth

from backend.report import fonts
from backend.report.collect import MetricInfo, PairEvidence, TaskReport, Trace
from models.episode import ANGLE_ACCEPTED

fonts.register()
FONT = fonts.FONT
BOLD = fonts.BOLD
INK = colors.HexColor("#1f2328")
MUTED = colors.HexColor("#59636e")
GRID = colors.HexColor("#d0d7de")
EMPTY = colors.HexColor("#eef0f2")
#: Okabe-Ito: recommended pair blue, current pair vermillion, any other pair grey.
ROLE_COLOURS = {
    "recommended": colors.HexColor("#0072B2"),
    "current": colors.HexColor("#D55E00"),
    "recorded": colors.HexColor("#999999"),
}
#: Viridis at nine evenly spaced points (matplotlib's table), interpolated in between.
VIRIDIS = (
    "#440154",
    "#472d7b",
    "#3b528b",
    "#2c728e",
    "#21918c",
    "#28ae80",
    "#5ec962",
    "#addc30",
    "#fde725",
)
#: The elbow's range on the device (deg) with a little margin: the traces' axis stays inside it.
ANGLE_RANGE = ANGLE_ACCEPTED  # the angles an upload accepts
_VIRIDIS_RGB = np.array([[int(h[i : i + 2], 16) for i in (1, 3, 5)] for h in VIRIDIS]) / 255.0


def viridis(u: float) -> colors.Color:
    """The viridis colour at ``u`` in [0, 1]."""
    u = min(max(u, 0.0), 1.0) * (len(VIRIDIS) - 1)
    i = min(int(u), len(VIRIDIS) - 2)
    rgb = _VIRIDIS_RGB[i] + (u - i) * (_VIRIDIS_RGB[i + 1] - _VIRIDIS_RGB[i])
    return colors.Color(*(float(c) for c in rgb))


def _luminance(c: colors.Color) -> float:
    return 0.2126 * c.red + 0.7152 * c.green + 0.0722 * c.blue


def fmt_pair(pair: tuple[float, float]) -> str:
    return f"{pair[0]:g}/{pair[1]:g}"


def nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """Round tick values covering [lo, hi] (about ``n`` of them)."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo] if math.isfinite(lo) else []
    raw = (hi - lo) / max(n - 1, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    start = math.ceil(lo / step - 1e-9) * step
    out = []
    v = start
    while v <= hi + 1e-9:
        out.append(round(v, 10))
        v += step
    return out


def _text(
    x: float, y: float, s: str, size: float = 7, anchor: str = "start", **kw
) -> String | Group:
    """``s`` at (x, y): one ``String``, or a group of one per font run (``fonts.runs``).

    ``fit``: the widest the text may be; a longer one is drawn smaller (a long metric
    label or a wide script stays inside its figure).
    """
    base, fit = kw.pop("font", FONT), kw.pop("fit", None)
    if fit is not None:
        size = min(size, size * fit / max(fonts.width(s, base, size), 1e-9))
    pieces = fonts.runs(fonts.visual(s), base)
    if len(pieces) == 1:
        font, piece = pieces[0]
        return String(x, y, piece, fontName=font, fontSize=size, textAnchor=anchor, **kw)
    widths = [stringWidth(piece, font, size) for font, piece in pieces]
    x -= {"start": 0.0, "middle": sum(widths) / 2, "end": sum(widths)}[anchor]
    group = Group()
    for (font, piece), w in zip(pieces, widths, strict=True):
        group.add(String(x, y, piece, fontName=font, fontSize=size, **kw))
        x += w
    return group


def _star(cx: float, cy: float, r: float, fill: colors.Color) -> Polygon:
    pts = []
    for k in range(10):
        rad = r if k % 2 == 0 else r * 0.45
        a = math.pi / 2 + k * math.pi / 5
        pts += [cx + rad * math.cos(a), cy + rad * math.sin(a)]
    return Polygon(pts, fillColor=fill, strokeColor=colors.black, strokeWidth=0.8)


def _position(value: float, axis: Sequence[float]) -> float:
    """Cell-index coordinate of a threshold on a grid axis (between cells when off the grid)."""
    if len(axis) == 1:
        return 0.0
    return float(np.interp(value, axis, np.arange(len(axis)), left=-0.4, right=len(axis) - 0.6))


def heatmap(task: TaskReport, width: float = 250, height: float = 215) -> Drawing:
    """The task's evidence: the heatmap metric over the biceps x triceps grid, pairs marked."""
    d = Drawing(width, height, initialFontName=FONT)  # no Helvetica in the file
    info: MetricInfo | None = task.heatmap_metric
    pairs: list[PairEvidence] = task.pairs
    title = f"Evidence: {info.label}" if info else "Evidence"
    d.add(_text(0, height - 9, title, 8, font=BOLD, fillColor=INK, fit=width))
    if not pairs or info is None:
        d.add(_text(width / 2, height / 2, "no recorded pairs", 8, "middle", fillColor=MUTED))
        return d
    bs = sorted({p.biceps for p in pairs})
    ts = sorted({p.triceps for p in pairs})
    values = {
        p.pair: (
            v.mean * info.scale if (v := p.metrics.get(info.name)) and v.mean is not None else None
        )
        for p in pairs
    }
    finite = [v for v in values.values() if v is not None]
    lo, hi = (min(finite), max(finite)) if finite else (0.0, 1.0)
    span = hi - lo if hi > lo else 1.0
    flip = info.direction == "lower"  # yellow is always the better end

    left, bottom, bar_w = 30.0, 26.0, 10.0
    plot_w = width - left - bar_w - 34
    plot_h = height - bottom - 30
    cw, ch = plot_w / len(ts), plot_h / len(bs)
    show_text = len(ts) <= 9 and len(bs) <= 9 and cw >= 17
    size = min(7.0, ch * 0.45, cw * 0.28)
    cells = Group()
    for (j, b), (i, t) in itertools.product(enumerate(bs), enumerate(ts)):
        x, y = left + i * cw, bottom + j * ch
        cell = values.get((b, t))
        if cell is None:
            fill = EMPTY
        else:
            u = (cell - lo) / span
            fill = viridis(1 - u if flip else u)
        cells.add(Rect(x + 0.6, y + 0.6, cw - 1.2, ch - 1.2, fillColor=fill, strokeColor=None))
        if show_text and cell is not None:
            ink = colors.black if _luminance(fill) > 0.5 else colors.white
            cells.add(
                _text(
                    x + cw / 2,
                    y + ch / 2 - size / 3,
                    f"{cell:.{info.digits}f}",
                    size,
                    "middle",
                    fillColor=ink,
                )
            )
    d.add(cells)
    # Axes: triceps along x, biceps along y (as on the dashboard).
    every = max(1, math.ceil(len(ts) / 9))
    for i, t in enumerate(ts):
        if i % every == 0:
            d.add(
                _text(left + (i + 0.5) * cw, bottom - 9, f"{t:g}", 6.5, "middle", fillColor=MUTED)
            )
    every = max(1, math.ceil(len(bs) / 9))
    for j, b in enumerate(bs):
        if j % every == 0:
            d.add(
                _text(left - 3, bottom + (j + 0.5) * ch - 2, f"{b:g}", 6.5, "end", fillColor=MUTED)
            )
    d.add(_text(left + plot_w / 2, 4, "triceps threshold", 7, "middle", fillColor=INK))
    d.add(
        Group(
            _text(0, 0, "biceps threshold", 7, "middle", fillColor=INK),
            transform=(0, 1, -1, 0, 8, bottom + plot_h / 2),
        )
    )
    # Marks: the current pair a ring, the recommended pair a star.
    legend = []
    for role, pair in (("current", task.current_pair), ("recommended", task.recommended_pair)):
        if pair is None:
            continue
        cx = left + (_position(pair[1], ts) + 0.5) * cw
        cy = bottom + (_position(pair[0], bs) + 0.5) * ch
        r = min(max(min(cw, ch) * 0.3, 4.0), 9.0)
        if role == "recommended":
            d.add(_star(cx, cy, r, colors.white))
        else:
            d.add(Circle(cx, cy, r, fillColor=None, strokeColor=colors.white, strokeWidth=2.4))
            d.add(Circle(cx, cy, r, fillColor=None, strokeColor=colors.black, strokeWidth=1))
        legend.append(("star" if role == "recommended" else "ring", f"{role} {fmt_pair(pair)}"))
    x = left
    for shape, label in legend:
        if shape == "star":
            d.add(_star(x + 4, height - 20, 4, colors.white))
        else:
            d.add(
                Circle(
                    x + 4, height - 20, 3.5, fillColor=None, strokeColor=colors.black, strokeWidth=1
                )
            )
        d.add(_text(x + 11, height - 22.5, label, 6.5, fillColor=INK))
        x += 18 + fonts.width(label, FONT, 6.5)
    # Colour bar.
    bx = left + plot_w + 8
    steps = 24
    for k in range(steps):
        u = k / (steps - 1)
        d.add(
            Rect(
                bx,
                bottom + k * plot_h / steps,
                bar_w,
                plot_h / steps + 0.3,
                fillColor=viridis(1 - u if flip else u),
                strokeColor=None,
            )
        )
    for end in (lo, hi):
        y = bottom + (end - lo) / span * plot_h
        d.add(_text(bx + bar_w + 2, y - 2, f"{end:.{info.digits}f}", 6, fillColor=MUTED))
    if info.direction:
        d.add(
            _text(
                bx + bar_w / 2,
                bottom + plot_h + 4,
                f"{info.direction} better",
                5.5,
                "middle",
                fillColor=MUTED,
            )
        )
    return d


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index runs where ``mask`` is true."""
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        elif not m and start is not None:
            out.append((start, i))
            start = None
    if start is not None:
        out.append((start, len(mask)))
    return out


def trace_label(t: Trace) -> str:
    label = f"{t.role} {fmt_pair(t.wanted)}"
    if t.substituted:
        label += f", not recorded: nearest {fmt_pair((t.biceps, t.triceps))} shown"
    return label + f" ({t.episodes} ep.)"


def traces(traces_: Sequence[Trace], width: float = 250, height: float = 215) -> Drawing:
    """Mean elbow angle with its 95% band over time, one colour per pair."""
    d = Drawing(width, height, initialFontName=FONT)  # no Helvetica in the file
    d.add(
        _text(
            0, height - 9, "Elbow angle, mean and 95% band", 8, font=BOLD, fillColor=INK, fit=width
        )
    )
    shown = [t for t in traces_ if np.isfinite(t.mean).any()]
    if not shown:
        d.add(
            _text(
                width / 2,
                height / 2,
                "no recommended or applied pair yet",
                8,
                "middle",
                fillColor=MUTED,
            )
        )
        return d
    legend_h = 9 * len(shown)
    left, bottom = 30.0, 24.0
    plot_w, plot_h = width - left - 6, height - bottom - 16 - legend_h
    xs = np.concatenate([t.x for t in shown])
    ys = np.concatenate([np.concatenate([t.mean, t.lo, t.hi]) for t in shown])
    # A band of few episodes can reach far past the joint's range: the axis stops at it.
    ys = np.clip(ys[np.isfinite(ys)], *ANGLE_RANGE)
    x0, x1 = 0.0, float(np.nanmax(xs)) or 1.0
    y0, y1 = float(ys.min()), float(ys.max())
    pad = (y1 - y0) * 0.05 or 1.0
    y0, y1 = max(y0 - pad, ANGLE_RANGE[0]), min(y1 + pad, ANGLE_RANGE[1])

    def px(v: np.ndarray) -> np.ndarray:
        return left + (v - x0) / (x1 - x0) * plot_w

    def py(v: np.ndarray) -> np.ndarray:
        return bottom + (v - y0) / (y1 - y0) * plot_h

    for v in nice_ticks(y0, y1, 5):
        y = float(py(np.array(v)))
        d.add(Line(left, y, left + plot_w, y, strokeColor=GRID, strokeWidth=0.4))
        d.add(_text(left - 3, y - 2, f"{v:g}", 6.5, "end", fillColor=MUTED))
    for v in nice_ticks(x0, x1, 6):
        x = float(px(np.array(v)))
        d.add(Line(x, bottom, x, bottom - 2, strokeColor=MUTED, strokeWidth=0.5))
        d.add(_text(x, bottom - 9, f"{v:g}", 6.5, "middle", fillColor=MUTED))
    d.add(Line(left, bottom, left + plot_w, bottom, strokeColor=MUTED, strokeWidth=0.5))
    unit = shown[0].x_unit
    d.add(
        _text(
            left + plot_w / 2, 4, "time (s)" if unit == "s" else "step", 7, "middle", fillColor=INK
        )
    )
    d.add(
        Group(
            _text(0, 0, "angle (deg)", 7, "middle", fillColor=INK),
            transform=(0, 1, -1, 0, 8, bottom + plot_h / 2),
        )
    )
    for t in shown:
        colour = ROLE_COLOURS.get(t.role, ROLE_COLOURS["recorded"])
        band = colors.Color(colour.red, colour.green, colour.blue, alpha=0.22)
        ok = np.isfinite(t.lo) & np.isfinite(t.hi)
        for a, b in _runs(ok):
            if b - a < 2:
                continue
            xx = px(t.x[a:b])
            top = py(np.clip(t.hi[a:b], y0, y1))
            low = py(np.clip(t.lo[a:b], y0, y1))
            pts = list(np.column_stack([xx, top]).ravel()) + list(
                np.column_stack([xx[::-1], low[::-1]]).ravel()
            )
            d.add(Polygon([float(p) for p in pts], fillColor=band, strokeColor=None))
        for a, b in _runs(np.isfinite(t.mean)):
            line = np.column_stack([px(t.x[a:b]), py(t.mean[a:b])]).ravel()
            d.add(PolyLine([float(p) for p in line], strokeColor=colour, strokeWidth=1.2))
    y = height - 22
    for t in shown:
        colour = ROLE_COLOURS.get(t.role, ROLE_COLOURS["recorded"])
        d.add(Line(left, y + 2.5, left + 12, y + 2.5, strokeColor=colour, strokeWidth=2))
        d.add(_text(left + 16, y, trace_label(t), 6.5, fillColor=INK, fit=width - left - 16))
        y -= 9
    return d


SVG_FONTS = fonts.CSS_FAMILIES
_SVG_START = re.compile(r"^.*?(?=<svg)", re.S)


def to_svg(drawing: Drawing, ident: str, title: str) -> str:
    """The drawing as an inline ``<svg>`` element with ids of its own and an accessible title."""
    from reportlab.graphics import renderSVG

    svg = _SVG_START.sub("", renderSVG.drawToString(drawing), count=1)
    svg = svg.replace('id="clip"', f'id="{ident}-clip"').replace(
        "url(#clip)", f"url(#{ident}-clip)"
    )
    svg = svg.replace('id="group"', f'id="{ident}-group"')
    # DejaVu Sans's metrics placed the text; a browser without it takes a font as wide.
    svg = svg.replace(f"font-family: {BOLD};", f"font-family: {SVG_FONTS}; font-weight: bold;")
    for name in (FONT, fonts.CJK):
        svg = svg.replace(f"font-family: {name};", f"font-family: {SVG_FONTS};")
    svg = re.sub(
        r"<title>.*?</title>", f"<title>{_escape(title)}</title>", svg, count=1, flags=re.S
    )
    svg = re.sub(r"<desc>.*?</desc>\s*", "", svg, count=1, flags=re.S)
    return svg.replace("<svg ", f'<svg role="img" aria-labelledby="{ident}-title" ', 1).replace(
        "<title>", f'<title id="{ident}-title">', 1
    )


def _escape(s: str) -> str:
    from html import escape

    return escape(s, quote=True)
