"""The icosphere cache gives trimesh's arrays bit for bit, and later calls need no trimesh."""
import builtins
import sys

import numpy as np
import pytest
import trimesh

from foldframe.io.icosphere_cache import cached_icosphere


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FOLDFRAME_CACHE_DIR", str(tmp_path))
    return tmp_path


def test_the_cached_sphere_is_trimeshs_and_the_second_call_reads_it_without_trimesh(empty_cache, monkeypatch):
    vertices, faces = cached_icosphere(3)
    sphere = trimesh.creation.icosphere(subdivisions=3)
    np.testing.assert_array_equal(vertices, sphere.vertices)
    np.testing.assert_array_equal(faces, sphere.faces)
    assert vertices.dtype == np.float64 and faces.dtype == np.int64 and faces.shape == (1280, 3)
    assert len(list((empty_cache / "icospheres").glob("icosphere_3_*.npz"))) == 1

    real_import = builtins.__import__

    def no_trimesh(name, *args, **kwargs):
        if name == "trimesh":
            raise AssertionError("trimesh imported for a cached sphere")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "trimesh")
    monkeypatch.setattr(builtins, "__import__", no_trimesh)
    again_vertices, again_faces = cached_icosphere(3)
    np.testing.assert_array_equal(again_vertices, vertices)
    np.testing.assert_array_equal(again_faces, faces)


def test_a_damaged_cache_file_is_made_again(empty_cache):
    first = cached_icosphere(2)[0]
    (path,) = (empty_cache / "icospheres").glob("icosphere_2_*.npz")
    path.write_bytes(b"not a numpy file")
    np.testing.assert_array_equal(cached_icosphere(2)[0], first)
    with np.load(path) as data:  # and written back whole
        np.testing.assert_array_equal(data["vertices"], first)
