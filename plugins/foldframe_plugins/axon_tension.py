"""Axon tension: fibres pulling on the surface with a constant tension (Van Essen 1997).

The paper's future work: in tension-based morphogenesis, axons, dendrites and glia
under tension pull connected cortical regions together.  Each fibre joins

* two surface vertices ``i, j``: ``f_i += -T u``, ``f_j += T u``, ``u = (x_i - x_j) / |x_i - x_j|``; or
* a surface vertex ``i`` and a fixed interior point ``a`` (mm): ``f_i += -T (x_i - a) / |x_i - a|``;

with the same constant tension ``T`` (a force, independent of the fibre's length).
Energy ``T * total fibre length``.  A fibre's geometric stiffness is ``T / d``: its
Hessian is ``T / d (I - u u^T)``; :meth:`AxonTension.add_stiffness` adds ``T / d``
to each fibre end.  A fibre shorter than ``FIBRE_MIN_LENGTH`` mm has no defined
direction: it pulls with no force and counts as stiffness ``T / FIBRE_MIN_LENGTH``.

Fibres come from exactly one of

* ``file``: ``.npy`` (a 2-D array), ``.txt`` (whitespace-separated) or ``.csv``
  (comma-separated), one fibre a row: ``i j`` (two vertex indices, 0-based) or
  ``i x y z`` (a vertex and a fixed point in mm); text files may mix both kinds and
  have ``#`` comments and blank lines;
* ``rule = "radial"``: the vertices of ``region`` (a scene region; default all vertices),
  in index order, taking every ``every``-th (the 1st, the ``every + 1``-th, ...), each tied
  to the fixed point ``anchor`` (mm; default the mean of the vertex positions at setup);
* ``rule = "pairs"``: every ``every``-th vertex of ``region`` (A, required), taken as for
  "radial", tied to the vertex of ``to_region`` (B, required) nearest to it at setup, other
  than itself.

Momentum: vertex-vertex fibres exert equal and opposite central forces (their forces
and torques sum to zero); fibres to fixed points do not (they pull against the
fixed frame, like tissue anchored to the interior).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
from numba import njit
from pydantic import model_validator

from foldframe.plugin import Force, Params, PluginError, RegionName, hookimpl, param
from foldframe.geometry.pair_offsets import pair_offset, point_offset
from foldframe_plugins._pair_kernels import pull
from foldframe_plugins.regional_growth import Vector3, scene_region

if TYPE_CHECKING:
    from foldframe.core.state import State

FIBRE_MIN_LENGTH = 1e-9
"""mm: below this length a fibre has no direction and pulls with no force."""

FIBRE_FILE_SUFFIXES = (".npy", ".txt", ".csv")


@njit(cache=True)
def add_fibre_forces(x: np.ndarray, pairs: np.ndarray, anchored: np.ndarray, anchors: np.ndarray,
                     tension: float, f: np.ndarray) -> None:
    """Add constant-tension fibre forces to ``f`` (n_vertices, 3).

    x (n_vertices, 3) mm; pairs (n_pair_fibres, 2) int64 vertex-vertex fibres;
    anchored (n_anchor_fibres,) int64 vertices tied to anchors (n_anchor_fibres, 3) mm;
    tension: force.
    """
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        dx, dy, dz, d = pair_offset(x, i, j)
        if d <= FIBRE_MIN_LENGTH:
            continue
        scale = tension / d
        pull(f, i, scale, dx, dy, dz)
        pull(f, j, -scale, dx, dy, dz)
    for s in range(anchored.shape[0]):
        i = anchored[s]
        dx, dy, dz, d = point_offset(x, i, anchors[s])
        if d <= FIBRE_MIN_LENGTH:
            continue
        pull(f, i, tension / d, dx, dy, dz)


@njit(cache=True)
def add_fibre_stiffness(x: np.ndarray, pairs: np.ndarray, anchored: np.ndarray, anchors: np.ndarray,
                        tension: float, out: np.ndarray) -> None:
    """Add ``T / d`` per fibre end to ``out`` (n_vertices,), force/mm (arguments as :func:`add_fibre_forces`)."""
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        weight = tension / max(pair_offset(x, i, j)[3], FIBRE_MIN_LENGTH)
        out[i] += weight
        out[j] += weight
    for s in range(anchored.shape[0]):
        i = anchored[s]
        out[i] += tension / max(point_offset(x, i, anchors[s])[3], FIBRE_MIN_LENGTH)


@njit(cache=True)
def fibre_energy(x: np.ndarray, pairs: np.ndarray, anchored: np.ndarray, anchors: np.ndarray,
                 tension: float) -> float:
    """``T`` times the total fibre length, force*mm (arguments as :func:`add_fibre_forces`)."""
    total = 0.0
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        total += pair_offset(x, i, j)[3]
    for s in range(anchored.shape[0]):
        i = anchored[s]
        total += point_offset(x, i, anchors[s])[3]
    return tension * total


class AxonTensionParams(Params):
    tension: float = param(0.05, "force", "constant tension T of every fibre", ge=0)
    file: Path | None = param(None, "", "fibre file (.npy, .txt, .csv): rows 'i j' or 'i x y z'")
    rule: Literal["radial", "pairs"] | None = param(None, "", "rule making the fibres instead of a file")
    region: RegionName | None = param(None, "", "scene region whose vertices get fibres "
                                      "(radial: default all; pairs: A)")
    to_region: RegionName | None = param(None, "", "pairs: scene region B holding the fibres' other ends")
    every: int = param(1, "", "take every every-th vertex of region, in index order", ge=1)
    anchor: Vector3 | None = param(None, "mm", "radial: the fixed point (default: mean vertex position)")

    @model_validator(mode="after")
    def _consistent_source(self) -> "AxonTensionParams":
        if (self.file is None) == (self.rule is None):
            raise ValueError("give exactly one of file (a fibre list) or rule ('radial' or 'pairs')")
        given = self.model_fields_set
        if self.file is not None:
            extra = [k for k in ("region", "to_region", "every", "anchor") if k in given]
            if extra:
                raise ValueError(f"{', '.join(extra)} only apply to a rule, not to file")
        elif self.rule == "radial":
            if self.to_region is not None:
                raise ValueError("to_region applies to rule 'pairs', not 'radial'")
        else:
            if self.region is None or self.to_region is None:
                raise ValueError("rule 'pairs' needs region (A) and to_region (B)")
            if self.anchor is not None:
                raise ValueError("anchor applies to rule 'radial', not 'pairs'")
        return self


def _file_rows(path: Path) -> list[tuple[str, list[float]]]:
    """(row label for messages, values) per fibre row of a fibre file."""
    if path.suffix.lower() == ".npy":
        table = np.load(path, allow_pickle=False)
        if table.ndim != 2 or table.shape[1] not in (2, 4):
            raise PluginError(f"axon-tension: {path} has shape {table.shape}, "
                              "expected (n, 2) rows 'i j' or (n, 4) rows 'i x y z'")
        return [(f"row {r + 1}", row.tolist()) for r, row in enumerate(table)]
    separator = "," if path.suffix.lower() == ".csv" else None
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        try:
            values = [float(v) for v in text.split(separator)]
        except ValueError:
            raise PluginError(f"axon-tension: {path} line {number}: {text!r} is not a list of numbers") from None
        rows.append((f"line {number}", values))
    return rows


def read_fibre_file(path: Path, n_vertices: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fibres from a file (format: module docstring): vertex pairs (n, 2) int64, anchored
    vertices (m,) int64, anchor points (m, 3) float64 mm.  One-line PluginError naming the
    file and row for a missing file, a malformed row or an index outside 0..n_vertices-1."""
    path = Path(path)
    if path.suffix.lower() not in FIBRE_FILE_SUFFIXES:
        raise PluginError(f"axon-tension: {path}: unknown fibre file kind; "
                          f"expected one of {', '.join(FIBRE_FILE_SUFFIXES)}")
    if not path.is_file():
        raise PluginError(f"axon-tension: fibre file {path} not found")
    pairs, anchored, anchors = [], [], []

    def vertex(value: float, where: str) -> int:
        if not (math.isfinite(value) and value == int(value) and 0 <= value < n_vertices):
            raise PluginError(f"axon-tension: {path} {where}: vertex index {value:g} is not an integer "
                              f"in 0..{n_vertices - 1}")
        return int(value)

    for where, values in _file_rows(path):
        if len(values) == 2:
            i, j = vertex(values[0], where), vertex(values[1], where)
            if i == j:
                raise PluginError(f"axon-tension: {path} {where}: fibre joins vertex {i} to itself")
            pairs.append((i, j))
        elif len(values) == 4:
            if not all(math.isfinite(v) for v in values[1:]):
                raise PluginError(f"axon-tension: {path} {where}: point {values[1:]} is not finite")
            anchored.append(vertex(values[0], where))
            anchors.append(values[1:])
        else:
            raise PluginError(f"axon-tension: {path} {where}: {len(values)} values, "
                              "expected 2 ('i j') or 4 ('i x y z')")
    return (np.array(pairs, dtype=np.int64).reshape(-1, 2), np.array(anchored, dtype=np.int64),
            np.array(anchors, dtype=np.float64).reshape(-1, 3))


