"""Element kinds: a new kind is one entry of ELEMENT_KINDS and one of ELEMENT_SETS, not new machinery."""
from __future__ import annotations

import numpy as np
from numba import njit

from foldframe.core.fusion.fused_pass import FusedPass
from foldframe.core.fusion.kinds import ELEMENT_KINDS, corner_kind
from foldframe.core.fusion.terms import ELEMENT_SETS, ElementSet, ElementTerm
from foldframe.testing import make_state


@njit(cache=True)
def corner_springs(e, c0, c1, c2, c3, a1x, a1y, a1z, a2x, a2y, a2z, a3x, a3y, a3z, data):
    k, = data  # E = k (|a1|^2 + |a2|^2 + |a3|^2) / 2 over the three edge vectors from corner 0
    return -k * a1x, -k * a1y, -k * a1z, -k * a2x, -k * a2y, -k * a2z, -k * a3x, -k * a3y, -k * a3z


def four_corner_rows(state) -> np.ndarray:
    """Each face with the tip of its first edge's other face: four vertices per element."""
    surface = state.surface
    return np.ascontiguousarray(np.column_stack([surface.faces, surface.hinges[surface.face_edges[:, 0], 0]]))


def test_a_kind_with_four_corners_is_one_entry_of_each_table(monkeypatch):
    monkeypatch.setitem(ELEMENT_KINDS, "four-corners", corner_kind("four-corners", 4))
    monkeypatch.setitem(ELEMENT_SETS, "quads-for-test", ElementSet("quads-for-test", "four-corners", four_corner_rows))
    state = make_state(subdivisions=2)
    fused = FusedPass("quads-for-test", [ElementTerm("quads-for-test", lambda: (0.5,), force=corner_springs)],
                      ["springs"])
    state.force.fill(0.0)
    fused.run(state, do_update=False, forward=True, do_force=True)
    x, rows = state.position, four_corner_rows(state)
    expected = np.zeros_like(x)
    for k in (1, 2, 3):
        a = x[rows[:, k]] - x[rows[:, 0]]
        np.add.at(expected, rows[:, k], -0.5 * a)
        np.add.at(expected, rows[:, 0], 0.5 * a)
    np.testing.assert_allclose(state.force, expected, rtol=0, atol=1e-13 * np.abs(expected).max())

