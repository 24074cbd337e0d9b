"""The page's data: quantisation error, decimation that follows the run's vertices, and the size budget."""
from __future__ import annotations

import base64

import numpy as np
import pytest
from folding_data import folding_runs

from foldframe.errors import FoldframeError
from foldframe.report.view import render_view
from foldframe.report.view_data import build_view_data, cluster_vertices, dequantise, quantise

MB = 1e6


def test_quantised_values_are_within_half_a_step():
    values = np.random.default_rng(0).normal(size=10_000)
    lo, hi = values.min(), values.max()
    back = dequantise(quantise(values, lo, hi), lo, hi)
    assert np.abs(back - values).max() <= 0.5 * (hi - lo) / 65534 * (1 + 1e-9)
    assert np.isnan(dequantise(quantise(np.array([np.nan]), lo, hi), lo, hi)).all()


def test_positions_decode_to_the_run_within_a_micrometre(skull_like):
    payload = build_view_data(skull_like).payload
    lo, hi = (np.asarray(b) for b in payload["box"])
    codes = np.frombuffer(base64.b64decode(payload["runs"][0]["positions"]), dtype="<u2").reshape(21, -1, 3)
    decoded = np.stack([dequantise(codes[..., k], lo[k], hi[k]) for k in range(3)], axis=-1)
    assert np.abs(decoded - skull_like.position.values[0]).max() < 1e-3  # mm; the box is ~80 mm wide


def test_a_large_mesh_is_decimated_and_the_page_says_so():
    ds = folding_runs(subdivisions=4, n_times=3)                  # 2,562 vertices
    data = build_view_data(ds, max_vertices=1000)
    assert data.n_vertices <= 1000 < data.n_vertices_original == 2562
    assert data.payload["decimated"]
    faces = np.frombuffer(base64.b64decode(data.payload["faces"]), dtype="<u2").reshape(-1, 3)
    assert faces.max() < data.n_vertices and len(faces) > 1.5 * data.n_vertices  # still a closed-ish surface


def test_clustering_keeps_existing_vertices_and_drops_degenerate_triangles():
    ds = folding_runs(subdivisions=3, n_times=1)
    positions, faces = ds.position.values[0, 0], ds.faces.values
    keep, new_faces = cluster_vertices(positions, faces, 200)
    assert len(keep) <= 200 and len(np.unique(keep)) == len(keep)
    assert (new_faces[:, 0] != new_faces[:, 1]).all() and (new_faces[:, 1] != new_faces[:, 2]).all()


@pytest.mark.slow
def test_the_skull_hypothesis_page_is_under_15_MB():
    ds = folding_runs(subdivisions=5, n_times=21)                 # 3 runs, 10,242 vertices, 21 snapshots
    size = len(render_view(ds).encode())
    assert size < 15 * MB
    assert size / 3 < 5 * MB                                     # the budget per run that 21 runs must keep


def test_runs_on_different_meshes_are_refused():
    ds = folding_runs(n_times=2)
    ds = ds.assign(faces=ds.faces.expand_dims(run=ds.run.values))
    with pytest.raises(FoldframeError, match="do not share one mesh"):
        build_view_data(ds)
