"""A fit's results page: the target beside the best fit with one camera, their distance per vertex,
the loss over evaluations and the parameter table; in a real headless Chromium.

The runs are made here (``folding_runs``: the static-skull-like run as the target, the half-folding
one as the best fit), the fit's record is a hand-written ``fit.json`` of six evaluations.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from test_view import BLANK_VARIANCE, open_page, pixels, redrawn

from foldframe.errors import FoldframeError
from foldframe.report.fit_view import build_fit_view, fit_panel, pair_dataset, write_fit_view

TIMES = [100.0, 150.0, 200.0]
M, K = "forces.logistic-growth.m", "forces.logistic-growth.k"
RECORD = {
    "name": "twin", "coords": {M: "logistic_growth_m", K: "logistic_growth_k"},
    "fit": {"parameters": {M: [0.005, 0.04], K: [1.2, 2.5]}, "start": {M: 0.01, K: 2.0},
            "target": {"store": "target.zarr", "at": TIMES}, "loss": [{"kind": "vertex-distance", "smooth": 5.0}]},
    "baseline_loss": 120.0,
    "evaluations": [{"index": i, "phase": phase, "loss": loss, "error": None if math.isfinite(loss) else "crumpled"}
                    for i, (phase, loss) in enumerate([("search", 14.0), ("search", math.inf), ("search", 3.0),
                                                       ("search", 1.8), ("noise", 2.0), ("curvature", 2.6)])],
    "summary": {"best_index": 3, "best_params": {M: 0.021, K: 1.46}, "best_loss": 1.8, "loss_noise": 0.16,
                "baseline_loss": 120.0, "credited": True, "uncertainty": {M: 0.0018, K: 0.042}, "n_runs": 6,
                "runs_ran": 6, "stopped": "budget of 4 evaluations spent"},
}


def one_run(runs, i):
    """Run ``i`` of ``folding_runs`` as a single run's Dataset (no ``run`` dimension)."""
    return runs.isel(run=i).drop_vars(["run", "skull_mode", "status"])


@pytest.fixture(scope="module")
def pair(skull_like):
    return one_run(skull_like, 0), one_run(skull_like, 2)  # folds of amplitude 1 and 0.5


@pytest.fixture(scope="module")
def page_url(pair, tmp_path_factory):
    target, best = pair
    smoothed = np.full((len(TIMES), target.sizes["vertex"]), 0.25)
    smoothed[:, 0] = [0.5, 1.0, 1.5]  # a made-up smoothed distance: the largest at vertex 0
    path = write_fit_view(RECORD, target, best, TIMES, tmp_path_factory.mktemp("fit") / "fit.html",
                          loss_distance=smoothed, smooth_mm=5.0)
    return path.resolve().as_uri()


def test_the_panel_has_every_evaluation_and_a_row_per_parameter():
    panel = fit_panel(RECORD)
    assert [e["loss"] for e in panel["evaluations"]] == [14.0, None, 3.0, 1.8, 2.0, 2.6]  # failed: None
    assert panel["best_n"] == 4 and panel["credited"] is True and panel["baseline_loss"] == 120.0
    assert [(r["name"], r["low"], r["high"], r["start"], r["best"], r["uncertainty"]) for r in panel["rows"]] == [
        ("logistic_growth_m", 0.005, 0.04, 0.01, 0.021, 0.0018), ("logistic_growth_k", 1.2, 2.5, 2.0, 1.46, 0.042)]


def test_an_unfinished_fit_has_no_best_yet():
    panel = fit_panel({**RECORD, "summary": {}})
    assert panel["best_n"] is None and panel["best_loss"] is None and panel["stopped"] == "not finished"
    assert all(r["best"] is None and r["uncertainty"] is None for r in panel["rows"])


def test_the_pair_holds_both_runs_at_the_compared_times(pair):
    target, best = pair
    ds = pair_dataset(target, best, TIMES)
    assert list(ds.run.values) == ["target", "best fit"] and list(ds.time.values) == TIMES
    np.testing.assert_array_equal(ds.position.sel(run="best fit").values, best.position.sel(time=TIMES).values)


def test_a_time_that_is_no_snapshot_or_another_mesh_is_one_line(pair, skull_like):
    target, best = pair
    with pytest.raises(FoldframeError, match="has no snapshot at t = 105"):
        pair_dataset(target, best, [105.0])
    coarse = best.isel(vertex=slice(0, 100))
    with pytest.raises(FoldframeError, match="do not share the mesh"):
        pair_dataset(target, coarse, TIMES)
    with pytest.raises(FoldframeError, match=r"loss_distance has shape \(2, 642\)"):
        build_fit_view(RECORD, target, best, TIMES, loss_distance=np.zeros((2, 642)))


def _distance(pair, t):
    target, best = pair
    return np.linalg.norm(best.position.sel(time=t).values - target.position.sel(time=t).values, axis=1)


def test_the_page_shows_target_best_and_their_distance_with_the_fit_panel(browser, page_url, pair):
    page = open_page(browser, page_url + "#t=200")
    try:
        assert page.errors == [] and all(u.startswith(("file:", "data:")) for u in page.requests)
        assert page.locator(".cell:not(.diff) .label .name").all_inner_texts() == ["target", "best fit"]
        assert all(image.var() > BLANK_VARIANCE for image in pixels(page))  # target, best fit, distance
        assert page.evaluate("window.foldframeView.state.diffKind") == "loss"  # it opens on what the loss sees
        frames = page.evaluate("window.foldframeView.frames")
        page.select_option("#diff-kind", "distance")
        redrawn(page, frames)
        # the raw distance per vertex, max |x_best - x_target| (of 16-bit positions)
        assert page.evaluate("window.foldframeView.diffMaxAbs") == pytest.approx(_distance(pair, 200.0).max(),
                                                                                  abs=0.005)
        assert "distance: target \u2194 best fit" in page.locator(".cell.diff .label").inner_text()
        rows = page.locator("#fit-params tbody tr").all_inner_texts()
        assert rows[0].split("\t") == ["logistic_growth_m", "0.00500\u20130.0400", "0.0100", "0.02100 \u00b1 0.00180 (9%)"]
        assert "credited" in page.locator("#fit-summary").inner_text()
        loss = np.asarray(page.evaluate("""() => { const c = document.getElementById('fit-loss');
            return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data); }""")).reshape(-1, 4)
        assert (loss[:, 3] > 0).sum() > 2000  # drawn: axes, points, lines
    finally:
        page.close()


def test_the_distance_of_a_run_with_itself_is_zero_and_the_loss_distance_is_the_one_given(browser, page_url, pair):
    page = open_page(browser, page_url + "#t=100")
    try:
        frames = page.evaluate("window.foldframeView.frames")
        page.select_option("#diff-b", "0")
        redrawn(page, frames)
        assert page.evaluate("window.foldframeView.diffMaxAbs") == 0
        frames = page.evaluate("window.foldframeView.frames")
        page.select_option("#diff-b", "1")
        redrawn(page, frames)
        assert page.evaluate("window.foldframeView.diffMaxAbs") == pytest.approx(0.5, abs=1e-4)  # vertex 0 at t = 100
        assert "smoothed distance (5 mm, the loss)" in page.locator(".cell.diff .label").inner_text()
    finally:
        page.close()


def test_the_fit_page_data_is_json_with_the_panel(pair):
    target, best = pair
    data = build_fit_view(RECORD, target, best, TIMES)
    payload = json.loads(data.to_json())
    assert payload["difference"] == "distance" and "loss_distance" not in payload  # none given: the raw one
    assert payload["fit"]["evaluations"][1]["loss"] is None and data.n_runs == 2
