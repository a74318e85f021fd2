"""The report page: one self-contained HTML file beside its figures.

Reads:   the figures (name, relative path, caption), the metrics rows and the claims.
Writes:  nothing itself; ``render_page`` returns the HTML text.
Params:  none.

The page opens offline from the file system: inline CSS only, no script, no font or
style sheet fetched, every image a relative path under figures/.
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from dataclasses import dataclass

from gcs_tools.report.claims import DOES_NOT_HOLD, HOLDS, Claim
from gcs_tools.report.metrics import RUN_COLUMNS, MetricRow

_CSS = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; line-height: 1.4; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #ccc; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; margin-top: 0.4em; }
table { border-collapse: collapse; font-size: 0.9em; } th, td { border: 1px solid #ccc; padding: 3px 8px; }
td.num { text-align: right; font-variant-numeric: tabular-nums; } th { background: #f3f3f3; }
.holds { color: #176317; font-weight: bold; } .fails { color: #a31515; font-weight: bold; }
.none { color: #777; font-style: italic; } dl.meta dt { float: left; width: 12em; color: #666; }
"""


@dataclass(frozen=True)
class FigureEntry:
    name: str            # e.g. "Fig. 7b"
    src: str             # relative to the page: figures/<file>.png
    caption: str


def _fmt(value: float | None, digits: int) -> str:
    if value is None:
        return "—"
    return f"{float(value):,.{digits}f}"


def _metrics_html(rows: Sequence[MetricRow], present: Sequence[bool]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in RUN_COLUMNS)
    lines = [f"<table><tr><th>quantity</th><th>unit</th>{head}</tr>"]
    for r in rows:
        cells = []
        for value, there in zip(r.values, present, strict=True):
            text = _fmt(value, r.digits) if there else "no baseline run"
            cells.append(f'<td class="num">{html.escape(text)}</td>')
        lines.append(f"<tr><td>{html.escape(r.label)}</td><td>{html.escape(r.unit)}</td>{''.join(cells)}</tr>")
    lines.append("</table>")
    return "\n".join(lines)


def _claims_html(claims: Sequence[Claim]) -> str:
    lines = ["<table><tr><th>the paper says</th><th>this run measures</th><th>verdict</th></tr>"]
    for c in claims:
        css = "holds" if c.verdict == HOLDS else "fails" if c.verdict == DOES_NOT_HOLD else "none"
        lines.append(f"<tr><td>{html.escape(c.paper)}</td><td>{html.escape(c.measured)}</td>"
                     f'<td class="{css}">{html.escape(c.verdict)}</td></tr>')
    lines.append("</table>")
    return "\n".join(lines)


def render_page(title: str, meta: Sequence[tuple[str, str]], figures: Sequence[FigureEntry],
                metrics: Sequence[MetricRow], present: Sequence[bool], claims: Sequence[Claim]) -> str:
    """The HTML page. ``present``: per RUN_COLUMNS entry, whether that run exists."""
    meta_html = "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in meta)
    figs_html = "\n".join(
        f'<figure id="{html.escape(f.name.replace(" ", "").replace(".", "").lower())}">'
        f'<img src="{html.escape(f.src)}" alt="{html.escape(f.name)}">'
        f"<figcaption><b>{html.escape(f.name)}.</b> {html.escape(f.caption)}</figcaption></figure>"
        for f in figures)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{_CSS}</style></head>
<body>
<h1>{html.escape(title)}</h1>
<dl class="meta">{meta_html}</dl>
<h2>Paper vs this run</h2>
{_claims_html(claims)}
<h2>Metrics: this run beside its baselines</h2>
{_metrics_html(metrics, present)}
<h2>Figures</h2>
{figs_html}
</body></html>
"""
