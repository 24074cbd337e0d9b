"""The memory-traffic floor: the bytes a step must move, and the machine's streaming bandwidth."""
from __future__ import annotations

import math

import numpy as np
import pytest

from foldframe.studies.memory_floor import (floor_ms, stream_bandwidth, stream_copy, stream_triad, step_bytes,
                                           surface_step_bytes, working_set_bytes)


def test_a_tetrahedron_by_hand():
    """4 vertices, 6 edges (each with its hinge), 4 faces, float64 and int64."""
    minimal = step_bytes(4, 6, 4, "minimal")
    # x, v, a read and written: 3 * 2 * 4 * 24; masses read: 4 * 8
    # edge and hinge pairs read: 2 * 6 * 16; two rest and two last-length arrays read and written: 4 * 6 * 16
    assert minimal["total"] == 3 * 2 * 4 * 24 + 4 * 8 + 2 * 6 * 16 + 4 * 6 * 16 == 1184
    paper = step_bytes(4, 6, 4, "paper")
    # plus: masses written 4 * 8; growth and rest area read and written 2 * 4 * 16; growth rate read 4 * 8;
    # faces read 4 * 24; edge faces read 6 * 16
    assert paper["total"] - minimal["total"] == 4 * 8 + 2 * 4 * 16 + 4 * 8 + 4 * 24 + 6 * 16 == 384
    assert paper["total"] == sum(v for k, v in paper.items() if k != "total")


def test_the_count_grows_linearly_with_the_mesh_and_the_dtypes():
    for model in ("minimal", "paper"):
        one = step_bytes(10_242, 30_720, 20_480, model)["total"]
        assert step_bytes(40_962, 122_880, 81_920, model)["total"] == pytest.approx(4 * one, rel=1e-3)
        assert step_bytes(2 * 10_242, 2 * 30_720, 2 * 20_480, model)["total"] == 2 * one
        single = step_bytes(10_242, 30_720, 20_480, model, float_bytes=4, index_bytes=4)["total"]
        assert single == one // 2


def test_a_surface_is_counted_with_its_own_sizes():
    from foldframe.core.surface import Surface
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=2)
    surface = Surface.from_arrays(mesh.vertices, mesh.faces)
    counted = surface_step_bytes(surface, "minimal")
    assert counted == step_bytes(surface.n_vertices, surface.edges.shape[0], surface.n_faces, "minimal")
    assert working_set_bytes(surface.n_vertices, surface.edges.shape[0]) < counted["total"]


def test_an_unknown_model_is_refused():
    with pytest.raises(ValueError, match="model = 'continuum'"):
        step_bytes(4, 6, 4, "continuum")


def test_the_stream_kernels_copy_and_add():
    b, c, a = np.arange(10.0), np.full(10, 2.0), np.zeros(10)
    stream_copy(b, a)
    assert np.array_equal(a, b)
    stream_triad(a, b, c, 3.0)
    assert np.array_equal(a, b + 6.0)


def test_the_bandwidth_is_a_positive_finite_rate():
    measured = stream_bandwidth(8 * 2**20, repeats=3, threads=1)
    for kind in ("copy", "triad"):
        assert math.isfinite(measured[kind]) and measured[kind] > 0
    assert measured["threads"] == 1 and measured["array_bytes"] == 8 * 2**20


def test_the_floor_is_bytes_over_bandwidth():
    assert floor_ms(20e6, 20.0) == pytest.approx(1.0)
    assert floor_ms(1.0, 0.0) == math.inf
