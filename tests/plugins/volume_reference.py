"""A literal, readable implementation of the volumetric model's step (``../shared/VOLUME.md``), for tests.

Written only from VOLUME.md (not from foldframe's plugins, not from any public code), in vectorised
numpy, in VOLUME.md's order: growth amount and H(t_n); ``Ar = G(prev) Ar0``; nodal volumes
``V0_v``, ``V_v``; contact; cortical fraction and shear modulus; per-tet first Piola stress (regular
and inverted branches); nodal forces from the N1..N4 vectors; the next G; midplane; damped
semi-implicit Euler with nodal mass ``rho V0_v``.  Slow and plain on purpose: it is what other
implementations (foldframe's plugins, the bench's numba yardstick) are checked against.

Ambiguities of VOLUME.md and how they are resolved here (where implementations may differ):

- **Time.** Step n (n = 0, 1, ...) runs at ``t_n = n dt``, the time at its start: the first step
  has ``a_t = 0`` and ``H = H0``.  ``G`` starts as the identity; the G computed in step n (with
  ``a_t(t_n)`` and the ``gm_e`` of step n) is used by step n + 1's elasticity and nodal rest
  volumes, so the first two steps both use ``G = I``.
- **Nodal rest volume and mass** use this step's grown rest shape ``Ar = G(prev) Ar0``: the mass
  ``rho V0_v`` and the drag ``gamma V0_v`` change as the brain grows.
- **Distances and normals** are computed once from the reference positions X: ``d_i`` to the
  nearest surface NODE, as VOLUME.md says (not to the nearest point of a face; ties to the lowest
  node index; 0 on the surface, where ``s(i) = i``), the surface normals from the outward-oriented
  boundary faces, ``n_e`` from the 4 vertices' ``N_s[s(v)]``.  The growth mask is evaluated on X
  (not on the current positions), in both presets (the table does not say; ``growth_mask = False``
  gives ``gr = 1``).
- **Presets**: BrainGrowth's dt is the issue's literal 2.23606797749979e-05; Tallinen's is
  ``0.025 sqrt(rho a^2 / K)`` computed; ``k_c = 10 K``, ``h_s``, ``h_c`` from ``a = 0.01``.
- **Orientation.** Tets with a negative signed reference volume get their last two corners swapped;
  each boundary face is turned so that its normal points away from the fourth vertex of the tet it
  belongs to (outward); a face that is no tet's face is refused.
- **Regular branch test**: the smallest eigenvalue of ``B = F F^T`` at least ``eps^2`` (``>=``) and
  ``J > 0``; otherwise the inverted branch, with ``l1`` the smallest principal stretch (``eigh``'s
  ascending order) made negative when ``det F < 0``; ``P = U diag(P11, P22, P33) V^T`` per element.
  A tet with ``l1 = 0`` exactly divides by zero, as the equations do.
- **Contact.** Candidates: every (surface node, boundary face not containing it) pair whose closest
  distance is below ``h_s``, found by brute force over all pairs (the same set a complete grid
  search finds), built at the first step and rebuilt at the start of a step when some surface node
  has moved more than ``(h_s - h_c) / 2`` since the last build.  Force when ``r < h_c`` (strict),
  of size ``(h_c - r) / h_c * k_c * a^2`` along ``x - c`` (away from the closest point c);
  "reflected where needed": when the node lies on the face's inner side (``(x - c) . n_f < 0``,
  ``n_f`` the face's current outward normal) the direction ``u = (x - c)/r`` is either mirrored in
  the face's plane (``u - 2 (u . n_f) n_f``; preset ``reflection = "mirror"``, the presets' value, as
  foldframe's braingrowth.toml says) or reversed (``-u``, toward c; ``"reverse"``).  The two agree
  when c is inside the face (u is then along n_f) and differ when c is on an edge or a corner: a
  node past a convex edge, on one face's inner side and the other's outer side, is pushed away
  from the edge when mirrored, and feels two pushes that cancel exactly when reversed.
  At ``r = 0`` the direction is ``n_f``.  It acts
  whatever the growth mask ("either side may grow").  ``+fn`` on the node, ``-w_k fn`` on the face's
  vertices, ``w`` the closest point's barycentric weights.
- **Midplane** (when ``y_m`` is not None): a surface node with reference ``Y < y_m - a/2`` and now
  ``y > y_m``, or ``Y > y_m + a/2`` and now ``y < y_m`` (strict inequalities), gets
  ``f_y += (y_m - y) / h_c * a^2 * K``; other nodes get nothing.
- **Force order**: f = contact + elasticity + midplane, then ``f -= gamma V0_v v``,
  ``v += f / (rho V0_v) dt``, ``x += v dt`` (the new velocity moves the node).
"""
from __future__ import annotations

