"""The converged-brain check of issue 20: the volumetric model on fetal22 at two mesh resolutions.

Two runs of one spec on two tetrahedral meshes of the same brain are compared snapshot by snapshot
through their measures (3D GI, fold wavelength): the meshes differ in their vertices, so not node by
node.  Every stored snapshot of each run is also checked for

- inverted tets: the signed volume of every tet from the store's ``node_position`` (the file's node
  order) and the scene's tets, counted here from the positions (not the plugin's own report, which is
  kept beside it: ``neo-hookean``'s ``inverted_tets`` counts the tets in its inverted-element branch);
- self-intersections of the outer surface, by ipctk (the IPC Toolkit's ``has_intersections``, an
  implementation written outside this project; a test dependency of foldframe, imported only here).

The finer member is fetal22's own surface ``r(u) u`` (:func:`foldframe.io.scenes.fetal22.radius`) on
the directions of a class-I geodesic sphere of any frequency ``n`` (10 n^2 + 2 vertices; the built-in
``subdivisions = s`` is ``n = 2^s``), so that a resolution between two subdivision levels can be run:
:func:`write_fetal22_volume` tetrahedralizes it with the project's mesher and writes a ``.mesh`` file
a spec names with ``[scene] mesh = ...``, ``normalise = false`` (mm, as the built-in).

``python -m foldframe.studies.volume_convergence mesh 24 FILE.mesh`` writes such a mesh (uniform, at
the surface's mean edge); ``... mesh 24 FILE.mesh --plate-edge 1.417 --edge 4.25 --plate-depth 3
--ramp 6`` a mesh graded by depth (:class:`~foldframe.geometry.tetrahedralize.PlateGrading`: tets of
1.417 mm through the top 3 mm, growing to 4.25 mm over the next 6 mm), the specs of
docs/examples/volume_convergence/graded_*.toml;
``... compare COARSE.zarr FINE.zarr [FINER.zarr ...] --specs SPEC ...`` prints every snapshot's checks
of each run and the comparison of each run with the next finer one (the scenes are rebuilt from the
specs for their tets).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from foldframe.errors import FoldframeError
from foldframe.geometry.tet_quality import signed_volumes
from foldframe.geometry.tetrahedralize import PlateGrading, tetrahedralize


def geodesic_sphere(frequency: int) -> tuple[np.ndarray, np.ndarray]:
    """Class-I geodesic sphere: each icosahedron face cut into ``frequency^2`` triangles, projected.

    Returns unit directions ``(10 n^2 + 2, 3)`` float64 and outward-oriented faces ``(20 n^2, 3)`` int64.
    """
    import trimesh

    n = int(frequency)
    if n < 1:
        raise FoldframeError(f"geodesic sphere: frequency must be a positive integer, got {frequency!r}")
    ico = trimesh.creation.icosahedron()
    corners = np.asarray(ico.vertices, dtype=np.float64)[np.asarray(ico.faces)]       # (20, 3, 3)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij"))
    keep = i + j <= n
    i, j = i[keep], j[keep]
    local = {(a, b): k for k, (a, b) in enumerate(zip(i.tolist(), j.tolist()))}
    up = [(local[a, b], local[a + 1, b], local[a, b + 1]) for a, b in zip(i, j) if a + b <= n - 1]
    down = [(local[a + 1, b], local[a + 1, b + 1], local[a, b + 1]) for a, b in zip(i, j) if a + b <= n - 2]
    triangles = np.array(up + down, dtype=np.int64)                                   # (n^2, 3)
    points = (corners[:, 0, None] + (i[:, None] / n) * (corners[:, 1] - corners[:, 0])[:, None]
              + (j[:, None] / n) * (corners[:, 2] - corners[:, 0])[:, None])          # (20, m, 3)
    points = points.reshape(-1, 3)
    faces = (triangles[None] + len(i) * np.arange(20)[:, None, None]).reshape(-1, 3)
    # points on shared edges are computed from two faces: merge them (their spacing is ~1/n, rounding 1e-9)
    _, first, inverse = np.unique(np.round(points, 9), axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)                                                         # keep first-seen order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    directions = points[first[order]]
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    return directions, rank[inverse.ravel()][faces]


def fetal22_surface(frequency: int) -> tuple[np.ndarray, np.ndarray]:
    """fetal22's brain surface on a geodesic sphere of ``frequency``: vertices (n, 3) mm, faces (m, 3)."""
    from foldframe.io.scenes.fetal22 import radius

    directions, faces = geodesic_sphere(frequency)
    return directions * radius(directions)[:, None], faces


