"""A uniform pressure on the closed cortical surface: an example foldframe force plugin.

Biology, honestly
-----------------
foldframe's surface is the outer surface of the cortical plate.  In a real fetal
head it is pushed from inside (white matter and the fluid of the lateral
ventricles, which grow with it) and from outside (the cerebrospinal fluid of the
subarachnoid space, held by the skull).  Nie et al. 2010 model neither: the
surface grows against its own elasticity, the skull and the inner tissue mask.
This plugin adds the simplest stand-in for the *net* of those loads, a uniform
pressure difference ``p`` across the surface:

* ``p > 0`` pushes outwards, a stand-in for a white-matter / ventricular push
  (or an intracranial pressure above that of the CSF outside);
* ``p < 0`` pulls inwards, a stand-in for the outer CSF pressure exceeding the
  inner one, or for radial (axonal) tension in the mean.

It is a hypothesis tool, not a measured law: the pressure is the same
everywhere, it does not depend on volume or time, it is in model units
(force/mm^2, with forces in the units where ``Kc = 1 force/mm``), not pascals,
and no value of it was fitted to data.

Mechanics
---------
For a closed surface whose faces ``(a, b, c)`` are counter-clockwise seen from
outside (foldframe's :class:`~foldframe.core.surface.Surface` guarantees both), the
enclosed volume is ``V = sum_f a . (b x c) / 6`` and the pressure's potential
energy is ``E = -p V``.  Its force is ``-grad E = p grad V``; per face, every
corner gets the same share

    ``f_corner += p * (b - a) x (c - a) / 6``

(a third of ``p`` times the face's area vector ``(b - a) x (c - a) / 2``).  That
equals ``p dV/dx`` exactly, vertex by vertex, on a closed surface: the per-face
differences from ``p (b x c) / 6`` telescope to zero around each vertex's ring.
The forces sum to zero (the area vectors of a closed surface sum to zero) and
so do their torques (``V`` does not change under rotation).

Stability bound (:meth:`Pressure.add_stiffness`)
------------------------------------------------
The Hessian of ``E`` couples a vertex ``i`` only with its ring neighbours.  Take
the edge ``(i, j)``, let ``k`` be the third corner of the face that runs
``i -> j`` and ``l`` that of the face that runs ``j -> i`` (the edge's hinge,
``surface.hinges``).  Differentiating the corner force of ``i`` in those two
faces with respect to ``x_j`` gives the block
``d f_i / d x_j = (p / 6) [x_l - x_k]_x`` (``[u]_x`` the cross-product matrix of
``u``), whose 2-norm is ``|p| |x_k - x_l| / 6``.  The diagonal block
``d f_i / d x_i`` sums ``(p / 6) [c - b]_x`` over the faces of the ring, which
telescopes to zero.  Gershgorin's theorem on 3x3 blocks then bounds every
eigenvalue of ``M^-1 H`` (the squared angular frequencies) in modulus by
``max_i (1 / m_i) sum_j |p| |x_k - x_l| / 6``.  foldframe turns the per-vertex
sums ``S_i`` that plugins report into ``w_max^2 <= max_i 2 S_i / m_i``, so each
edge adds ``|p| |x_k - x_l| / 12`` to both of its ends: exactly Gershgorin's
bound, nothing dropped (on jittered icospheres it measured 1.6-1.9 times the largest
eigenvalue of a finite-difference Hessian).  It is taken at the start of a run; under
uniform growth it falls (block norms grow with length, masses with area).  The
Hessian is indefinite: on its own a pressure is a *negative* stiffness for some
modes (a slack balloon has no preferred size); the elastic springs are what
keep the pressurised surface stable.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from foldframe.plugin import Force, Params, Variable, hookimpl, param

if TYPE_CHECKING:
    from foldframe.plugin import State

__version__ = "0.1.0"


@njit(cache=True)
def add_pressure_forces(x: np.ndarray, faces: np.ndarray, p: float, f: np.ndarray) -> None:
    """Add ``p (b - a) x (c - a) / 6`` to each corner of every face, into ``f``.

    x : (n_vertices, 3) float64, mm; faces : (n_faces, 3) int64, counter-clockwise
    from outside; p : force/mm^2 (> 0 outwards); f : (n_vertices, 3) float64, added to.
    No arrays are allocated: the kernel runs every step.
    """
    scale = p / 6.0
    for t in range(faces.shape[0]):
        a = faces[t, 0]
        b = faces[t, 1]
        c = faces[t, 2]
        ux = x[b, 0] - x[a, 0]
        uy = x[b, 1] - x[a, 1]
        uz = x[b, 2] - x[a, 2]
        vx = x[c, 0] - x[a, 0]
        vy = x[c, 1] - x[a, 1]
        vz = x[c, 2] - x[a, 2]
        nx = scale * (uy * vz - uz * vy)
        ny = scale * (uz * vx - ux * vz)
        nz = scale * (ux * vy - uy * vx)
        f[a, 0] += nx
        f[a, 1] += ny
        f[a, 2] += nz
        f[b, 0] += nx
        f[b, 1] += ny
        f[b, 2] += nz
        f[c, 0] += nx
        f[c, 1] += ny
        f[c, 2] += nz


def enclosed_volume(x: np.ndarray, faces: np.ndarray) -> float:
    """Volume enclosed by the closed, outward-oriented surface, mm^3 (divergence theorem).

    Plain numpy: it runs at snapshots and in tests, not every step.  Positions are
    taken relative to their mean so the sum does not lose digits far from the origin.
    """
    y = x - x.mean(axis=0)
    a, b, c = y[faces[:, 0]], y[faces[:, 1]], y[faces[:, 2]]
    return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)


class PressureParams(Params):
    p: float = param(0.001, "force/mm^2",
                     "uniform pressure difference across the surface: > 0 pushes outwards, < 0 pulls inwards",
                     allow_inf_nan=False)


class Pressure(Force):
    """Uniform pressure on the closed surface (a stand-in for intracranial / white-matter push)."""

    name = "pressure"
    Params = PressureParams
    reads = ("position",)
    writes = ("force",)
    reports = {"enclosed_volume": Variable(("time",), "mm^3", "volume enclosed by the surface")}

    def add_force(self, state: State) -> None:
        add_pressure_forces(state.position, state.surface.faces, self.params.p, state.force)

    def energy(self, state: State) -> float:
        return -self.params.p * enclosed_volume(state.position, state.surface.faces)

    def add_stiffness(self, state: State, out: np.ndarray) -> None:
        # Once per run (start-of-run bound), so numpy is fine here; see the module docstring.
        x, edges, hinges = state.position, state.surface.edges, state.surface.hinges
        weight = abs(self.params.p) * np.linalg.norm(x[hinges[:, 0]] - x[hinges[:, 1]], axis=1) / 12.0
        n = len(out)
        out += np.bincount(edges[:, 0], weights=weight, minlength=n)
        out += np.bincount(edges[:, 1], weights=weight, minlength=n)

    def report(self, state: State) -> dict[str, float]:
        return {"enclosed_volume": enclosed_volume(state.position, state.surface.faces)}


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Pressure]
