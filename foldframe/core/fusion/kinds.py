"""Element kinds: for each, the code a fused pass runs per element around its terms.

A kind fixes what one element's terms see (:mod:`foldframe.core.fusion.terms`): it makes the
element's generalized coordinate from the positions once (its *geometry*), calls each term's
update and force on it, and adds the summed generalized force back to the element's vertices
once (its *scatter*).  :data:`ELEMENT_KINDS` holds one :class:`ElementKind` per kind; a kind's
``source`` writes the whole pass module for a list of terms with
:mod:`foldframe.core.fusion.generated_module`.

* ``pair``: the distance of two vertices and its rate; the scatter is along their unit vector.
  Two pair sets of one length (edges and hinges) may share one loop, a *lane* each.
* ``dihedral``: a hinge's signed angle and its gradient (:mod:`foldframe.geometry.hinge_kernels`,
  inlined); the scatter is along the gradient.
* ``face``: a corner kind (:func:`corner_kind`): the element's edge vectors from its first
  corner; the scatter adds each vector's force to its corner and their opposite to the first.

A new kind is one more entry of :data:`ELEMENT_KINDS` and one of
:data:`~foldframe.core.fusion.terms.ELEMENT_SETS` (docs/architecture.md, "Adding an element
kind"): a tetrahedron is ``corner_kind("tet", 4)``, whose terms get its three edge vectors.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from foldframe.core.fusion.generated_module import kernel_bodies, module_source
from foldframe.core.fusion.terms import ELEMENT_SETS, ElementTerm, data_layout


@dataclass(frozen=True)
class ElementKind:
    """One kind of element.

    name : the kind's name (``"pair"``)
    n_vertices : the vertices of one element (the columns of its set's rows)
    source : the generated pass module's source for terms on sets of this kind
    modules : modules whose inlined functions that source uses (their source is in the cache key)
    """

    name: str
    n_vertices: int
    source: Callable[[list[ElementTerm]], str]
    modules: tuple[str, ...] = ()


def _term_imports(terms: list[ElementTerm]) -> tuple[list[str], list[int], list[int]]:
    """The import lines of the terms' functions, and which terms have a force and an update."""
    imports, with_force, with_update = [], [], []
    for k, term in enumerate(terms):
        if term.force is not None:
            imports.append(f"from {term.force.__module__} import {term.force.__name__} as force_{k}")
            with_force.append(k)
        if term.update is not None:
            imports.append(f"from {term.update.__module__} import {term.update.__name__} as update_{k}")
            with_update.append(k)
    return imports, with_force, with_update


# -- pair ------------------------------------------------------------------------------------
_PAIR_GEOMETRY = """\
i = pairs[e, 0]
j = pairs[e, 1]
dx = x[i, 0] - x[j, 0]
dy = x[i, 1] - x[j, 1]
dz = x[i, 2] - x[j, 2]
d = math.sqrt(dx * dx + dy * dy + dz * dz)
"""

_PAIR_FORCE = """\
if d > 0.0:
    inv = 1.0 / d
    rate = ((v[i, 0] - v[j, 0]) * dx + (v[i, 1] - v[j, 1]) * dy + (v[i, 2] - v[j, 2]) * dz) * inv
{forces}
    s = q * inv
    f[i, 0] += s * dx
    f[i, 1] += s * dy
    f[i, 2] += s * dz
    f[j, 0] -= s * dx
    f[j, 1] -= s * dy
    f[j, 2] -= s * dz
"""


def pair_lanes(terms: list[ElementTerm]) -> list[list[int]]:
    """The indices of ``terms`` on each pair set they name, in :data:`ELEMENT_SETS` order (a
    *lane* each: one for a pass over one set, two for the joint pass over edges and hinges)."""
    return [[k for k, t in enumerate(terms) if t.elements == name] for name in ELEMENT_SETS
            if any(t.elements == name for t in terms)]


def pair_pass_source(terms: list[ElementTerm]) -> str:
    """The generated module's source for the pair sets these terms name (in order): per element
    index ``e`` and per lane (:func:`pair_lanes`), the pair's vector and length once, its updates,
    then its terms' forces summed and scattered once.  One lane reads its rows as ``pairs``; the
    joint pass over edges and hinges reads ``pairs_0`` (edge ``e``) and ``pairs_1`` (its hinge), so
    that one loop visits the four vertices of an edge's two faces together.  A lane takes part in
    the kernels of its terms' roles (a lane of updates only is not in ``force``).  The first term's
    force starts the sum (``0.0 +`` it is an add the compiler may not drop: -0.0; 1% of the paper pass)."""
    imports, with_force, with_update = _term_imports(terms)
    lanes = pair_lanes(terms)
    rows = ["pairs"] if len(lanes) == 1 else [f"pairs_{n}" for n in range(len(lanes))]
    args = "x, v, " + ", ".join(rows) + ", f"
    any_force, any_update = bool(with_force), bool(with_update)
    bodies: dict[str, str] = {}
    for lane, pairs in zip(lanes, rows):
        geometry = _PAIR_GEOMETRY.replace("pairs[", pairs + "[")
        updates = [f"update_{k}(e, i, j, d, data_{k})\n" for k in lane if k in with_update]
        forces = [f"    q {'+' if n else ''}= force_{k}(e, i, j, d, rate, data_{k})"
                  for n, k in enumerate(k for k in lane if k in with_force)]
        force = _PAIR_FORCE.format(forces="\n".join(forces)) if forces else ""
        parts = {"force": [force] if any_force else None,
                 "forward": updates if any_update else None,
                 "reverse": updates[::-1] if any_update else None,
                 "forward_force": [*updates, force] if any_update and any_force else None,
                 "reverse_force": [*updates[::-1], force] if any_update and any_force else None}
        for name, lines in parts.items():
            if lines is not None:
                body = "".join(lines)
                bodies[name] = bodies.get(name, "") + (geometry + body if body else "")
    return module_source("", imports, rows[0], args, bodies, data_layout(terms))


# -- dihedral --------------------------------------------------------------------------------
_DIHEDRAL_ROWS = """\
q0 = quads[e, 0]
q1 = quads[e, 1]
q2 = quads[e, 2]
q3 = quads[e, 3]
"""

_DIHEDRAL_ANGLE = """\
theta = hinge_angle(x, q0, q1, q2, q3)
if not math.isnan(theta):
{updates}
"""

_DIHEDRAL_FORCE = """\
theta, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb = hinge_angle_and_tip_gradients(x, q0, q1, q2, q3)
if not math.isnan(theta):
{updates}
    rate = hinge_rate(v, q0, q1, q2, q3, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb)
    q = 0.0
{forces}
    add_hinge_force(f, q0, q1, q2, q3, q, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb)
"""

_DIHEDRAL_IMPORTS = ("from foldframe.geometry.hinge_kernels import add_hinge_force, hinge_angle, "
                     "hinge_angle_and_tip_gradients, hinge_rate")


def dihedral_pass_source(terms: list[ElementTerm]) -> str:
    """The generated module's source for the dihedral set: each hinge's angle and gradient
    computed once, its updates, then its terms' generalized forces summed and scattered along the
    gradient once."""
    imports, with_force, with_update = _term_imports(terms)
    args = "x, v, quads, f"
    updates = [f"update_{k}(e, q0, q1, q2, q3, theta, data_{k})" for k in with_update]
    forces = "\n".join(f"    q += force_{k}(e, q0, q1, q2, q3, theta, rate, data_{k})" for k in with_force)

    def force_body(sequence: list[str]) -> str:
        lines = "\n".join("    " + line for line in sequence) if sequence else ""
        body = _DIHEDRAL_FORCE.format(updates=lines, forces=forces)
        return _DIHEDRAL_ROWS + body.replace("\n\n", "\n")

    def update_body(sequence: list[str]) -> str:
        return _DIHEDRAL_ROWS + _DIHEDRAL_ANGLE.format(updates="\n".join("    " + line for line in sequence))

    return module_source(_DIHEDRAL_IMPORTS, imports, "quads", args,
                         kernel_bodies(force_body if with_force else None, update_body, updates), data_layout(terms))


# -- corner kinds (faces; tetrahedra would be one more) ---------------------------------------
def _corner_names(n_corners: int) -> tuple[list[str], list[str]]:
    """The corners ``c0..`` and the edge vectors' components (``a1_0, a1_1, a1_2, a2_0, ...``:
    vector ``a_k = x_ck - x_c0``) of an element with ``n_corners`` corners."""
    corners = [f"c{k}" for k in range(n_corners)]
    return corners, [f"a{k}_{axis}" for k in range(1, n_corners) for axis in range(3)]


def _corner_geometry(n_corners: int) -> str:
    corners, _ = _corner_names(n_corners)
    lines = [f"c{k} = rows[e, {k}]" for k in range(n_corners)]
    lines += [f"a{k}_{axis} = x[c{k}, {axis}] - x[c0, {axis}]" for k in range(1, n_corners) for axis in range(3)]
    return "\n".join(lines) + "\n"


def _corner_force(n_corners: int, with_force: list[int]) -> str:
    """The terms' forces on the edge vectors summed (``q{k}_{axis}``) and scattered: ``q_k`` to
    corner ``k``, minus their sum to corner 0."""
    corners, vectors = _corner_names(n_corners)
    sums = [name.replace("a", "q", 1) for name in vectors]
    lines = [" = ".join(sums) + " = 0.0"]
    arguments = ", ".join(["e", *corners, *vectors])
    for k in with_force:
        results = [f"t{n}" for n in range(len(vectors))]
        lines.append(f"{', '.join(results)} = force_{k}({arguments}, data_{k})")
        lines += [f"{total} += {result}" for total, result in zip(sums, results)]
    lines += [f"f[c{k}, {axis}] += q{k}_{axis}" for k in range(1, n_corners) for axis in range(3)]
    lines += [f"f[c0, {axis}] -= " + " + ".join(f"q{k}_{axis}" for k in range(1, n_corners)) for axis in range(3)]
    return "\n".join(lines) + "\n"


def corner_pass_source(terms: list[ElementTerm], n_corners: int) -> str:
    """The generated module's source for a corner kind: each element's edge vectors once, its
    updates, then its terms' forces on the vectors summed and scattered to the corners once."""
    imports, with_force, with_update = _term_imports(terms)
    corners, vectors = _corner_names(n_corners)
    arguments = ", ".join(["e", *corners, *vectors])
    args = "x, v, rows, f"
    updates = [f"update_{k}({arguments}, data_{k})" for k in with_update]
    geometry, force = _corner_geometry(n_corners), _corner_force(n_corners, with_force)

    def force_body(sequence: list[str]) -> str:
        return geometry + "".join(line + "\n" for line in sequence) + force

    def update_body(sequence: list[str]) -> str:
        return geometry + "".join(line + "\n" for line in sequence)

    return module_source("", imports, "rows", args,
                         kernel_bodies(force_body if with_force else None, update_body, updates), data_layout(terms))


def corner_kind(name: str, n_corners: int) -> ElementKind:
    """A kind whose coordinate is an element's ``n_corners - 1`` edge vectors from its first corner
    (a triangle: 3, a tetrahedron: 4); a term's force returns ``-dE/da_k`` for each, in order."""
    return ElementKind(name, n_corners, lambda terms: corner_pass_source(terms, n_corners))


ELEMENT_KINDS: dict[str, ElementKind] = {
    "pair": ElementKind("pair", 2, pair_pass_source),
    "dihedral": ElementKind("dihedral", 4, dihedral_pass_source, ("foldframe.geometry.hinge_kernels",)),
    "face": corner_kind("face", 3),
    "tet": corner_kind("tet", 4),
}
"""The kinds of element a fused pass runs over."""
