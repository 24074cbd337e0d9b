"""The results page in a real headless browser: it loads offline, draws every run, follows the time
slider and ``#t=``, labels the runs, and the difference of a run with itself is zero."""
from __future__ import annotations

import numpy as np
import pytest

from foldframe.report.view import write_view

CLAIMS = [{"description": "a static skull folds the cortex more than no skull (final 3D GI)", "supported": True,
           "lines": ["ok  skull_mode=static: 1.1000 > skull_mode=none: 1.0000"]}]
#: a canvas whose luminance varies less than this (0..255 scale, variance) shows nothing
BLANK_VARIANCE = 20.0

PIXELS = """() => [...document.querySelectorAll('canvas.view')].map((c) => {
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  const lum = new Float64Array(d.length / 4);
  for (let i = 0; i < lum.length; i++) lum[i] = 0.299 * d[4 * i] + 0.587 * d[4 * i + 1] + 0.114 * d[4 * i + 2];
  return Array.from(lum);
})"""


@pytest.fixture(scope="module")
def page_url(skull_like, tmp_path_factory):
    path = write_view(skull_like, tmp_path_factory.mktemp("view") / "view.html", claims=CLAIMS)
    return path.resolve().as_uri()


def open_page(browser, url):
    """A page at ``url`` with its requests and console errors recorded, drawn at least once."""
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    page.requests, page.errors = [], []
    page.on("request", lambda r: page.requests.append(r.url))
    page.on("console", lambda m: page.errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    page.goto(url)
    page.wait_for_function("window.foldframeView && window.foldframeView.frames > 0", timeout=30_000)
    return page


def pixels(page) -> list[np.ndarray]:
    return [np.asarray(p) for p in page.evaluate(PIXELS)]


def redrawn(page, before: int) -> None:
    page.wait_for_function(f"window.foldframeView.frames > {before}", timeout=10_000)


def test_page_loads_from_file_without_network_or_console_errors(browser, page_url):
    page = open_page(browser, page_url)
    try:
        assert page.errors == []
        assert all(url.startswith(("file:", "data:")) for url in page.requests), page.requests
        assert page.requests[0].startswith("file:")
    finally:
        page.close()


def test_every_canvas_shows_a_surface(browser, page_url):
    page = open_page(browser, page_url)
    try:
        images = pixels(page)
        assert len(images) == 4  # three runs and the difference view
        for image in images:
            assert image.var() > BLANK_VARIANCE
    finally:
        page.close()


def test_three_runs_are_labelled_by_their_coordinates(browser, page_url):
    page = open_page(browser, page_url)
    try:
        labels = page.locator(".cell:not(.diff) .label .name").all_inner_texts()
        assert labels == ["skull_mode=static", "skull_mode=none", "skull_mode=dynamic"]
        assert "1 of 1 supported" in page.locator("#claims-title").inner_text()
    finally:
        page.close()


def test_moving_the_time_slider_changes_the_pixels(browser, page_url):
    page = open_page(browser, page_url + "#t=0")
    try:
        start = pixels(page)
        frames = page.evaluate("window.foldframeView.frames")
        page.locator("#time").focus()
        page.keyboard.press("End")
        redrawn(page, frames)
        end = pixels(page)
        assert "t = 200" in page.locator("#time-label").inner_text()
        assert np.abs(end[0] - start[0]).mean() > 1.0      # the static run folds
        assert page.evaluate("location.hash") == "#t=200"
    finally:
        page.close()


def test_dragging_one_view_turns_every_view(browser, page_url):
    page = open_page(browser, page_url + "#t=200")
    try:
        before = pixels(page)
        frames = page.evaluate("window.foldframeView.frames")
        box = page.locator("canvas.view").first.bounding_box()
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        page.mouse.move(x, y)
        page.mouse.down()
        page.mouse.move(x + 120, y + 40, steps=6)
        page.mouse.up()
        redrawn(page, frames)
        after = pixels(page)
        assert all(np.abs(a - b).mean() > 1.0 for a, b in zip(after, before))  # one camera for all four
    finally:
        page.close()


def test_play_goes_through_the_snapshots(browser, page_url):
    page = open_page(browser, page_url + "#t=0")
    try:
        page.click("#play")
        page.wait_for_function("window.foldframeView.state.t >= 2", timeout=10_000)
        page.click("#play")
        assert page.locator("#play").inner_text() == "Play"
    finally:
        page.close()


def test_address_fragment_opens_at_that_time(browser, page_url):
    images = {}
    for t in (0, 200):
        page = open_page(browser, f"{page_url}#t={t}")
        try:
            assert page.locator("#time-label").inner_text().startswith(f"t = {t}")
            images[t] = pixels(page)
        finally:
            page.close()
    assert np.abs(images[200][0] - images[0][0]).mean() > 1.0
    # the run without folding only grows: its picture changes too, but less than the folding one's
    assert np.abs(images[200][1] - images[0][1]).mean() < np.abs(images[200][0] - images[0][0]).mean()


def test_difference_of_a_run_with_itself_is_zero(browser, page_url):
    page = open_page(browser, page_url + "#t=200")
    try:
        assert page.evaluate("window.foldframeView.diffMaxAbs") > 0.1  # static minus none: folds
        frames = page.evaluate("window.foldframeView.frames")
        page.select_option("#diff-a", "0")
        page.select_option("#diff-b", "0")
        redrawn(page, frames)
        assert page.evaluate("window.foldframeView.diffMaxAbs") == 0
        assert "max |\u0394| = 0 1/mm" in page.locator("#diff-stat").inner_text()
        rgb = np.asarray(page.evaluate("""() => { const c = document.querySelector('canvas.view.diff');
            return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data); }""")).reshape(-1, 4)
        surface = rgb[(rgb[:, :3] < 250).any(axis=1), :3].astype(float)
        assert len(surface) > 1000
        # zero everywhere: the colour map's neutral middle, shaded grey (no purple nor orange)
        assert np.percentile(np.abs(surface[:, 0] - surface[:, 2]), 99) < 12
    finally:
        page.close()


def test_a_decimated_mesh_is_said_so_on_the_page(browser, tmp_path):
    from folding_data import folding_runs

    path = write_view(folding_runs(subdivisions=4, n_times=3), tmp_path / "big.html", max_vertices=1000)
    page = open_page(browser, path.resolve().as_uri())
    try:
        note = page.locator("#note").inner_text()
        assert note.startswith("Meshes decimated for viewing: 2,562 \u2192 ") and "limit 1,000" in note
        assert all(image.var() > BLANK_VARIANCE for image in pixels(page))
    finally:
        page.close()


def test_notebook_view_shows_the_page_in_an_iframe(browser, skull_like):
    html = skull_like.foldframe.view(claims=CLAIMS)._repr_html_()
    assert html.startswith("<iframe srcdoc=")
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        page.set_content(html)
        frame = page.frame_locator("iframe")
        frame.locator("canvas.view").first.wait_for(timeout=30_000)
        inner = page.frames[1]
        inner.wait_for_function("window.foldframeView && window.foldframeView.frames > 0", timeout=30_000)
        assert inner.evaluate("document.querySelectorAll('canvas.view').length") == 4
        assert errors == []
    finally:
        page.close()