class AxonTension(Force):
    """Constant-tension fibres between vertices, or from vertices to fixed points."""

    name = "axon-tension"
    Params = AxonTensionParams
    reads = ("position",)
    writes = ("force",)

    fibre_pairs: np.ndarray
    """(n_pair_fibres, 2) int64: vertex-vertex fibres (set at setup)."""
    anchored_vertices: np.ndarray
    """(n_anchor_fibres,) int64: vertices tied to fixed points (set at setup)."""
    anchor_points: np.ndarray
    """(n_anchor_fibres, 3) float64 mm: the fixed point of each such fibre (set at setup)."""

    def setup(self, state: State) -> None:
        p = self.params
        n = state.surface.n_vertices
        no_pairs = np.empty((0, 2), dtype=np.int64)
        if p.file is not None:
            pairs, anchored, anchors = read_fibre_file(p.file, n)
        else:
            region = np.ones(n, dtype=bool) if p.region is None else scene_region(state, p.region, self.name)
            ends = np.flatnonzero(region)[::p.every].astype(np.int64)
            if ends.size == 0:
                raise PluginError(f"axon-tension: region '{p.region}' holds no vertex")
            if p.rule == "radial":
                anchor = state.position.mean(axis=0) if p.anchor is None else np.asarray(p.anchor, dtype=np.float64)
                pairs, anchored, anchors = no_pairs, ends, np.tile(anchor, (len(ends), 1))
            else:
                pairs, anchored, anchors = self._nearest_pairs(state, ends), np.empty(0, np.int64), np.empty((0, 3))
        self.fibre_pairs = np.ascontiguousarray(pairs, dtype=np.int64)
        self.anchored_vertices = np.ascontiguousarray(anchored, dtype=np.int64)
        self.anchor_points = np.ascontiguousarray(anchors, dtype=np.float64)

    def _nearest_pairs(self, state: State, ends: np.ndarray) -> np.ndarray:
        from scipy.spatial import cKDTree

        targets = np.flatnonzero(scene_region(state, self.params.to_region, self.name))
        if targets.size == 0 or (targets.size == 1 and np.array_equal(ends, targets)):
            raise PluginError(f"axon-tension: to_region '{self.params.to_region}' has no vertex to tie to")
        x = state.position
        k = min(2, targets.size)
        _, nearest = cKDTree(x[targets]).query(x[ends], k=k)
        nearest = targets[np.asarray(nearest).reshape(len(ends), k)]
        other = np.where(nearest[:, 0] != ends, nearest[:, 0], nearest[:, -1])
        keep = other != ends
        return np.stack([ends[keep], other[keep]], axis=1)

    def add_force(self, state: State) -> None:
        add_fibre_forces(state.position, self.fibre_pairs, self.anchored_vertices, self.anchor_points,
                         float(self.params.tension), state.force)

    def add_stiffness(self, state: State, out: np.ndarray) -> None:
        add_fibre_stiffness(state.position, self.fibre_pairs, self.anchored_vertices, self.anchor_points,
                            float(self.params.tension), out)

    def energy(self, state: State) -> float:
        return float(fibre_energy(state.position, self.fibre_pairs, self.anchored_vertices, self.anchor_points,
                                  float(self.params.tension)))


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [AxonTension]
