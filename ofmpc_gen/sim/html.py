"""``report --html``: one self-contained HTML page of the scenarios (and of a sweep).

Everything is inside the file: the figures as base64 PNG ``data:`` URIs, the style sheet,
and a few lines of script that count the figures that decoded (``data-figures`` and
``data-figures-loaded`` on ``<body>``, which the browser test reads).  No network, no
external file: the page can be mailed or attached to a ticket as it is.

Other stages add sections with :class:`Section` (the sweep's Pareto plots and front).
"""
from __future__ import annotations

import base64
import html
import os
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

from ..codegen.env import static_source

#: The page's style sheet and its script counting the figures that decoded (static files of
#: ``templates/report/``).
STYLE = static_source("report/style.css")
SCRIPT = static_source("report/figures.js")


@dataclass
class Section:
    """A section of the page.

    Attributes
    ----------
    title : str
        Heading (also the navigation entry).
    anchor : str
        Id of the section.
    paragraphs : list of str
        Text, escaped when rendered.
    figures : list of (str, str)
        (PNG path, caption).
    tables : list of (str, list of str, list of list)
        (caption, header, rows); a row whose first cell is a dict ``{"class": ...}`` gets
        that CSS class (``best``, ``pareto``).
    raw : str
        Already-escaped HTML appended at the end (use sparingly).
    """

    title: str
    anchor: str
    paragraphs: List[str] = field(default_factory=list)
    figures: List[Tuple[str, str]] = field(default_factory=list)
    tables: List[Tuple[str, list, list]] = field(default_factory=list)
    raw: str = ""


def esc(v) -> str:
    """Text as HTML (numbers with four significant digits)."""
    if isinstance(v, float):
        return html.escape(f"{v:.4g}")
    return html.escape("" if v is None else str(v))


def data_uri(path: str) -> str:
    """The PNG at ``path`` as a ``data:image/png;base64`` URI."""
    with open(path, "rb") as fh:
        return "data:image/png;base64," + base64.b64encode(fh.read()).decode("ascii")


def _table(caption: str, header: Sequence[str], rows: Sequence[Sequence]) -> str:
    out = ['<div class="scroll"><table>'] + ([f"<caption>{esc(caption)}</caption>"]
                                             if caption else [])
    out.append("<tr>" + "".join(f"<th>{esc(h)}</th>" for h in header) + "</tr>")
    for r in rows:
        cls = ""
        if r and isinstance(r[0], dict):
            cls, r = f' class="{esc(r[0].get("class", ""))}"', r[1:]
        out.append(f"<tr{cls}>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>")
    return "\n".join(out + ["</table></div>"])


def render_section(s: Section) -> str:
    """The HTML of one section."""
    out = [f'<section id="{esc(s.anchor)}"><h2>{esc(s.title)}</h2>']
    out += [f"<p>{esc(p)}</p>" for p in s.paragraphs]
    for path, cap in s.figures:
        out.append(f'<figure><img src="{data_uri(path)}" alt="{esc(os.path.basename(path))}">'
                   f"<figcaption>{esc(cap)}</figcaption></figure>")
    out += [_table(c, h, r) for c, h, r in s.tables]
    return "\n".join(out + [s.raw, "</section>"])


def _metric_rows(metrics: dict) -> list:
    rows = []
    for k, v in metrics.items():
        if isinstance(v, list):
            if len(v) > 16:
                continue
            v = ", ".join(f"{x:.4g}" if isinstance(x, float) else str(x) for x in v)
        rows.append([k, v])
    return rows


def scenario_sections(done, notes: dict) -> Tuple[Section, List[Section]]:
    """(the claims section, one section per scenario) of ``done`` [(result, paths, s)]."""
    from .scenarios import description
    rows, k = [], 0
    for res, _, _ in done:
        for c in res.claims:
            k += 1
            rows.append([{"class": "holds" if c.holds else "fails"}, k, c.ref, c.statement,
                         c.ours, "holds" if c.holds else "does not hold"])
    n_hold = sum(c.holds for r, _, _ in done for c in r.claims)
    claims = Section("Claims", "claims", [f"{n_hold} of {k} claims hold."],
                     tables=[("", ["#", "seed figure / section", "seed statement", "our number",
                                   "holds"], rows)])
    out = []
    for res, paths, secs in done:
        s = Section(res.name, "scn-" + "".join(ch if ch.isalnum() else "-" for ch in res.name),
                    [description(res.name) + f" (ran in {secs:.1f} s)."])
        if res.name in notes:
            s.raw = f'<p class="note">{esc(notes[res.name])}</p>'
        s.figures = [(p, os.path.basename(p)) for p in paths]
        s.tables = [("metrics", ["metric", "value"], _metric_rows(res.metrics))]
        out.append(s)
    return claims, out


def render_html(done, quick: bool, notes: Optional[dict] = None,
                sections: Sequence[Section] = ()) -> str:
    """The page of finished scenario runs ``done`` and extra ``sections`` (a sweep's)."""
    claims, scenarios = scenario_sections(done, notes or {})
    parts = ([claims] if done else []) + list(sections) + scenarios
    nav = " ".join(f'<a href="#{esc(s.anchor)}">{esc(s.title)}</a>' for s in parts)
    sub = ("Shortened runs (--quick): a few claims need the full length. " if quick else "") + \
        ("Seed: Castellanos Molina (2020), Sections 3.5, 4.6, 4.7. Nonlinear CasADi plants, "
         "Python reference controller (exact QP). Explanations of every gap: docs/scenarios.md.")
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        "<title>ofmpc_gen report</title>", f"<style>{STYLE}</style></head><body>",
        "<header><h1>The seed's experiments, reproduced in simulation</h1>",
        f"<p>{esc(sub)}</p></header><main>", f"<nav>{nav}</nav>",
        *[render_section(s) for s in parts], "</main>", f"<script>{SCRIPT}</script>",
        "</body></html>", ""])


def write_html(out_dir: str, done, quick: bool, notes: Optional[dict] = None,
               sections: Sequence[Section] = ()) -> str:
    """Write ``out_dir/report.html``; returns its path."""
    path = os.path.join(out_dir, "report.html")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(render_html(done, quick, notes, sections))
    return path


__all__ = ["SCRIPT", "STYLE", "Section", "data_uri", "esc", "render_html", "render_section",
           "scenario_sections", "write_html"]
