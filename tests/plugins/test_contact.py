"""contact: the surface's node-to-triangle repulsion in a volumetric scene (only the surface nodes take
part), the preset form of Tallinen et al. 2016 in numbers, the push toward a triangle's outer side,
and pair lists that miss no pair (against a brute-force search by trimesh).

(The default form's sheets, energy gradient and registration are tested with the self-intersection
constraint's near-pair search, in test_self_intersection.py.)
"""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import Delaunay

from foldframe.core.declarations import setup_plugins
from foldframe.core.scene import Scene
from foldframe.core.state import State
from foldframe.core.surface import Surface
from foldframe.core.volume import Volume
from foldframe_plugins.contact import (ANY, MIRROR, REVERSE, Contact, ContactParams, add_contact_forces,
                                       vertex_triangle_pairs)

# Tallinen 2016 / BrainGrowth (normalised units): a = 0.01, h_c = 0.2 a, h_s = 0.6 a, k_c = 10 K, K = 5
A, H_C, H_S, K_C = 0.01, 0.002, 0.006, 50.0
PRESET = dict(spacing=A, distance=H_C / A, skin=(H_S - H_C) / A, stiffness=K_C * A ** 2 / H_C, side="outer",
              exclude="own")


def contact_on(state: State, **params) -> Contact:
    contact = Contact(ContactParams(**params))
    setup_plugins(state, [contact])
    return contact


def force_of(contact: Contact, state: State) -> np.ndarray:
    state.force[:] = 0.0
    contact.add_force(state)
    return state.force.copy()


# --------------------------------------------------------------------------
# a volumetric scene: nodes beyond the surface's take no part
# --------------------------------------------------------------------------


def ball_volume() -> Volume:
    """A Delaunay ball: 162 surface nodes (a jittered icosphere of radius ~1) and 30 interior nodes."""
    rng = np.random.default_rng(0)
    sphere = trimesh.creation.icosphere(2)
    points = np.vstack([sphere.vertices * rng.uniform(0.97, 1.0, (len(sphere.vertices), 1)),
                        rng.uniform(-0.4, 0.4, (30, 3))])
    return Volume.from_arrays(points, Delaunay(points).simplices)


def squeezed(x: np.ndarray, gap: float) -> np.ndarray:
    """``x`` flattened to a slab of thickness ``gap``: its top and bottom sheets in contact."""
    y = x * [1.0, 1.0, 0.15]
    y[:, 2] = np.sign(y[:, 2]) * np.minimum(np.abs(y[:, 2]), 0.5 * gap)
    return y


@pytest.mark.parametrize("params", [{}, PRESET], ids=["default", "preset-form"])
def test_interior_nodes_take_no_part_and_the_surface_feels_what_it_feels_alone(params):
    volume = ball_volume()
    n_s = volume.n_surface
    surface = Surface.from_arrays(volume.nodes[:n_s], volume.boundary_faces)
    h = surface.mean_edge_length()
    params = dict(params, spacing=h) if params else {}  # the preset's lengths, in this ball's size
    x_surface = squeezed(surface.vertices, 0.1 * h)
    alone = State.initial(Scene(surface=surface), positions=x_surface)

    solid = State.initial(Scene(surface=surface, volume=volume))
    # n_nodes rows, as the core will size them; each interior node sits just outside a surface
    # triangle, so it would be in contact if it took part
    faces = surface.faces[:volume.n_nodes - n_s]
    interior = x_surface[faces].mean(axis=1) + [0.0, 0.0, 0.05 * h]
    solid.position = np.vstack([x_surface, interior])
    solid.force = np.full((volume.n_nodes, 3), 7.0)
    solid.force[:n_s] = 0.0

    contact_alone, contact_solid = contact_on(alone, **params), contact_on(solid, **params)
    expected = force_of(contact_alone, alone)
    contact_solid.add_force(solid)
    assert contact_solid.n_contacts == contact_alone.n_contacts > 50
    assert np.array_equal(solid.force[:n_s], expected)
    assert (solid.force[n_s:] == 7.0).all()  # interior rows neither read nor written
    rows_alone, rows_solid = np.zeros(n_s), np.zeros(volume.n_nodes)
    contact_alone.add_stiffness(alone, rows_alone)
    contact_solid.add_stiffness(solid, rows_solid)
    assert np.array_equal(rows_solid[:n_s], rows_alone) and not rows_solid[n_s:].any()
    if not params:
        assert contact_solid.energy(solid) == contact_alone.energy(alone) > 0.0


# --------------------------------------------------------------------------
# the preset's numbers on two tetrahedra, one's apex over the other's top face
# --------------------------------------------------------------------------

L = 0.05  # edge of the tetrahedra: 5 a, so only the apex is within h_c of anything
WEIGHTS = np.array([0.5, 0.3, 0.2])  # the apex lies over this point of the top face


