"""Mean |dihedral angle|: the per-hinge bend, which halves with h on a resolved smooth surface."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from foldframe.geometry.dihedral import dihedral_angles, mean_abs_dihedral_angle


def test_two_triangles_folded_by_a_known_angle():
    fold = 0.3
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0],
                         [0.5, -np.cos(fold), np.sin(fold)]], dtype=float)
    faces = np.array([[0, 1, 2], [1, 0, 3]])
    assert dihedral_angles(vertices, faces) == pytest.approx([fold])


def test_sphere_dihedral_halves_per_subdivision():
    means = [mean_abs_dihedral_angle(m.vertices, m.faces)
             for m in (trimesh.creation.icosphere(subdivisions=s, radius=10.0) for s in (3, 4, 5))]
    assert means[1] / means[0] == pytest.approx(0.5, abs=0.03)
    assert means[2] / means[1] == pytest.approx(0.5, abs=0.03)
