"""Small log-log line plots as inline SVG, for the HTML pages (no plotting library needed)."""

from __future__ import annotations

import html
import math


#: Line colours of the series of one plot, in order.
COLOURS = ("#1f6feb", "#d4380d", "#389e0d", "#722ed1", "#d48806")


def svg_plot(points, x_label: str, y_label: str, width=420, height=280) -> str:
    """A small log-log line plot as inline SVG (no plotting library needed). ``points``: one
    series, a list of (x, y); or several, ``{label: [(x, y), ...]}``, one line each with a legend
    (e.g. one per technique). Points that are not positive are left out."""
    series = points if isinstance(points, dict) else {"": points}
    series = {label: [(x, y) for x, y in pts if x and y and x > 0 and y > 0] for label, pts in series.items()}
    every = [p for pts in series.values() for p in pts]
    if len(every) < 1:
        return f'<p class="muted">{html.escape(y_label)}: no data</p>'
    lx = [math.log10(x) for x, _ in every]
    ly = [math.log10(y) for _, y in every]
    x0, x1 = math.floor(min(lx)), math.ceil(max(lx) + 1e-9)
    y0, y1 = math.floor(min(ly)), math.ceil(max(ly) + 1e-9)
    x1, y1 = max(x1, x0 + 1), max(y1, y0 + 1)
    m = 50

    def px(v):
        return m + (v - x0) / (x1 - x0) * (width - 2 * m)

    def py(v):
        return height - m + (v - y0) / (y1 - y0) * -(height - 2 * m)

    parts = [f'<svg width="{width}" height="{height}" xmlns="http://www.w3.org/2000/svg" font-size="11">',
             f'<rect x="{m}" y="{m}" width="{width - 2 * m}" height="{height - 2 * m}" fill="none" stroke="#999"/>']
    for e in range(x0, x1 + 1):
        parts.append(f'<text x="{px(e):.1f}" y="{height - m + 15}" text-anchor="middle">1e{e}</text>')
    for e in range(y0, y1 + 1):
        parts.append(f'<text x="{m - 5}" y="{py(e) + 4:.1f}" text-anchor="end">1e{e}</text>')
        parts.append(f'<line x1="{m}" x2="{width - m}" y1="{py(e):.1f}" y2="{py(e):.1f}" stroke="#eee"/>')
    for n, (label, pts) in enumerate(series.items()):
        colour = COLOURS[n % len(COLOURS)]
        at = [(math.log10(x), math.log10(y), x, y) for x, y in pts]
        path = " ".join(f"{'M' if i == 0 else 'L'}{px(a):.1f},{py(b):.1f}" for i, (a, b, _, _) in enumerate(at))
        if path:
            parts.append(f'<path d="{path}" fill="none" stroke="{colour}" stroke-width="2"/>')
        name = f"{html.escape(label)} " if label else ""
        for a, b, x, y in at:
            parts.append(f'<circle cx="{px(a):.1f}" cy="{py(b):.1f}" r="3" fill="{colour}"><title>{name}{x:g}: '
                         f'{y:.4g}</title></circle>')
        if label:
            parts.append(f'<text x="{m + 6}" y="{m + 14 + 13 * n}" fill="{colour}">{html.escape(label)}</text>')
    parts.append(f'<text x="{width / 2}" y="{height - 8}" text-anchor="middle">{html.escape(x_label)}</text>')
    parts.append(f'<text x="12" y="{height / 2}" transform="rotate(-90 12 {height / 2})" text-anchor="middle">{html.escape(y_label)}</text>')
    parts.append("</svg>")
    return "".join(parts)


#: The look every study's page shares (costs, mesh speed, depth sweep, time profile).
STUDY_CSS = ("body{font-family:system-ui,sans-serif;margin:1.5em;color:#222} "
             ".plots{display:flex;flex-wrap:wrap;gap:1em} .muted{color:#777} "
             "code{background:#f3f3f3;padding:0 .3em}")


def study_page(title: str, body: str, text: str, heading: str | None = None) -> str:
    """A study's HTML page: ``title`` (plain text) in the tab and, unless ``heading`` is given,
    as its heading; ``body`` (HTML: what was run, then the plots); then ``text``, the study's
    Markdown report, as preformatted text, so the page holds every figure the plots show."""
    return (f'<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}</title>\n'
            f"<style>{STUDY_CSS}</style></head><body>\n<h1>{html.escape(heading or title)}</h1>\n{body}\n"
            f"<pre>{html.escape(text)}</pre>\n</body></html>\n")