def two_tetrahedra(height: float) -> State:
    """Tet A with its top face (vertices 0, 1, 2) in the plane z = 0 (outward normal +z); tet B with
    its apex (vertex 4) at ``height`` above the point of weights WEIGHTS of that face."""
    top = np.array([[0.0, 0.0, 0.0], [L, 0.0, 0.0], [0.5 * L, 0.8 * L, 0.0]])
    apex = WEIGHTS @ top + [0.0, 0.0, height]
    angles = np.array([0.0, 2.1, 4.2])
    base = apex + np.column_stack([L * np.cos(angles), L * np.sin(angles), np.full(3, L)])
    vertices = np.vstack([top, top.mean(axis=0) - [0.0, 0.0, L], apex, base])
    faces = np.array([[0, 1, 2], [1, 0, 3], [2, 1, 3], [0, 2, 3], [5, 6, 7], [6, 5, 4], [7, 6, 4], [5, 7, 4]])
    return State.initial(Scene(surface=Surface.from_arrays(vertices, faces)))


def test_the_preset_form_gives_the_preset_force_on_a_node_over_a_triangle():
    r = 0.25 * H_C
    state = two_tetrahedra(r)
    contact = contact_on(state, **PRESET)
    assert contact.contact_distance == pytest.approx(H_C, rel=1e-15)
    assert contact.skin_distance + contact.contact_distance == pytest.approx(H_S, rel=1e-15)
    f = force_of(contact, state)
    assert contact.n_contacts == 1
    push = (H_C - r) / H_C * K_C * A ** 2  # VOLUME.md, "Contact"
    assert push == pytest.approx(0.00375)
    assert f[4] == pytest.approx([0.0, 0.0, push], rel=1e-13, abs=1e-12 * push)
    assert f[:3] == pytest.approx(-WEIGHTS[:, None] * [0.0, 0.0, push], rel=1e-13, abs=1e-12 * push)
    assert not f[[3, 5, 6, 7]].any()


@pytest.mark.parametrize("side, reflection, sign", [("outer", "mirror", 1.0), ("outer", "reverse", 1.0),
                                                   ("any", "mirror", -1.0)])
def test_a_node_gone_through_a_triangle_is_pushed_back_to_its_outer_side(side, reflection, sign):
    r = 0.25 * H_C
    state = two_tetrahedra(-r)  # B's apex is inside A, just under its top face
    f = force_of(contact_on(state, **dict(PRESET, side=side, reflection=reflection)), state)
    push = (H_C - r) / H_C * K_C * A ** 2
    assert f[4] == pytest.approx([0.0, 0.0, sign * push], rel=1e-13, abs=1e-12 * push)
    assert f.sum(axis=0) == pytest.approx(np.zeros(3), abs=1e-18)


@pytest.mark.parametrize("turn, direction", [(MIRROR, [0.0, -0.6, 0.8]), (REVERSE, [0.0, 0.6, 0.8]),
                                             (ANY, [0.0, -0.6, -0.8])], ids=["mirror", "reverse", "any"])
def test_the_outer_side_push_near_an_edge_is_mirrored_or_reversed(turn, direction):
    """Closest point on edge 01 (its midpoint), the node below the plane and off the edge: mirrored,
    the push keeps its part along the plane (away from the edge) and turns its normal part outward;
    reversed, it points at the closest point; both push outward."""
    x = np.array([[0.0, 0.0, 0.0], [L, 0.0, 0.0], [0.5 * L, 0.8 * L, 0.0], [0.5 * L, -0.0003, -0.0004]])
    faces = np.array([[0, 1, 2]])
    vt = np.array([[3, 0]])
    r = 0.0005
    k = K_C * A ** 2 / H_C
    f = np.zeros((4, 3))
    assert add_contact_forces(x, faces, vt, k, H_C, f, turn) == 1
    push = k * (H_C - r) * np.array(direction)
    assert f[3] == pytest.approx(push, rel=1e-12)
    assert f[0] == pytest.approx(-0.5 * push, rel=1e-12) and f[1] == pytest.approx(-0.5 * push, rel=1e-12)
    assert not f[2].any()


def test_a_node_on_the_triangle_is_pushed_along_its_outward_normal_on_the_outer_side_only():
    x = np.array([[0.0, 0.0, 0.0], [L, 0.0, 0.0], [0.5 * L, 0.8 * L, 0.0], [0.5 * L, 0.3 * L, 0.0]])
    faces, vt, k = np.array([[0, 1, 2]]), np.array([[3, 0]]), 2.5
    for turn, push in ((MIRROR, k * H_C), (REVERSE, k * H_C), (ANY, 0.0)):
        f = np.zeros((4, 3))
        assert add_contact_forces(x, faces, vt, k, H_C, f, turn) == (turn != ANY)
        assert f[3] == pytest.approx([0.0, 0.0, push], rel=1e-15)
        assert f.sum(axis=0) == pytest.approx(np.zeros(3), abs=1e-15 * k * H_C)