import math

import numpy as np

BRAINGROWTH = {
    "g": 1.829, "H0": 0.042, "H1": 0.01, "mu_g": 1.0, "mu_w": 1.167, "K": 5.0, "gamma": 0.5, "eps": 0.1,
    "rho": 0.01, "a": 0.01, "h_s": 0.6 * 0.01, "h_c": 0.2 * 0.01, "k_c": 10 * 5.0, "y_m": -0.004,
    "growth_mask": True, "dt": 2.23606797749979e-05, "reflection": "mirror",
}
"""VOLUME.md's BrainGrowth column (normalised units): ``a_t = g t``, ``H = H0 + H1 t``."""

TALLINEN2016 = dict(BRAINGROWTH, g=1.85, H0=0.084, H1=-0.042, rho=0.0025,
                    dt=0.025 * math.sqrt(0.0025 * 0.01 ** 2 / 5.0))
"""VOLUME.md's Tallinen 2016 column."""

_TET_FACES = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
_OPPOSITE = np.array([3, 2, 1, 0])


def edge_matrices(x: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """``[x1-x0 | x2-x0 | x3-x0]`` (columns) per tet, (n_tets, 3, 3)."""
    return np.stack([x[tets[:, k]] - x[tets[:, 0]] for k in (1, 2, 3)], axis=2)


def oriented_tets(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """``tets`` with the last two corners of each negatively oriented tet swapped."""
    out = np.array(tets, dtype=np.int64)
    negative = np.linalg.det(edge_matrices(nodes, out)) < 0
    out[negative, 2], out[negative, 3] = out[negative, 3], out[negative, 2].copy()
    return out


def outward_faces(nodes: np.ndarray, tets: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``faces`` (n_faces, 3) turned so that each normal points away from its tet's fourth vertex."""
    faces = np.array(faces, dtype=np.int64)
    n = len(nodes)

    def key(triples):
        s = np.sort(triples, axis=1)
        return (s[:, 0] * n + s[:, 1]) * n + s[:, 2]

    tet_faces = tets[:, _TET_FACES].reshape(-1, 3)
    opposite = tets[:, _OPPOSITE].reshape(-1)
    keys = key(tet_faces)
    order = np.argsort(keys, kind="stable")
    at = np.searchsorted(keys[order], key(faces))
    at = np.minimum(at, len(keys) - 1)
    if not np.array_equal(keys[order][at], key(faces)):
        raise ValueError("a boundary face is not a face of any tet")
    fourth = nodes[opposite[order][at]]
    p0, p1, p2 = (nodes[faces[:, k]] for k in range(3))
    inward = np.einsum("ij,ij->i", np.cross(p1 - p0, p2 - p0), fourth - p0) > 0
    faces[inward, 1], faces[inward, 2] = faces[inward, 2], faces[inward, 1].copy()
    return faces


def nearest_surface_node(nodes: np.ndarray, surface: np.ndarray, chunk: int = 2048) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each node to the nearest surface node and that node's index (ties: the lowest)."""
    d = np.empty(len(nodes))
    nearest = np.empty(len(nodes), dtype=np.int64)
    for start in range(0, len(nodes), chunk):
        block = nodes[start:start + chunk]
        dist = np.sqrt(((block[:, None, :] - nodes[surface][None, :, :]) ** 2).sum(axis=2))
        k = np.argmin(dist, axis=1)
        nearest[start:start + chunk] = surface[k]
        d[start:start + chunk] = dist[np.arange(len(block)), k]
    return d, nearest


def growth_mask(X: np.ndarray) -> np.ndarray:
    """VOLUME.md's mask on the reference coordinates: 1 outside the ellipsoid r = 0.6, ramping to 0."""
    r = np.linalg.norm(np.stack([(X[:, 0] + 0.1) * 0.714, X[:, 1], X[:, 2] - 0.05], axis=1), axis=1)
    return np.where(r < 0.6, np.maximum(1.0 - 10.0 * (0.6 - r), 0.0), 1.0)


def closest_points_on_triangles(p, a, b, c) -> tuple[np.ndarray, np.ndarray]:
    """The closest point of triangle (a, b, c) to p, row by row, and its barycentric weights.

    p, a, b, c: (m, 3).  Returns points (m, 3) and weights (m, 3) on (a, b, c): the vertex, edge or
    face region of p, tested in the order vertex a, vertex b, edge ab, vertex c, edge ac, edge bc, face.
    """
    ab, ac = b - a, c - a

    def dot(u, w):
        return np.einsum("ij,ij->i", u, w)

    ap, bp, cp = p - a, p - b, p - c
    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    vc, vb, va = d1 * d4 - d3 * d2, d5 * d2 - d1 * d6, d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = 1.0 / (va + vb + vc)
        v_in, w_in = vb * denom, vc * denom
    zero, one = np.zeros_like(d1), np.ones_like(d1)
    cases = [  # (condition, weight of a, of b, of c)
        ((d1 <= 0) & (d2 <= 0), one, zero, zero),
        ((d3 >= 0) & (d4 <= d3), zero, one, zero),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), 1.0 - t_ab, t_ab, zero),
        ((d6 >= 0) & (d5 <= d6), zero, zero, one),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), 1.0 - t_ac, zero, t_ac),
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), zero, 1.0 - t_bc, t_bc),
    ]
    conditions = [case[0] for case in cases]
    weights = np.stack([np.select(conditions, [case[k] for case in cases], default=default)
                        for k, default in ((1, 1.0 - v_in - w_in), (2, v_in), (3, w_in))], axis=1)
    points = weights[:, :1] * a + weights[:, 1:2] * b + weights[:, 2:] * c
    return points, weights


