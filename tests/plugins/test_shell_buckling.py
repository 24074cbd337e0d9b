"""The continuum shell's key property: a sphere on a foundation, growing uniformly against a fixed
reference, buckles at the classical wavelength and the classical strain, at two resolutions.

Linear bifurcation analysis of the discrete model: for a growth ``g`` (rest lengths x (1 + g), rest
areas x (1 + g)^2) the sphere takes its radially symmetric equilibrium (the radius where the radial
force sum vanishes); the stiffness ``K`` there (membrane exact, shell-bending exact because every
dihedral angle is still its rest angle, foundation exact) is positive definite until the onset
growth ``g_c``, where its lowest normal mode crosses zero (a secant search on ``g``).  That mode's
spherical-harmonic degree ``l`` (least squares of its normal component on a real harmonic basis)
gives the wavelength ``2 pi R / sqrt(l (l + 1))``.

Classical values (shallow shell on a Winkler foundation, prestress ``N`` isotropic): a normal mode
of wavenumber ``q`` costs ``D q^4 + k_eff - |N| q^2`` with ``k_eff = k_f + Y / R^2`` (``Y = E_c t``),
so it buckles at ``|N_c| = 2 sqrt(D k_eff)``, ``lambda = 2 pi (D / k_eff)^(1/4)``, and the
membrane strain at onset is ``eps_c = |N_c| (1 - nu) / Y`` (equibiaxial).  They are evaluated on the
prebuckled sphere (it has expanded by about 8% at onset: its radius, and the foundation stiffness
per current area, ``k_f (1 + g)^2 / s^2``); with the initial radius and ``k_f`` the model's wavelength
is 0.90 and its strain 0.95 of the classical ones.  Parameters: R = 10 mm,
t = 0.5 mm, E_c = 1, nu = 0.3, k_f = 0.004275: ``lambda = 6.62 mm`` (``l ~ 9.5``), 8.8 / 17.5 mean
edges per wavelength on 2,562 / 10,242 vertices.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import brentq
from scipy.special import sph_harm_y

from foldframe_plugins.foundation import Foundation, FoundationParams
from foldframe_plugins.membrane import Membrane, MembraneParams
from foldframe_plugins.shell_bending import ShellBending, ShellBendingParams
from foldframe.core.declarations import setup_plugins
from shell_meshes import sphere_state

RADIUS, E_C, NU, THICKNESS, K_F = 10.0, 1.0, 0.3, 0.5, 0.004275


def sparse_matrix(blocks, n: int) -> sp.csr_matrix:
    """A MatrixBlocks term made of elements as a (3n, 3n) scipy matrix."""
    el, b = blocks.elements, blocks.element_blocks
    rows = 3 * el[:, :, None, None, None] + np.arange(3)[:, None]
    cols = 3 * el[:, None, :, None, None] + np.arange(3)[None, :]
    rows, cols = np.broadcast_to(rows, b.shape), np.broadcast_to(cols, b.shape)
    return sp.csr_matrix((b.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * n, 3 * n))


class GrowingSphere:
    """A sphere with membrane, shell-bending and a fixed foundation whose rest state grows by ``g``."""

    def __init__(self, subdivisions: int) -> None:
        self.state = state = sphere_state(subdivisions, RADIUS)
        self.x0 = state.position.copy()
        self.rest_length, self.rest_area = state.rest_edge_length.copy(), state.rest_face_area.copy()
        self.radial = self.x0 / np.linalg.norm(self.x0, axis=1, keepdims=True)
        shell = dict(E_c=E_C, nu=NU, thickness=THICKNESS)
        self.bending = ShellBending(ShellBendingParams(**shell, tau=math.inf))
        self.forces = [Membrane(MembraneParams(**shell)), self.bending,
                       Foundation(FoundationParams(k_f=K_F, reference="fixed"))]
        for force in self.forces:
            setup_plugins(state, [force])

    def _radial_force(self, scale: float) -> float:
        self.state.position[:] = scale * self.x0
        self.state.force[:] = 0.0
        for force in self.forces:
            force.add_force(self.state)
        return float(np.sum(self.state.force * self.radial))

    def equilibrium(self, g: float) -> float:
        """Grow the rest state by ``g``, put the sphere at its radial equilibrium; its radial scale."""
        self.state.rest_edge_length[:] = self.rest_length * (1 + g)
        self.state.rest_face_area[:] = self.rest_area * (1 + g) ** 2
        scale = brentq(self._radial_force, 1.0, 1.0 + g)
        self.state.position[:] = scale * self.x0
        return scale

    def lowest_normal_mode(self, g: float) -> tuple[float, np.ndarray]:
        """The lowest eigenvalue of ``M^-1 K`` (1/time^2) among modes mostly along the normal, and its
        normal component per vertex (rotation-like tangential modes are skipped)."""
        self.equilibrium(g)
        n = len(self.x0)
        stiffness = sum(sparse_matrix(f.stiffness_blocks(self.state), n) for f in self.forces).tocsc()
        mass = sp.diags(np.repeat(self.state.mass, 3)).tocsc()
        # tol: ARPACK's relative accuracy in 1 / (lambda - sigma); 1e-9 puts lambda within ~1e-12 of the
        # machine-precision default (the same eigenvalues to 8 digits, measured) in a quarter of the time
        values, vectors = spla.eigsh(stiffness, k=8, M=mass, sigma=SHIFT, which="LM", tol=1e-9,
                                     OPinv=shift_inverse(stiffness - SHIFT * mass, self.x0))
        for k in np.argsort(values):
            v = vectors[:, k].reshape(-1, 3)
            normal = np.sum(v * self.radial, axis=1)
            if np.sum(normal ** 2) > 0.5 * np.sum(v ** 2):
                return float(values[k]), normal
        raise AssertionError("no normal mode among the lowest eight")

    def onset(self, guess: float) -> tuple[float, np.ndarray]:
        """Secant search for the growth where the lowest normal mode's eigenvalue crosses 0, to 0.05%
        of the guess (each step is a shift-invert eigen-solve: the costly part at 10k vertices).
        The linearised guess neglects the finite prebuckling expansion, which puts the onset about
        12% lower: the search starts bracketing that."""
        a, b = 0.85 * guess, 0.9 * guess
        fa, fb = self.lowest_normal_mode(a)[0], self.lowest_normal_mode(b)[0]
        for _ in range(6):
            a, fa, b = b, fb, b - fb * (b - a) / (fb - fa)
            fb, mode = self.lowest_normal_mode(b)
            if abs(b - a) < 5e-4 * guess:
                return b, mode
        raise AssertionError(f"the onset search did not converge (last g = {b})")


SHIFT = -1.5e-3  # 1/time^2, below the onset's lowest eigenvalue


def shift_inverse(matrix: sp.spmatrix, points: np.ndarray) -> spla.LinearOperator:
    """``matrix^-1`` (3 dof per vertex) by an LU of it in a nested-dissection order of its vertices.

    What eigsh's shift-invert does by itself (SuperLU, COLAMD order), but with less fill: at 10,242
    vertices 18M entries in L + U instead of 28M, factored 2.5x and an eigen-solve 1.6x faster (measured).
    scipy has no nested-dissection ordering (METIS is not a dependency); a median-plane bisection of the
    vertices, each cut's separator last, is enough on a sphere."""
    n = len(points)
    pattern = matrix.tocoo()
    graph = sp.csr_matrix((np.ones(pattern.nnz), (pattern.row // 3, pattern.col // 3)), shape=(n, n))
    order = nested_dissection(points, graph)
    perm = (3 * order[:, None] + np.arange(3)).ravel()
    back = np.empty_like(perm)
    back[perm] = np.arange(len(perm))
    lu = spla.splu(matrix.tocsr()[perm][:, perm].tocsc(), permc_spec="NATURAL",
                   options={"SymmetricMode": True}, diag_pivot_thresh=0.0)  # symmetric: pivots on the diagonal
    return spla.LinearOperator(matrix.shape, matvec=lambda b: lu.solve(np.asarray(b).ravel()[perm])[back],
                               dtype=float)


def nested_dissection(points: np.ndarray, graph: sp.csr_matrix, leaf: int = 64) -> np.ndarray:
    """A vertex order: halve the vertices at the median of their widest coordinate; the vertices of the
    first half coupled (``graph``) to the second are the separator, ordered after both halves, each
    ordered so in turn down to ``leaf`` vertices."""
    order: list[np.ndarray] = []

    def split(part: np.ndarray) -> None:
        if len(part) <= leaf:
            order.append(part)
            return
        p = points[part]
        axis = int(np.argmax(np.ptp(p, axis=0)))
        first = p[:, axis] <= np.median(p[:, axis])
        in_second = np.zeros(len(points), bool)
        in_second[part[~first]] = True
        coupled = np.asarray(graph[part[first]] @ in_second.astype(float)).ravel() > 0
        split(part[first][~coupled])
        split(part[~first])
        order.append(part[first][coupled])

    split(np.arange(len(points)))
    return np.concatenate(order)


def dominant_degree(radial: np.ndarray, values: np.ndarray, max_degree: int = 20) -> int:
    """The spherical-harmonic degree with the most power in ``values`` (least squares on real harmonics)."""
    polar = np.arccos(np.clip(radial[:, 2], -1.0, 1.0))
    azimuth = np.arctan2(radial[:, 1], radial[:, 0])
    columns, degrees = [], []
    for degree in range(max_degree + 1):
        for order in range(-degree, degree + 1):
            y = sph_harm_y(degree, abs(order), polar, azimuth)
            columns.append(y.imag if order < 0 else y.real)
            degrees.append(degree)
    coefficients = np.linalg.lstsq(np.stack(columns, axis=1), values, rcond=None)[0]
    return int(np.argmax(np.bincount(degrees, weights=coefficients ** 2)))


def test_the_nested_dissection_solve_inverts_the_shifted_stiffness():
    sphere = GrowingSphere(3)
    sphere.equilibrium(0.05)
    n = len(sphere.x0)
    matrix = (sum(sparse_matrix(f.stiffness_blocks(sphere.state), n) for f in sphere.forces)
              - SHIFT * sp.diags(np.repeat(sphere.state.mass, 3))).tocsc()
    order = nested_dissection(sphere.x0, (abs(matrix) > 0).astype(float)[::3, ::3].tocsr())
    assert np.array_equal(np.sort(order), np.arange(n))  # every vertex once
    x = np.random.default_rng(0).normal(size=3 * n)
    np.testing.assert_allclose(shift_inverse(matrix, sphere.x0) @ (matrix @ x), x, rtol=0, atol=1e-8 * np.abs(x).max())


# slow at 10,242 vertices (about 50 s of CPU): six or so shift-invert eigen-solves of a 30,726-dof stiffness; the
# second resolution is what shows the onset converging with the mesh, so it cannot be a smaller sphere
@pytest.mark.parametrize("subdivisions", [4, pytest.param(5, marks=pytest.mark.slow)])
def test_sphere_on_a_foundation_buckles_at_the_classical_wavelength_and_strain(subdivisions):
    sphere = GrowingSphere(subdivisions)
    D, Y = sphere.bending.D, E_C * THICKNESS
    # where to start the search: the linearised prebuckling growth at the classical strain
    strain_guess = 2 * math.sqrt(D * (K_F + Y / RADIUS ** 2)) * (1 - NU) / Y
    growth, mode = sphere.onset(strain_guess * (1 + 2 * Y / ((1 - NU) * K_F * RADIUS ** 2)))
    # the classical values on the prebuckled sphere: its radius, its foundation per current area
    scale = sphere.equilibrium(growth)
    radius = scale * RADIUS
    k_eff = K_F * (1 + growth) ** 2 / scale ** 2 + Y / radius ** 2
    wavelength = 2 * math.pi * (D / k_eff) ** 0.25
    critical_strain = 2 * math.sqrt(D * k_eff) * (1 - NU) / Y
    assert wavelength / sphere.state.surface.mean_edge_length(sphere.state.position) >= 8.0
    strain = 1.0 - scale / (1 + growth)
    degree = dominant_degree(sphere.radial, mode)
    measured = 2 * math.pi * radius / math.sqrt(degree * (degree + 1))
    assert measured == pytest.approx(wavelength, rel=0.10)
    assert strain == pytest.approx(critical_strain, rel=0.10)


def test_quasi_static_growth_buckles_at_the_onset_into_the_classical_wavelength():
    """The same sphere grown by logistic-growth and relaxed by the quasi-static integrator (2,562
    vertices, radial noise 1e-4 of the radius): it stays spherical until the bifurcation growth and
    then folds into a pattern whose dominant degree gives the classical wavelength within 10%."""
    import trimesh

    from foldframe.core.scene import Scene
    from foldframe.core.simulation import Simulation, TimeSettings
    from foldframe.core.surface import Surface
    from foldframe_plugins.logistic_growth import LogisticGrowth, LogisticGrowthParams
    from foldframe_plugins.quasi_static import QuasiStatic, QuasiStaticParams

    mesh = trimesh.creation.icosphere(subdivisions=4, radius=RADIUS)
    radial = np.asarray(mesh.vertices) / RADIUS
    shell = dict(E_c=E_C, nu=NU, thickness=THICKNESS)
    forces = [Membrane(MembraneParams(**shell)), ShellBending(ShellBendingParams(**shell, tau=math.inf)),
              Foundation(FoundationParams(k_f=K_F, reference="fixed")), LogisticGrowth(LogisticGrowthParams(m=0.004))]
    start = mesh.vertices * (1 + 1e-4 * np.random.default_rng(0).normal(size=(len(radial), 1)))
    sim = Simulation(Scene(surface=Surface.from_arrays(mesh.vertices, mesh.faces)), forces,
                     integrator=QuasiStatic(QuasiStaticParams(tol=1e-6, max_iterations=20000)),
                     time_settings=TimeSettings(t_end=100.0, dt=1.0), positions=start)
    history = []  # (linear growth, mean radius, rms deviation from the mean radius)
    while sim.state.t < 100.0 - 1e-9:
        sim.step()
        r = np.linalg.norm(sim.state.position, axis=1)
        history.append((math.sqrt(sim.state.growth.mean()) - 1, r.mean(), r.std()))
    growth, mean_radius, rms = np.array(history).T
    before = np.flatnonzero(growth < 0.10)
    assert rms[before].max() < 10 * 1e-4 * RADIUS            # spherical up to 10% growth (onset: 10.97%)
    buckled = int(np.flatnonzero(rms > 100 * 1e-4 * RADIUS)[0])
    assert 0.10 < growth[buckled] < 0.12
    g, scale = growth[buckled - 1], mean_radius[buckled - 1] / RADIUS  # the last spherical state
    D, Y = forces[1].D, E_C * THICKNESS
    k_eff = K_F * (1 + g) ** 2 / scale ** 2 + Y / (scale * RADIUS) ** 2
    wavelength = 2 * math.pi * (D / k_eff) ** 0.25
    r = np.linalg.norm(sim.state.position, axis=1)
    degree = dominant_degree(radial, r - r.mean())
    measured = 2 * math.pi * r.mean() / math.sqrt(degree * (degree + 1))
    print(f"buckled between growth {g:.4f} and {growth[buckled]:.4f}; degree {degree}, wavelength {measured:.2f} "
          f"mm against {wavelength:.2f}")
    assert measured == pytest.approx(wavelength, rel=0.10)