def test_outer_side_contact_from_outside_is_the_plain_push_and_from_inside_pulls_the_walls_together():
    """Two spheres touching from outside: every pair is on its triangle's outer side, so 'outer' and
    'any' are the same force.  A flattened sphere's sheets meet from inside (each vertex on the inner
    side of the other sheet's triangles): 'outer' takes the sheets for gone through each other."""
    ball = trimesh.creation.icosphere(2)
    h = Surface.from_arrays(ball.vertices, ball.faces).mean_edge_length()
    shift = [2.0 + 0.1 * h, 0.0, 0.0]
    two = Surface.from_arrays(np.vstack([ball.vertices, ball.vertices + shift]),
                              np.vstack([ball.faces, ball.faces + len(ball.vertices)]))
    forces = {}
    for side in ("any", "outer"):
        state = State.initial(Scene(surface=two))
        contact = contact_on(state, side=side)
        forces[side] = force_of(contact, state)
        assert contact.n_contacts > 0
    assert np.array_equal(forces["outer"], forces["any"])

    flat = State.initial(Scene(surface=Surface.from_arrays(ball.vertices, ball.faces)),
                         positions=squeezed(ball.vertices, 0.1 * h))
    top = flat.position[:, 2] > 0
    for side, sign in (("any", 1.0), ("outer", -1.0)):
        f = force_of(contact_on(flat, side=side), flat)
        assert sign * f[top, 2].sum() > 0 and sign * f[~top, 2].sum() < 0


def test_the_outer_side_has_no_energy():
    state = two_tetrahedra(0.25 * H_C)
    assert contact_on(state, **PRESET).energy(state) is None
    assert contact_on(state, **dict(PRESET, side="any")).energy(state) > 0.0


# --------------------------------------------------------------------------
# the pair lists miss nothing
# --------------------------------------------------------------------------


def brute_force_pairs(x: np.ndarray, faces: np.ndarray, distance: float) -> set[tuple[int, int]]:
    """Every (vertex, face) closer than ``distance``, the face not containing the vertex (trimesh's
    closest points over all vertex-face combinations)."""
    v, t = np.meshgrid(np.arange(len(x)), np.arange(len(faces)), indexing="ij")
    v, t = v.ravel(), t.ravel()
    keep = ~(faces[t] == v[:, None]).any(axis=1)
    v, t = v[keep], t[keep]
    closest = trimesh.triangles.closest_point(x[faces[t]], x[v])
    near = np.linalg.norm(closest - x[v], axis=1) < distance
    return set(zip(v[near].tolist(), t[near].tolist()))


def crumpled_sphere(seed: int) -> tuple[np.ndarray, Surface]:
    ball = trimesh.creation.icosphere(2)
    surface = Surface.from_arrays(ball.vertices, ball.faces)
    h = surface.mean_edge_length()
    x = ball.vertices + np.random.default_rng(seed).normal(0.0, 0.35 * h, ball.vertices.shape)
    return x, surface


@pytest.mark.parametrize("seed", [0, 1])
def test_the_preset_candidates_are_every_triangle_within_h_s_not_holding_the_node(seed):
    x, surface = crumpled_sphere(seed)
    h_s = 0.6 * surface.mean_edge_length()
    pairs = vertex_triangle_pairs(x, surface.faces, surface.edges, h_s)
    found = set(map(tuple, pairs.tolist()))
    assert len(found) == len(pairs)  # each pair once
    expected = brute_force_pairs(x, surface.faces, h_s)
    assert len(expected) > 300
    assert found == expected


def test_the_pair_list_holds_every_contact_while_the_surface_moves():
    """A random walk of the crumpled sphere's vertices (drifts beyond skin/2, so the list is rebuilt):
    at every step each pair within the contact distance is in the list."""
    x, surface = crumpled_sphere(2)
    state = State.initial(Scene(surface=surface), positions=x)
    h = surface.mean_edge_length()
    contact = contact_on(state, **dict(PRESET, spacing=h))
    rng = np.random.default_rng(3)
    for _ in range(12):
        state.position += rng.normal(0.0, 0.08 * h, state.position.shape)
        force_of(contact, state)
        held = set(map(tuple, contact._vt.tolist()))
        touching = brute_force_pairs(state.position, surface.faces, contact.contact_distance)
        assert touching <= held
        assert contact.n_contacts == len(touching)
    assert contact.n_rebuilds > 2


def test_own_leaves_out_only_the_nodes_own_triangles():
    """A flat tetrahedron: its apex over the opposite face, which touches each of the apex's three
    faces.  'touching' (the self-intersection constraint's rule) leaves that pair out; 'own' (the
    preset's) keeps it."""
    top = np.array([[0.0, 0.0, 0.0], [L, 0.0, 0.0], [0.5 * L, 0.8 * L, 0.0]])
    vertices = np.vstack([top, WEIGHTS @ top + [0.0, 0.0, 0.25 * H_C]])
    faces = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]])
    state = State.initial(Scene(surface=Surface.from_arrays(vertices, faces)))
    assert contact_on(state, **PRESET).n_near_pairs == 1
    assert contact_on(state, **dict(PRESET, exclude="touching")).n_near_pairs == 0