class ReferenceModel:
    """The volumetric model on one tet mesh, stepped as VOLUME.md writes it (see the module docstring).

    nodes (n, 3) float64 reference positions (normalised units); tets (n_tets, 4) and faces (n_faces, 3)
    0-based indices as in a file (any orientation); preset: a dict like :data:`BRAINGROWTH`.
    State: ``x``, ``v`` (n, 3) in the input's node order (set them before stepping to start elsewhere),
    ``n`` steps done, ``G`` (n_tets, 3, 3) the growth tensors the next step uses (the identity at
    first).  After a step: ``G_used`` the ones it used, ``V0``, ``V`` (n,) its nodal rest and current
    volumes, ``gm``, ``mu`` (n_tets,) its cortical fractions and shear moduli, ``regular`` (n_tets,)
    bool the tets that took the regular branch, ``force`` (n, 3) its total force before the drag,
    ``contact_pairs`` (m, 2) the candidate (node, face) pairs.
    """

    def __init__(self, nodes: np.ndarray, tets: np.ndarray, faces: np.ndarray, preset: dict):
        self.p = dict(preset)
        self.X = np.array(nodes, dtype=np.float64)
        self.tets = oriented_tets(self.X, tets)
        self.faces = outward_faces(self.X, self.tets, faces)
        self.surface = np.unique(self.faces)
        self.d, nearest = nearest_surface_node(self.X, self.surface)
        normals = np.zeros_like(self.X)
        p0, p1, p2 = (self.X[self.faces[:, k]] for k in range(3))
        face_normal = np.cross(p1 - p0, p2 - p0)
        for k in range(3):
            np.add.at(normals, self.faces[:, k], face_normal)
        normals[self.surface] /= np.linalg.norm(normals[self.surface], axis=1)[:, None]
        n_e = normals[nearest[self.tets]].sum(axis=1)
        self.growth_normal = n_e / np.linalg.norm(n_e, axis=1)[:, None]
        self.gr = growth_mask(self.X) if self.p["growth_mask"] else np.ones(len(self.X))
        self.Ar0 = edge_matrices(self.X, self.tets)
        self.G = np.tile(np.eye(3), (len(self.tets), 1, 1))
        self.x = self.X.copy()
        self.v = np.zeros_like(self.X)
        self.n = 0
        self.contact_pairs = np.zeros((0, 2), dtype=np.int64)
        self._built_at: np.ndarray | None = None

    def nodal_sum(self, per_tet: np.ndarray) -> np.ndarray:
        """``per_tet`` (n_tets,) added onto each of the tet's 4 nodes, (n,)."""
        return np.bincount(self.tets.ravel(), weights=np.repeat(per_tet, 4), minlength=len(self.X))

    def step(self) -> None:
        """One step of VOLUME.md's list, in its order (contact is summed first, then elasticity)."""
        p = self.p
        t = self.n * p["dt"]
        a_t = p["g"] * t
        H = p["H0"] + p["H1"] * t
        f = self.contact_forces()
        f += self.elastic_forces(H)
        n = self.growth_normal
        tangential = np.eye(3) - n[:, :, None] * n[:, None, :]
        self.G_used = self.G
        self.G = np.eye(3) + tangential * (self.gm * a_t)[:, None, None]
        f += self.midplane_forces()
        self.force = f.copy()
        f -= p["gamma"] * self.V0[:, None] * self.v
        self.v = self.v + f / (p["rho"] * self.V0)[:, None] * p["dt"]
        self.x = self.x + self.v * p["dt"]
        self.n += 1

    def elastic_forces(self, H: float) -> np.ndarray:
        """Steps 2, 4 and 5 at the current x and G, layer thickness H: sets ``V0``, ``V``, ``gm``,
        ``mu``, ``regular``; returns the elastic nodal forces (n, 3)."""
        p = self.p
        Ar = self.G @ self.Ar0
        A = edge_matrices(self.x, self.tets)
        self.V0 = self.nodal_sum(np.linalg.det(Ar) / 24.0)
        self.V = self.nodal_sum(np.linalg.det(A) / 24.0)
        mean_d = self.d[self.tets].mean(axis=1)
        self.gm = self.gr[self.tets].mean(axis=1) / (1.0 + np.exp(10.0 * (mean_d / H - 1.0)))
        self.mu = p["mu_w"] * (1.0 - self.gm) + p["mu_g"] * self.gm
        jbar = (self.V / self.V0)[self.tets].mean(axis=1)
        P = self.first_piola(A @ np.linalg.inv(Ar), self.mu, jbar)
        return self.nodal_forces(P, Ar)

    def run(self, n_steps: int) -> np.ndarray:
        """``n_steps`` steps; returns a copy of the node positions (n, 3), in the input's node order."""
        for _ in range(n_steps):
            self.step()
        return self.x.copy()

    def first_piola(self, F: np.ndarray, mu: np.ndarray, jbar: np.ndarray) -> np.ndarray:
        """The first Piola stress per tet (n_tets, 3, 3): regular branch or the inverted one."""
        eps, K = self.p["eps"], self.p["K"]
        J = np.linalg.det(F)
        B = F @ np.transpose(F, (0, 2, 1))
        self.regular = (np.linalg.eigvalsh(B)[:, 0] >= eps ** 2) & (J > 0)
        P = np.empty_like(F)
        r = self.regular
        trace = np.trace(B[r], axis1=1, axis2=2)
        deviator = B[r] - trace[:, None, None] / 3.0 * np.eye(3)
        sigma = (mu[r] * J[r] ** (-5.0 / 3.0))[:, None, None] * deviator + (K * (jbar[r] - 1.0))[:, None, None] * np.eye(3)
        P[r] = J[r][:, None, None] * sigma @ np.transpose(np.linalg.inv(F[r]), (0, 2, 1))
        if (~r).any():
            P[~r] = self.inverted_piola(F[~r], mu[~r], jbar[~r])
        return P

    def inverted_piola(self, F: np.ndarray, mu: np.ndarray, jbar: np.ndarray) -> np.ndarray:
        """VOLUME.md's inverted branch: principal stretches, P11..P33 with the linear extension below eps."""
        eps, K = self.p["eps"], self.p["K"]
        w, V = np.linalg.eigh(np.transpose(F, (0, 2, 1)) @ F)
        l = np.sqrt(w)
        U = F @ V / l[:, None, :]
        flip = np.linalg.det(F) < 0
        l[flip, 0] *= -1.0
        U[flip, :, 0] *= -1.0
        l1, l2, l3 = l[:, 0], l[:, 1], l[:, 2]
        q = (eps * l2 * l3) ** (2.0 / 3.0)
        vol = K * (jbar - 1.0)
        P11 = mu / 3 * (2 * eps - l2 ** 2 / eps - l3 ** 2 / eps) / q + vol * l2 * l3
        P22 = (mu / 3 * (-eps ** 2 / l2 + 2 * l2 - l3 ** 2 / l2) / q
               + mu / 9 * (-4 * eps / l2 - 4 * l2 / eps + 2 * l3 ** 2 / (eps * l2)) / q * (l1 - eps) + vol * l1 * l3)
        P33 = (mu / 3 * (-eps ** 2 / l3 - l2 ** 2 / l3 + 2 * l3) / q
               + mu / 9 * (-4 * eps / l3 + 2 * l2 ** 2 / (eps * l3) - 4 * l3 / eps) / q * (l1 - eps) + vol * l1 * l2)
        diagonal = np.stack([P11, P22, P33], axis=1)
        return np.einsum("eij,ej,ekj->eik", U, diagonal, V)

    def nodal_forces(self, P: np.ndarray, Ar: np.ndarray) -> np.ndarray:
        """VOLUME.md's ``f_e0 += P (N1+N2+N3)/6`` ... from the grown reference columns of Ar, (n, 3)."""
        xr1, xr2, xr3 = Ar[:, :, 0], Ar[:, :, 1], Ar[:, :, 2]
        N1, N2, N3 = np.cross(xr3, xr1), np.cross(xr2, xr3), np.cross(xr1, xr2)
        N4 = np.cross(xr2 - xr3, xr1 - xr3)
        corner = [N1 + N2 + N3, N1 + N3 + N4, N2 + N3 + N4, N1 + N2 + N4]
        f = np.zeros_like(self.X)
        for k in range(4):
            fk = np.einsum("eij,ej->ei", P, corner[k]) / 6.0
            for axis in range(3):
                f[:, axis] += np.bincount(self.tets[:, k], weights=fk[:, axis], minlength=len(self.X))
        return f

    def contact_forces(self) -> np.ndarray:
        """The contact force (n, 3) of this step, rebuilding the candidate pairs when needed."""
        p = self.p
        h_c = p["h_c"]
        x = self.x
        if self._built_at is None or np.linalg.norm(x[self.surface] - self._built_at, axis=1).max() > (p["h_s"] - h_c) / 2:
            self.contact_pairs = self.candidate_pairs()
            self._built_at = x[self.surface].copy()
        f = np.zeros_like(x)
        node, face = self.contact_pairs[:, 0], self.contact_pairs[:, 1]
        corners = self.faces[face]
        a, b, c = (x[corners[:, k]] for k in range(3))
        closest, weights = closest_points_on_triangles(x[node], a, b, c)
        away = x[node] - closest
        r = np.linalg.norm(away, axis=1)
        touching = r < h_c
        normal = np.cross(b - a, c - a)
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            direction = np.where((r > 0)[:, None], away / r[:, None], normal)
        inner = np.einsum("ij,ij->i", away, normal) < 0
        if p["reflection"] == "mirror":  # in the face's plane
            direction[inner] -= 2.0 * np.einsum("ij,ij->i", direction[inner], normal[inner])[:, None] * normal[inner]
        else:  # "reverse": toward the closest point
            direction[inner] *= -1.0
        fn = ((h_c - r) / h_c * p["k_c"] * p["a"] ** 2)[:, None] * direction
        fn[~touching] = 0.0
        np.add.at(f, node, fn)
        for k in range(3):
            np.add.at(f, corners[:, k], -weights[:, k:k + 1] * fn)
        return f

    def candidate_pairs(self, chunk: int = 256) -> np.ndarray:
        """All (surface node, face not containing it) pairs closer than ``h_s`` now, (m, 2) int64: brute
        force over all pairs, skipping those whose face's bounding sphere is farther than ``h_s``."""
        x, faces = self.x, self.faces
        centre = x[faces].mean(axis=1)
        radius = np.linalg.norm(x[faces] - centre[:, None, :], axis=2).max(axis=1)
        pairs = []
        for start in range(0, len(self.surface), chunk):
            nodes = self.surface[start:start + chunk]
            gap = np.linalg.norm(x[nodes][:, None, :] - centre[None, :, :], axis=2) - radius[None, :]
            k, face = np.nonzero(gap < self.p["h_s"])
            node = nodes[k]
            own = (faces[face] == node[:, None]).any(axis=1)
            node, face = node[~own], face[~own]
            closest, _ = closest_points_on_triangles(x[node], *(x[faces[face, j]] for j in range(3)))
            near = np.linalg.norm(x[node] - closest, axis=1) < self.p["h_s"]
            pairs.append(np.stack([node[near], face[near]], axis=1))
        return np.concatenate(pairs).astype(np.int64)

    def midplane_forces(self) -> np.ndarray:
        """The midplane's restoring force (n, 3) on surface nodes that crossed y = y_m (see the module)."""
        p = self.p
        f = np.zeros_like(self.x)
        if p["y_m"] is None:
            return f
        y_m, half = p["y_m"], p["a"] / 2
        s = self.surface
        Y, y = self.X[s, 1], self.x[s, 1]
        crossed = ((Y < y_m - half) & (y > y_m)) | ((Y > y_m + half) & (y < y_m))
        f[s[crossed], 1] += (y_m - y[crossed]) / p["h_c"] * p["a"] ** 2 * p["K"]
        return f

    def energy(self, x: np.ndarray) -> float:
        """VOLUME.md's E at positions ``x`` (n, 3) with the current G and the ``mu`` of the last
        :meth:`elastic_forces` call:
        ``sum_e V0_e mu_e/2 (tr(B) J^(-2/3) - 3) + sum_v V0_v K/2 (V_v/V0_v - 1)^2``."""
        Ar = self.G @ self.Ar0
        A = edge_matrices(x, self.tets)
        F = A @ np.linalg.inv(Ar)
        J = np.linalg.det(F)
        V0e = np.linalg.det(Ar) / 6.0
        V0 = self.nodal_sum(V0e / 4.0)
        V = self.nodal_sum(np.linalg.det(A) / 24.0)
        shear = np.sum(V0e * self.mu / 2.0 * (np.einsum("eij,eij->e", F, F) * J ** (-2.0 / 3.0) - 3.0))
        return float(shear + np.sum(V0 * self.p["K"] / 2.0 * (V / V0 - 1.0) ** 2))
