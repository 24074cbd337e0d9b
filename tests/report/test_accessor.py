"""``ds.foldframe.view()``: the results page for a notebook, as an iframe, or saved as a file."""
from __future__ import annotations

import html

import foldframe.report  # noqa: F401  (registers ds.foldframe)


def test_view_is_an_iframe_holding_the_whole_page(skull_like, tmp_path):
    view = skull_like.foldframe.view(height=500)
    shown = view._repr_html_()
    assert shown.startswith('<iframe srcdoc="') and "height:500px" in shown
    page = html.unescape(shown.split('srcdoc="', 1)[1].split('" style=', 1)[0])
    assert page == view.html and page.startswith("<!doctype html>")
    assert view.save(tmp_path / "page.html").read_text() == view.html


def test_a_single_run_dataset_has_the_view_too(skull_like):
    one = skull_like.isel(run=1).drop_vars(["run", "skull_mode", "status"]).assign_attrs(title="none")
    assert '"n_valid":21' in one.foldframe.view().html
