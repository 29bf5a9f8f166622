"""The report document: a list of typed blocks that the renderers
(:func:`pipeline.report.html.render_markdown`, :func:`pipeline.report.html.render_html`)
turn into ``index.md`` and ``index.html``."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd


@dataclass(frozen=True)
class Heading:
    level: int  # 1 (title) .. 6
    text: str


@dataclass(frozen=True)
class Paragraph:
    text: str  # ``code`` in backticks and **bold** are rendered


@dataclass(frozen=True)
class BulletList:
    items: list[str]


@dataclass(frozen=True)
class Figure:
    png: Path
    caption: str
    links: dict[str, Path] = field(default_factory=dict)  # e.g. {"pdf": path}


@dataclass(frozen=True)
class Table:
    frame: pd.DataFrame
    caption: str = ""
    links: dict[str, Path] = field(default_factory=dict)  # e.g. {"csv": path, ...}
    max_rows: int | None = None  # rows shown inline (the files hold every row)


@dataclass(frozen=True)
class Preformatted:
    text: str  # e.g. the config


@dataclass(frozen=True)
class Verdict:
    verdict: str  # a claim's verdict (shown / not shown / not testable ...)
    text: str


@dataclass(frozen=True)
class View3D:
    key: str  # unique in the page (an HTML id)
    mesh: dict  # pipeline.report.view3d.spatial_mesh
    caption: str


@dataclass(frozen=True)
class Banner:
    text: str  # a warning shown above everything (e.g. an incomplete dataset)


Block = Heading | Paragraph | BulletList | Figure | Table | Preformatted | Verdict | View3D | Banner
