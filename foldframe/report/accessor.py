"""``ds.foldframe``: the results page of a Dataset, inline in Jupyter.

    from foldframe.experiments.results import open_runs
    ds = open_runs("results/skull_constraint")
    ds.foldframe.view()                   # the page in the notebook (an iframe)
    ds.foldframe.view().save("view.html")  # the same page as a file

Registered when ``foldframe.report`` is imported (``open_run`` / ``open_runs`` import it).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import xarray as xr

from foldframe.report.view import ViewPage, render_view
from foldframe.report.view_data import DEFAULT_MAX_VERTICES


@xr.register_dataset_accessor("foldframe")
class FoldframeAccessor:
    """foldframe's views of a result Dataset (one run, or runs along ``run``)."""

    def __init__(self, ds: xr.Dataset) -> None:
        self._ds = ds

    def view(self, claims: Sequence[Mapping[str, Any]] = (), title: str | None = None,
             max_vertices: int = DEFAULT_MAX_VERTICES, height: int = 720) -> ViewPage:
        """The results page (see :func:`foldframe.report.view.write_view`), shown inline by Jupyter;
        ``height`` of the iframe in CSS pixels."""
        return ViewPage(render_view(self._ds, claims=claims, title=title, max_vertices=max_vertices), height=height)
