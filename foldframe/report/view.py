"""The results page: one self-contained HTML file showing runs' surfaces in time in the browser.

The page needs no server and makes no network request: three.js (from the npm
package ``three``, MIT licence beside it in ``foldframe/report/assets/``), the
page's script and style and the quantised data (:mod:`foldframe.report.view_data`)
are all inlined.  The two ES modules are given to the browser through an import
map of ``data:`` URLs, which works from ``file://``.

    write_view(open_runs("results/skull_constraint"), "view.html", claims=...)

What the page shows: every run's surface coloured by a per-vertex variable (mean
curvature by default) with one linked camera, a time slider with play/pause
(``#t=200`` in the address opens at that model time), a difference view (one
run's variable minus another's, drawn on the first one's surface), the scalar
measures' time curves with a marker at the current time, and a hypothesis'
claims with their verdicts; a fit's page (:mod:`foldframe.report.fit_view`) adds its panel.
"""
from __future__ import annotations

import base64
import html
from collections.abc import Mapping, Sequence
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING, Any

from foldframe.report.view_data import DEFAULT_MAX_VERTICES, ViewData, build_view_data

if TYPE_CHECKING:
    import xarray as xr

#: the three.js build shipped in assets/ (npm package ``three``)
THREE_VERSION = "0.170.0"

_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="foldframe (three.js {three_version})">
<title>{title}</title>
<style>{css}</style>
<script type="importmap">{importmap}</script>
</head>
<body>
<header><h1 id="title">{title}</h1><div id="info"></div><div id="note"></div></header>
<div id="controls">
  <button id="play" type="button">Play</button>
  <input id="time" type="range" min="0" max="0" step="1" value="0" aria-label="snapshot">
  <span id="time-label"></span>
  <label>colour by <select id="variable"></select></label>
  <span id="diff-controls"><label>difference of <select id="diff-kind"></select></label>
  <label>between <select id="diff-a"></select></label>
  <label>and <select id="diff-b"></select></label> <span id="diff-stat"></span></span>
</div>
<div id="error"></div>
<main>
  <div style="flex:1 1 auto;min-width:0">
    <div id="views"></div>
    <div class="bar"><canvas id="bar-main"></canvas></div>
    <div class="bar"><canvas id="bar-diff"></canvas></div>
  </div>
  <aside>
    <section id="fit-box" hidden><h2 id="fit-title">Fit</h2><canvas id="fit-loss"></canvas><div id="fit-legend"></div>
      <table id="fit-params"></table><div id="fit-summary"></div></section>
    <section><h2>Measures over time</h2><div id="curves"></div><div id="legend"></div></section>
    <section id="claims-box"><h2 id="claims-title">Claims</h2><div id="claims"></div></section>
  </aside>
</main>
<script>window.addEventListener("error", (e) => {{
  document.getElementById("error").textContent = "foldframe view could not draw the runs: " + e.message; }});</script>
<script type="application/json" id="ff-data">{data}</script>
<script type="module">{script}</script>
</body>
</html>
"""


@cache
def _asset(name: str) -> str:
    return files("foldframe.report").joinpath("assets", name).read_text(encoding="utf-8")


def _data_url(source: str) -> str:
    return "data:text/javascript;base64," + base64.b64encode(source.encode("utf-8")).decode("ascii")


def page_html(data: ViewData) -> str:
    """The HTML text of the page for quantised ``data`` (UTF-8, self-contained)."""
    import json

    importmap = json.dumps({"imports": {
        "three": _data_url(_asset("three.module.min.js")),
        "three/addons/controls/OrbitControls.js": _data_url(_asset("OrbitControls.js")),
        "foldframe/fit-panel": _data_url(_asset("fit_panel.js")),
    }})
    return _PAGE.format(three_version=THREE_VERSION, title=html.escape(str(data.payload["title"])),
                        css=_asset("view.css"), importmap=importmap,
                        data=data.to_json().replace("</", "<\\/"), script=_asset("view.js"))


def render_view(ds: xr.Dataset, claims: Sequence[Mapping[str, Any]] = (), title: str | None = None,
                max_vertices: int = DEFAULT_MAX_VERTICES) -> str:
    """The page's HTML for a result Dataset (one run, or many along ``run``); see :func:`write_view`."""
    return page_html(build_view_data(ds, claims=claims, title=title, max_vertices=max_vertices))


def write_view(ds: xr.Dataset, out: str | Path, claims: Sequence[Mapping[str, Any]] = (), title: str | None = None,
               max_vertices: int = DEFAULT_MAX_VERTICES) -> Path:
    """Write the results page for ``ds`` to ``out`` (an .html file; folders created); returns its path.

    ds : a result (``position(time, vertex, xyz)`` mm, ``faces``, per-vertex variables such as
        ``mean_curvature`` 1/mm, scalar measures), or runs combined along ``run`` (``open_runs``).
    claims : a hypothesis' verdicts, each ``{"description": str, "supported": bool, "lines": [str]}``.
    max_vertices : meshes above this many vertices are decimated for viewing (the page says so).
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render_view(ds, claims=claims, title=title, max_vertices=max_vertices), encoding="utf-8")
    return out


def open_page(path: str | Path) -> None:
    """Open a written page in the user's web browser."""
    import webbrowser

    webbrowser.open(Path(path).resolve().as_uri())


class ViewPage:
    """The page of a result, for Jupyter: shown inline (an iframe whose ``srcdoc`` is the page).

    ``ViewPage(html).save("view.html")`` writes it; ``height`` is the iframe's height in CSS pixels.
    """

    def __init__(self, page: str, height: int = 720) -> None:
        self.html = page
        self.height = height

    def _repr_html_(self) -> str:
        return (f'<iframe srcdoc="{html.escape(self.html, quote=True)}" style="width:100%;height:{self.height}px;'
                'border:1px solid #ddd" sandbox="allow-scripts"></iframe>')

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(self.html, encoding="utf-8")
        return path
