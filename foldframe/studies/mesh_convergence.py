"""The error against the mesh: the paper run on successive subdivisions of the default scene.

Vertex counts differ between levels, so runs are compared through their measures
(3D GI, mean |Gaussian curvature|, area at the end), not vertex by vertex.  Each level
runs the explicit scheme at its stable step (:func:`foldframe.studies.simulations.stable_dt`) and the
faster integrators; the *mesh error* of a level is the difference of its explicit
measures from the next finer level's, the *time-step error* of a configuration the
difference from the explicit run on the same mesh.  A configuration whose time-step
error is well below the mesh error loses nothing a finer mesh would have bought.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

from foldframe.studies.simulations import stable_dt
from foldframe.studies.precision import run_config

# (label, integrator table, dt; None = the level's stable explicit step)
MESH_CONFIGS: list[tuple[str, dict, float | None]] = [
    ("explicit", {"name": "newmark", "gamma": 0.5}, None),
    ("adaptive", {"name": "adaptive-newmark"}, 1.0),
    ("implicit", {"name": "implicit-newmark"}, 1.0),
]


@dataclass
class MeshRow:
    """One configuration on one mesh level: its cost and its measures at the end."""

    subdivisions: int
    n_vertices: int
    integrator: str
    dt: float
    wall_s: float
    status: str
    gi: float | None = None
    mean_abs_k: float | None = None
    area: float | None = None
    gi_step_error: float | None = None
    """|GI - GI of the explicit run on the same mesh|"""


def mesh_study(levels: tuple[int, ...] = (4, 5, 6), reference_level: int | None = 7, t_end: float = 200.0,
               configs: list[tuple[str, dict, float | None]] | None = None) -> dict:
    """Run every configuration on every level (and the explicit scheme on ``reference_level``).

    Returns ``{"t_end", "rows": [MeshRow as dict], "mesh_errors": [{subdivisions, gi_error,
    mean_abs_k_error, against}]}``: the mesh error of each level's explicit run against the
    next finer level run.
    """
    from foldframe.geometry.snapshot_measures import measure_snapshot

    configs = configs or MESH_CONFIGS
    end = round(t_end, 6)
    rows: list[MeshRow] = []
    plan = [(level, cfg) for level in levels for cfg in configs]
    if reference_level is not None:
        plan.append((reference_level, configs[0]))
    for level, (label, integrator, dt) in plan:
        step = stable_dt(level) if dt is None else dt
        wall, status, positions = run_config(integrator, step, level, t_end)
        row = MeshRow(subdivisions=level, n_vertices=0, integrator=label, dt=step, wall_s=round(wall, 3),
                      status=status.split(";")[0][:160])
        if end in positions:
            m = measure_snapshot(positions[end], positions["faces"])
            row.n_vertices = int(positions[end].shape[0])
            row.gi, row.mean_abs_k, row.area = m.gyrification_index, m.mean_abs_gaussian_curvature, m.area
        rows.append(row)
    explicit = {r.subdivisions: r for r in rows if r.integrator == configs[0][0] and r.gi is not None}
    for r in rows:
        base = explicit.get(r.subdivisions)
        if r.gi is not None and base is not None:
            r.gi_step_error = abs(r.gi - base.gi)
    mesh_errors = []
    ordered = sorted(explicit)
    for coarse, fine in zip(ordered, ordered[1:]):
        c, f = explicit[coarse], explicit[fine]
        mesh_errors.append({"subdivisions": coarse, "against": fine, "gi_error": abs(c.gi - f.gi),
                            "mean_abs_k_error": abs(c.mean_abs_k - f.mean_abs_k)})
    return {"t_end": t_end, "rows": [asdict(r) for r in rows], "mesh_errors": mesh_errors}


def format_mesh_study(result: dict) -> str:
    """A readable table of :func:`mesh_study`'s result."""
    lines = [f"paper model, t = 0..{result['t_end']:g}; measures at the end",
             f"{'subdiv':>6}{'vertices':>9}  {'integrator':<10}{'dt':>7}{'wall s':>9}{'GI':>8}{'mean|K|':>9}"
             f"{'GI step err':>12}  status"]
    for r in result["rows"]:
        def f(v, fmt):
            return format(v, fmt) if v is not None else "-"
        lines.append(f"{r['subdivisions']:>6}{r['n_vertices']:>9}  {r['integrator']:<10}{r['dt']:>7g}"
                     f"{r['wall_s']:>9.1f}{f(r['gi'], '.4f'):>8}{f(r['mean_abs_k'], '.4f'):>9}"
                     f"{f(r['gi_step_error'], '.4f'):>12}  {r['status'][:50]}")
    for e in result["mesh_errors"]:
        lines.append(f"mesh error of {e['subdivisions']} subdivisions against {e['against']}: GI "
                     f"{e['gi_error']:.4f}, mean |K| {e['mean_abs_k_error']:.4f} 1/mm^2")
    return "\n".join(lines)