def write_fetal22_volume(frequency: int, path: str | Path, edge_length: float | None = None,
                         plate: PlateGrading | None = None) -> Path:
    """Tetrahedralize :func:`fetal22_surface` (gmsh) and write it as a ``.mesh`` file (mm).

    edge_length : interior edge, mm (None: the surface's mean edge; with ``plate``, 3 ``plate.edge``)
    plate : a mesh graded by depth (:class:`~foldframe.geometry.tetrahedralize.PlateGrading`), not
        cached; None: the uniform mesh, cached.  Returns ``path``.
    """
    from foldframe.io.tet_cache import cached_tetrahedralization
    from foldframe.io.tet_mesh_files import write_mesh

    vertices, faces = fetal22_surface(frequency)
    source = f"fetal22 at frequency {frequency}"
    if plate is None:
        nodes, tets = cached_tetrahedralization(vertices, faces, edge_length, source=source)
    else:
        nodes, tets = tetrahedralize(vertices, faces, edge_length, plate=plate, source=source)
    return write_mesh(path, nodes, tets, faces)


def self_intersecting(positions: np.ndarray, faces: np.ndarray) -> bool:
    """Whether the triangle surface ``positions`` (n, 3) mm, ``faces`` (m, 3) intersects itself (ipctk)."""
    try:
        import ipctk
    except ImportError:
        raise FoldframeError("the independent self-intersection check needs ipctk (pip install ipctk, or "
                             "foldframe's [test] extra)") from None
    import trimesh

    edges = trimesh.Trimesh(positions, faces, process=False).edges_unique
    x = np.asfortranarray(positions, dtype=np.float64)
    mesh = ipctk.CollisionMesh(x, np.asfortranarray(edges, dtype=np.int32), np.asfortranarray(faces, dtype=np.int32))
    return bool(ipctk.has_intersections(mesh, x))


@dataclass
class SnapshotCheck:
    """One stored snapshot of a volumetric run: its measures and its health."""

    time: float
    gyrification_index: float
    fold_wavelength: float              # mm
    inverted_tets: int                  # tets of signed volume <= 0, from the stored node positions
    plugin_inverted_tets: float         # neo-hookean's report (tets in its inverted-element branch)
    smallest_volume_ratio: float        # min over tets of V / V0
    self_intersecting: bool             # the outer surface, by ipctk


def file_order_tets(scene) -> np.ndarray:
    """The scene volume's tets (n_tets, 4) in its source's node numbering (the store's ``node_position``)."""
    volume = scene.volume
    if volume is None:
        raise FoldframeError(f"scene '{scene.name}' has no volume")
    return volume.file_order[volume.tets]


def check_snapshots(ds: xr.Dataset, tets: np.ndarray) -> list[SnapshotCheck]:
    """:class:`SnapshotCheck` of every snapshot of the run ``ds`` whose tets (file order) are ``tets``."""
    faces = np.asarray(ds["faces"].values)
    nodes = np.asarray(ds["node_position"].values, dtype=np.float64)                  # (time, node, 3)
    v0 = signed_volumes(nodes[0], tets)
    plugin = ds["inverted_tets"].values if "inverted_tets" in ds else np.full(len(nodes), np.nan)
    rows = []
    for k, t in enumerate(np.asarray(ds["time"].values, dtype=float)):
        ratio = signed_volumes(nodes[k], tets) / v0
        rows.append(SnapshotCheck(time=t, gyrification_index=float(ds["gyrification_index"][k]),
                                  fold_wavelength=float(ds["fold_wavelength"][k]),
                                  inverted_tets=int(np.count_nonzero(ratio <= 0)),
                                  plugin_inverted_tets=float(plugin[k]), smallest_volume_ratio=float(ratio.min()),
                                  self_intersecting=self_intersecting(np.asarray(ds["position"][k].values), faces)))
    return rows


def compare_resolutions(coarse: list[SnapshotCheck], fine: list[SnapshotCheck]) -> list[dict[str, float]]:
    """Per common snapshot time: both GIs and wavelengths, the GI difference (fine - coarse) and the
    wavelength's relative difference ((fine - coarse) / fine)."""
    by_time = {round(row.time, 9): row for row in fine}
    out = []
    for a in coarse:
        b = by_time.get(round(a.time, 9))
        if b is None:
            continue
        out.append({"time": a.time, "gi_coarse": a.gyrification_index, "gi_fine": b.gyrification_index,
                    "gi_difference": b.gyrification_index - a.gyrification_index,
                    "wavelength_coarse": a.fold_wavelength, "wavelength_fine": b.fold_wavelength,
                    "wavelength_relative_difference": (b.fold_wavelength - a.fold_wavelength) / b.fold_wavelength})
    return out


def format_checks(label: str, rows: list[SnapshotCheck]) -> str:
    """A plain-text table of one run's snapshot checks."""
    lines = [f"{label}", "   time      GI  wavelength  inverted (plugin)  min V/V0  self-intersecting (ipctk)"]
    lines += [f"  {r.time:5.3f}  {r.gyrification_index:6.4f}  {r.fold_wavelength:8.2f}  {r.inverted_tets:8d} "
              f"({r.plugin_inverted_tets:g})  {r.smallest_volume_ratio:8.4f}  {'YES' if r.self_intersecting else 'no'}"
              for r in rows]
    return "\n".join(lines)


