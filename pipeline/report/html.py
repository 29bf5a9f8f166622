"""Render the report document (a list of blocks) as ``index.md`` and a self-contained
``index.html`` (figures embedded as base64 PNG, tables inline, no external resources).

Blocks are tuples:

- ``("h", level, text)``: a heading;
- ``("p", text)``: a paragraph (``code`` in backticks and **bold** are rendered);
- ``("list", [text, ...])``: a bullet list;
- ``("fig", png_path, caption, {"pdf": path, ...})``: a figure;
- ``("table", DataFrame, caption, {"csv": path, ...}, max_rows)``: a table;
- ``("pre", text)``: preformatted text (e.g. the config);
- ``("verdict", verdict, text)``: a claim verdict line.
"""
from __future__ import annotations

import base64
import html
import os
import re
from pathlib import Path

from pipeline.report.tables import to_html, to_markdown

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


def render_markdown(blocks: list, base: Path) -> str:
    out: list[str] = []
    for b in blocks:
        kind = b[0]
        if kind == "h":
            out.append("#" * b[1] + " " + b[2] + "\n")
        elif kind == "p":
            out.append(b[1] + "\n")
        elif kind == "list":
            out.append("\n".join(f"- {x}" for x in b[1]) + "\n")
        elif kind == "fig":
            _, png, caption, links = b
            out.append(f"![{caption}]({_rel(png, base)})\n")
            extra = " ".join(f"[{k.upper()}]({_rel(p, base)})" for k, p in links.items())
            out.append(f"*{caption}* {extra}\n")
        elif kind == "table":
            _, df, caption, links, max_rows = b
            if caption:
                out.append(f"**{caption}**\n")
            out.append(to_markdown(df, max_rows))
            if links:
                out.append("Files: " + ", ".join(f"[{k}]({_rel(p, base)})"
                                                 for k, p in links.items()) + "\n")
        elif kind == "pre":
            out.append("```\n" + b[1].rstrip("\n") + "\n```\n")
        elif kind == "verdict":
            out.append(f"**Verdict: {b[1]}.** {b[2]}\n")
    return "\n".join(out)


def render_html(blocks: list, base: Path, title: str) -> str:
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>{html.escape(title)}</title>", f"<style>{CSS}</style></head><body>"]
    for b in blocks:
        kind = b[0]
        if kind == "h":
            lvl = min(max(int(b[1]), 1), 6)
            anchor = re.sub(r"[^a-z0-9]+", "-", b[2].lower()).strip("-")
            out.append(f'<h{lvl} id="{anchor}">{_inline_html(b[2])}</h{lvl}>')
        elif kind == "p":
            out.append(f"<p>{_inline_html(b[1])}</p>")
        elif kind == "list":
            out.append("<ul>" + "".join(f"<li>{_inline_html(x)}</li>" for x in b[1]) + "</ul>")
        elif kind == "fig":
            _, png, caption, links = b
            data = base64.b64encode(Path(png).read_bytes()).decode("ascii")
            extra = " ".join(f'<a href="{html.escape(_rel(p, base))}">{k.upper()}</a>'
                             for k, p in links.items())
            out.append(f'<figure><img alt="{html.escape(caption)}" '
                       f'src="data:image/png;base64,{data}"><figcaption>'
                       f'{_inline_html(caption)} <span class="links">{extra}</span>'
                       f"</figcaption></figure>")
        elif kind == "table":
            _, df, caption, links, max_rows = b
            if caption:
                out.append(f"<p><strong>{_inline_html(caption)}</strong></p>")
            out.append(to_html(df, max_rows))
            if links:
                out.append('<p class="links">Files: ' + ", ".join(
                    f'<a href="{html.escape(_rel(p, base))}">{html.escape(k)}</a>'
                    for k, p in links.items()) + "</p>")
        elif kind == "pre":
            out.append(f"<pre>{html.escape(b[1])}</pre>")
        elif kind == "verdict":
            out.append(f'<p><span class="verdict {_verdict_class(b[1])}">Verdict: '
                       f"{html.escape(b[1])}.</span> {_inline_html(b[2])}</p>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"
