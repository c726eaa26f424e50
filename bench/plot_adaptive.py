"""Plot the adaptive design's regret curve from ``exotune validate --design adaptive --json``.

Run: ``.venv/bin/exotune validate --design adaptive --budget 32 --json > out.json`` (and,
for the lattice point, the same with ``--budget 20``), then
``.venv/bin/python bench/plot_adaptive.py out32.json [out20.json] --out docs/adaptive-regret.svg``.

Draws mean regret (and the worst case, dashed) against episodes recorded, the evenly
spread 5 x 4 lattice at 20 episodes, the fixed rules and the 0.15 target as
horizontal lines. A plain SVG: no plotting library is needed to make or to view it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

W, H = 640, 400
LEFT, RIGHT, TOP, BOTTOM = 60, 170, 40, 50
COLOURS = {"adaptive": "#1f5fa8", "lattice": "#c0392b", "rule": "#7f8c8d", "target": "#27ae60"}


def _esc(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def svg(curve: list[dict[str, Any]], lines: dict[str, float], points: dict[str, tuple], title: str):
    """The SVG text: ``curve`` [{episodes, mean_regret, worst}], horizontal ``lines``
    {label: y}, single ``points`` {label: (x, y)}."""
    xs = [p["episodes"] for p in curve]
    x_max = max(xs + [p[0] for p in points.values()])
    y_max = max(
        [p["mean_regret"] for p in curve] + list(lines.values()) + [p[1] for p in points.values()]
    )
    y_max = max(1.0, round(y_max * 1.1 + 0.05, 1))
    pw, ph = W - LEFT - RIGHT, H - TOP - BOTTOM

    def px(x: float) -> float:
        return LEFT + pw * x / x_max

    def py(y: float) -> float:
        return TOP + ph * (1 - min(y, y_max) / y_max)

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" '
        f'viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">',
        f'<rect width="{W}" height="{H}" fill="white"/>',
        f'<text x="{LEFT}" y="22" font-size="14" font-weight="bold">{_esc(title)}</text>',
        f'<line x1="{LEFT}" y1="{TOP + ph}" x2="{LEFT + pw}" y2="{TOP + ph}" stroke="black"/>',
        f'<line x1="{LEFT}" y1="{TOP}" x2="{LEFT}" y2="{TOP + ph}" stroke="black"/>',
    ]
    step = 0.25 if y_max <= 1.5 else 0.5
    y = 0.0
    while y <= y_max + 1e-9:
        out.append(
            f'<line x1="{LEFT - 4}" y1="{py(y):.1f}" x2="{LEFT + pw}" y2="{py(y):.1f}" '
            'stroke="#e5e5e5"/>'
        )
        out.append(f'<text x="{LEFT - 8}" y="{py(y) + 4:.1f}" text-anchor="end">{y:.2f}</text>')
        y += step
    for x in xs:
        out.append(f'<text x="{px(x):.1f}" y="{TOP + ph + 18}" text-anchor="middle">{x}</text>')
    out.append(
        f'<text x="{LEFT + pw / 2}" y="{H - 10}" text-anchor="middle">episodes recorded</text>'
    )
    out.append(
        f'<text x="16" y="{TOP + ph / 2}" text-anchor="middle" '
        f'transform="rotate(-90 16 {TOP + ph / 2})">normalised regret (1 = median pair)</text>'
    )
    for label, yv in lines.items():
        colour = COLOURS["target"] if label.startswith("target") else COLOURS["rule"]
        out.append(
            f'<line x1="{LEFT}" y1="{py(yv):.1f}" x2="{LEFT + pw}" y2="{py(yv):.1f}" '
            f'stroke="{colour}" stroke-dasharray="2,3"/>'
        )
        out.append(
            f'<text x="{LEFT + pw + 6}" y="{py(yv) + 4:.1f}" fill="{colour}">'
            f"{_esc(label)} {yv:.2f}</text>"
        )
    for key, dash, name in (("mean_regret", "", "mean"), ("worst", "6,4", "worst")):
        if key == "worst" and not all("worst" in p for p in curve):
            continue
        if key == "worst" and max(p["worst"] for p in curve) > y_max:
            continue  # off the chart: its values are in the table
        pts = " ".join(f"{px(p['episodes']):.1f},{py(p[key]):.1f}" for p in curve)
        out.append(
            f'<polyline points="{pts}" fill="none" stroke="{COLOURS["adaptive"]}" '
            f'stroke-width="2" stroke-dasharray="{dash}"/>'
        )
        last = curve[-1]
        out.append(
            f'<text x="{LEFT + pw + 6}" y="{py(last[key]) + 4:.1f}" fill="{COLOURS["adaptive"]}">'
            f"adaptive, {name}</text>"
        )
    for p in curve:
        out.append(
            f'<circle cx="{px(p["episodes"]):.1f}" cy="{py(p["mean_regret"]):.1f}" r="3" '
            f'fill="{COLOURS["adaptive"]}"/>'
        )
    for label, (xv, yv) in points.items():
        out.append(
            f'<rect x="{px(xv) - 4:.1f}" y="{py(yv) - 4:.1f}" width="8" height="8" '
            f'fill="{COLOURS["lattice"]}"/>'
        )
        out.append(
            f'<text x="{px(xv) + 8:.1f}" y="{py(yv) - 6:.1f}" fill="{COLOURS["lattice"]}">'
            f"{_esc(label)} {yv:.2f}</text>"
        )
    out.append("</svg>")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", type=Path, help="validate --json outputs")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    results = [json.loads(p.read_text()) for p in args.results]
    longest = max(results, key=lambda r: len(r["summary"].get("adaptive_curve", [])))
    curve = longest["summary"]["adaptive_curve"]
    methods = longest["summary"]["methods"]
    lines = {"target": 0.15}
    for name in ("fixed 20/20", "fixed midpoint 35/35"):
        if name in methods:
            lines[name.replace("fixed ", "")] = methods[name]["mean"]
    points = {}
    for r in results:
        lat = r["summary"]["methods"].get("evenly spread 5x4 lattice")
        if lat:
            points["5x4 lattice (20 episodes)"] = (20, lat["mean"])
    title = (
        f"Adaptive design, seed {longest['seed']}, {longest['profiles']} profiles x "
        f"{len(longest['cases']) // max(longest['profiles'], 1)} tasks"
    )
    args.out.write_text(svg(curve, lines, points, title))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
