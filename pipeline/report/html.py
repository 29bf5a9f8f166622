"""Render the report document (a list of :mod:`pipeline.report.document` blocks) as
``index.md`` and a self-contained ``index.html`` (figures embedded as base64 PNG, tables
inline, 3-D views as an embedded mesh and renderer script, no external resources).
"""
from __future__ import annotations

import base64
import html
import os
import re
from pathlib import Path

from pipeline.report.document import (
    Banner,
    Block,
    BulletList,
    Figure,
    Heading,
    Paragraph,
    Preformatted,
    Table,
    Verdict,
    View3D,
)
from pipeline.report.tables import to_html, to_markdown
from pipeline.report.view3d import RENDERER_JS, mesh_json

CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; max-width: 1100px;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1, h2, h3 { line-height: 1.2; } h2 { border-bottom: 1px solid #ddd; padding-bottom: .2em; }
figure { margin: 1.2em 0; } figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: .92em; color: #444; }
table.data { border-collapse: collapse; font-size: .82em; margin: .6em 0; display: block;
             overflow-x: auto; }
table.data th, table.data td { border: 1px solid #ccc; padding: 2px 6px; text-align: right;
                               white-space: nowrap; }
table.data th { background: #f3f3f3; } tr.failed td { background: #fde8e8; }
pre { background: #f7f7f7; padding: .8em; overflow-x: auto; font-size: .8em; }
code { background: #f3f3f3; padding: 0 .2em; }
.verdict { font-weight: bold; } .v-shown { color: #17702b; } .v-not { color: #a61b1b; }
.v-untestable { color: #8a6d00; } .links { font-size: .85em; }
canvas.view3d { border: 1px solid #eee; max-width: 100%; cursor: grab; touch-action: none; }
.swatch { display: inline-block; width: .9em; height: .9em; border: 1px solid #999;
          vertical-align: -.1em; margin: 0 .25em 0 .6em; }
.banner { background: #fff3cd; border: 2px solid #d39e00; padding: .6em 1em; font-weight: bold; }
"""


def _rel(path: Path, base: Path) -> str:
    return Path(os.path.relpath(path, base)).as_posix()


def _inline_html(text: str) -> str:
    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    t = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", t)
    return t


def _verdict_class(v: str) -> str:
    if v.startswith("shown"):
        return "v-shown"
    if v.startswith("not shown"):
        return "v-not"
    return "v-untestable"


def _markdown(b: Block, base: Path) -> list[str]:
    if isinstance(b, Heading):
        return ["#" * b.level + " " + b.text + "\n"]
    if isinstance(b, Paragraph):
        return [b.text + "\n"]
    if isinstance(b, BulletList):
        return ["\n".join(f"- {x}" for x in b.items) + "\n"]
    if isinstance(b, Figure):
        extra = " ".join(f"[{k.upper()}]({_rel(p, base)})" for k, p in b.links.items())
        return [f"![{b.caption}]({_rel(b.png, base)})\n", f"*{b.caption}* {extra}\n"]
    if isinstance(b, Table):
        out = [f"**{b.caption}**\n"] if b.caption else []
        out.append(to_markdown(b.frame, b.max_rows))
        if b.links:
            out.append("Files: " + ", ".join(f"[{k}]({_rel(p, base)})"
                                             for k, p in b.links.items()) + "\n")
        return out
    if isinstance(b, Preformatted):
        return ["```\n" + b.text.rstrip("\n") + "\n```\n"]
    if isinstance(b, Verdict):
        return [f"**Verdict: {b.verdict}.** {b.text}\n"]
    if isinstance(b, View3D):
        return [f"*{b.caption}* (Interactive 3-D view: open `index.html`.)\n"]
    if isinstance(b, Banner):
        return [f"> **Warning: {b.text}**\n"]
    raise TypeError(f"not a report block: {b!r}")


def _html(b: Block, base: Path) -> list[str]:
    if isinstance(b, Heading):
        lvl = min(max(int(b.level), 1), 6)
        anchor = re.sub(r"[^a-z0-9]+", "-", b.text.lower()).strip("-")
        return [f'<h{lvl} id="{anchor}">{_inline_html(b.text)}</h{lvl}>']
    if isinstance(b, Paragraph):
        return [f"<p>{_inline_html(b.text)}</p>"]
    if isinstance(b, BulletList):
        return ["<ul>" + "".join(f"<li>{_inline_html(x)}</li>" for x in b.items) + "</ul>"]
    if isinstance(b, Figure):
        data = base64.b64encode(Path(b.png).read_bytes()).decode("ascii")
        extra = " ".join(f'<a href="{html.escape(_rel(p, base))}">{k.upper()}</a>'
                         for k, p in b.links.items())
        return [(f'<figure><img alt="{html.escape(b.caption)}" '
                 f'src="data:image/png;base64,{data}"><figcaption>'
                 f'{_inline_html(b.caption)} <span class="links">{extra}</span>'
                 f"</figcaption></figure>")]
    if isinstance(b, Table):
        out = [f"<p><strong>{_inline_html(b.caption)}</strong></p>"] if b.caption else []
        out.append(to_html(b.frame, b.max_rows))
        if b.links:
            out.append('<p class="links">Files: ' + ", ".join(
                f'<a href="{html.escape(_rel(p, base))}">{html.escape(k)}</a>'
                for k, p in b.links.items()) + "</p>")
        return out
    if isinstance(b, Preformatted):
        return [f"<pre>{html.escape(b.text)}</pre>"]
    if isinstance(b, Verdict):
        return [(f'<p><span class="verdict {_verdict_class(b.verdict)}">Verdict: '
                 f"{html.escape(b.verdict)}.</span> {_inline_html(b.text)}</p>")]
    if isinstance(b, View3D):
        key = html.escape(f"mesh-{b.key}")
        legend = "".join(f'<span class="swatch" style="background:{html.escape(c)}"></span>'
                         f"{html.escape(lab)}" for lab, c in b.mesh["legend"])
        return [(f'<figure class="view3d"><canvas class="view3d" width="640" height="440" '
                 f'data-mesh="{key}" aria-label="{html.escape(b.caption)}"></canvas>'
                 f'<script type="application/json" id="{key}">{mesh_json(b.mesh)}</script>'
                 f"<figcaption>{_inline_html(b.caption)} Regions:{legend}</figcaption>"
                 "</figure>")]
    if isinstance(b, Banner):
        return [f'<div class="banner" role="alert">Warning: {_inline_html(b.text)}</div>']
    raise TypeError(f"not a report block: {b!r}")


def render_markdown(blocks: list[Block], base: Path) -> str:
    """``index.md`` of ``blocks``; links relative to ``base`` (the report directory)."""
    return "\n".join(line for b in blocks for line in _markdown(b, base))


def render_html(blocks: list[Block], base: Path, title: str) -> str:
    """Self-contained ``index.html`` of ``blocks``; links relative to ``base``."""
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>{html.escape(title)}</title>", f"<style>{CSS}</style></head><body>"]
    out += [line for b in blocks for line in _html(b, base)]
    if any(isinstance(b, View3D) for b in blocks):
        out.append(f"<script>{RENDERER_JS}</script>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"