def claim_margin(left: dict[int, float], right: dict[int, float]) -> dict[str, float]:
    """A claim ``left > right`` over seeds: per-seed values (seed -> value) of the two sides.

    Returns the smallest per-seed difference ``left - right`` (the claim holds for every seed when it is
    > 0), the mean difference, and the seed spread (largest max - min over seeds of either side): a
    margin is "beyond the seed noise" when the smallest difference exceeds the spread.
    """
    seeds = sorted(set(left) & set(right))
    if not seeds:
        raise FoldframeError("claim margin: the two sides share no seed")
    differences = np.array([left[k] - right[k] for k in seeds])
    spread = max(np.ptp([left[k] for k in seeds]), np.ptp([right[k] for k in seeds]))
    return {"smallest_difference": float(differences.min()), "mean_difference": float(differences.mean()),
            "seed_spread": float(spread), "n_seeds": len(seeds)}


def render_brains(runs: dict[str, xr.Dataset], path: str | Path, times: list[float], views=("sagittal", "axial")) -> list[Path]:
    """The folded brains, rows = runs, columns = ``times``, one PNG per view (``path`` with the view's name)."""
    from foldframe.report.figures import render_snapshot_grid

    path = Path(path)
    return [render_snapshot_grid(runs, path.with_name(f"{path.stem}_{view}{path.suffix}"), times, view=view)
            for view in views]


def _scene_of(spec_path: str):
    from foldframe.experiments.experiment import build_scene
    from foldframe.experiments.launch import load_spec

    plan = load_spec(spec_path)
    return build_scene(plan.spec, base_dir=plan.base_dir)


def _compare(args: argparse.Namespace) -> int:
    from foldframe.experiments.results import open_run

    if len(args.stores) < 2 or len(args.specs) != len(args.stores):
        raise FoldframeError(f"compare: {len(args.stores)} stores and {len(args.specs)} specs; give at least two "
                             "stores, coarsest first, and one spec per store")
    checks = []
    for store, spec in zip(args.stores, args.specs):
        rows = check_snapshots(open_run(store), file_order_tets(_scene_of(spec)))
        print(format_checks(store, rows))
        checks.append(rows)
    for k in range(len(checks) - 1):
        print(f"{args.stores[k]} (coarse) against {args.stores[k + 1]} (fine)")
        print("   time  GI coarse  GI fine      dGI  wavelength coarse   fine  relative")
        for c in compare_resolutions(checks[k], checks[k + 1]):
            print(f"  {c['time']:5.3f}     {c['gi_coarse']:.4f}   {c['gi_fine']:.4f}  {c['gi_difference']:+.4f}"
                  f"             {c['wavelength_coarse']:6.2f} {c['wavelength_fine']:6.2f}  "
                  f"{c['wavelength_relative_difference']:+.3f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``mesh FREQUENCY PATH [--plate-edge ...]``: write fetal22's volume at a geodesic frequency;
    ``compare COARSE FINE ... --specs A B ...``: print the runs' snapshot checks and their comparisons."""
    parser = argparse.ArgumentParser(prog="python -m foldframe.studies.volume_convergence")
    commands = parser.add_subparsers(dest="command", required=True)
    mesh = commands.add_parser("mesh", help="write fetal22's volume at a geodesic frequency as a .mesh file")
    mesh.add_argument("frequency", type=int)
    mesh.add_argument("path")
    mesh.add_argument("--edge", type=float, help="interior (core) edge, mm")
    mesh.add_argument("--plate-edge", type=float, help="grade the mesh: this edge (mm) through the plate ...")
    mesh.add_argument("--plate-depth", type=float, default=3.0, help="... to this depth below the surface (mm)")
    mesh.add_argument("--ramp", type=float, help="then growing to the core's edge over this depth (mm)")
    compare = commands.add_parser("compare", help="check two runs' snapshots and compare them")
    compare.add_argument("stores", nargs="+", help="the runs' result stores, coarsest first (at least two)")
    compare.add_argument("--specs", nargs="+", required=True, help="the runs' spec files, one per store (for the tets)")
    args = parser.parse_args(argv)
    if args.command == "mesh":
        plate = None if args.plate_edge is None else PlateGrading(args.plate_edge, args.plate_depth, args.ramp)
        print(write_fetal22_volume(args.frequency, args.path, args.edge, plate))
        return 0
    return _compare(args)


if __name__ == "__main__":
    import sys

    try:
        raise SystemExit(main())
    except FoldframeError as error:  # a user's mistake: one line, no traceback
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
