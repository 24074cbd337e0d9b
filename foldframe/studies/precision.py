"""The work-precision study: wall time against error for each integrator and step size.

Every configuration runs the paper model (``hypotheses/base.toml``'s forces with
the static skull and self-intersection) on the default scene from the same start
to ``t_end``; its error is measured against a reference run (the explicit
scheme at a small step) with :mod:`foldframe.studies.reference_error`: the shape after rigid
alignment at half time and at the end, and the final GI and mean |K|.  A
Richardson-style check says whether the reference is converged: the errors of
the explicit scheme at dt and dt/2 should shrink by the scheme's order.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from foldframe.studies.reference_error import relative_shape_error

# (label, integrator table with its stability policy, dt)
PAPER_SCHEME = {"name": "newmark", "gamma": 0.5, "rest_update": "after-step"}
"""The paper's order: growth and plasticity after the step (first order)."""
MEASURED = {"name": "newmark", "gamma": 0.5, "stability": "measured"}

DEFAULT_CONFIGS: list[tuple[str, dict, float]] = [
    ("paper scheme", PAPER_SCHEME, 0.05),
    ("explicit", {"name": "newmark", "gamma": 0.5}, 0.025),
    ("explicit", {"name": "newmark", "gamma": 0.5}, 0.05),
    ("explicit", MEASURED, 0.1),
    ("explicit", MEASURED, 0.125),
    ("explicit", MEASURED, 1 / 6),
    ("adaptive tol=1e-4", {"name": "adaptive-newmark", "tol": 1e-4}, 1.0),
    ("adaptive tol=1e-6", {"name": "adaptive-newmark", "tol": 1e-6}, 1.0),
    ("implicit", {"name": "implicit-newmark"}, 0.25),
    ("implicit", {"name": "implicit-newmark"}, 0.5),
    ("implicit", {"name": "implicit-newmark"}, 1.0),
    ("implicit", {"name": "implicit-newmark"}, 2.0),
    ("quasi-static", {"name": "quasi-static"}, 10.0),
]
REFERENCE = ("explicit", {"name": "newmark", "gamma": 0.5}, 0.0125)


@dataclass
class PrecisionRow:
    """One configuration: its cost and its errors against the reference."""

    integrator: str
    dt: float
    wall_s: float
    status: str
    shape_error_early: float | None = None
    shape_error_mid: float | None = None
    shape_error_end: float | None = None
    gi: float | None = None
    gi_error: float | None = None
    mean_abs_k_error: float | None = None


def _spec(integrator: dict, dt: float, subdivisions: int, t_end: float):
    from foldframe.experiments.paper_model import paper_constraints, paper_forces
    from foldframe.experiments.spec_loader import spec_from_dict

    return spec_from_dict({
        "scene": {"builtin": "fetal22", "params": {"subdivisions": subdivisions}, "noise": 0.01},
        "time": {"t_end": t_end, "dt": dt, "snapshot_every": t_end / 4},
        "integrator": integrator, "forces": paper_forces(), "constraints": paper_constraints(),
    }, "precision")


def run_config(integrator: dict, dt: float, subdivisions: int, t_end: float) -> tuple[float, str, dict]:
    """Run one configuration; returns wall time of the run (s), status and positions by time."""
    from foldframe.errors import FoldframeError
    from foldframe.experiments.experiment import build_simulation

    positions: dict[float, np.ndarray] = {}
    try:
        sim = build_simulation(_spec(integrator, dt, subdivisions, t_end))
    except FoldframeError as exc:
        return 0.0, f"refused: {exc}", positions
    faces = sim.state.surface.faces
    t0 = time.perf_counter()
    try:
        sim.run(on_snapshot=lambda s: positions.__setitem__(round(s.t, 6), s.position.copy()), progress=False)
        status = "complete"
    except FoldframeError as exc:
        status = f"failed: {exc}"
    wall = time.perf_counter() - t0
    positions["faces"] = faces
    return wall, status, positions


def precision_study(subdivisions: int = 4, t_end: float = 200.0, configs=None) -> dict:
    """Run the reference and every configuration; return rows, the reference and the Richardson check."""
    from foldframe.geometry.snapshot_measures import measure_snapshot

    configs = configs or DEFAULT_CONFIGS
    early, mid, end = round(t_end / 4, 6), round(t_end / 2, 6), round(t_end, 6)
    ref_wall, ref_status, ref = run_config(REFERENCE[1], REFERENCE[2], subdivisions, t_end)
    if ref_status != "complete":
        raise RuntimeError(f"reference run did not complete: {ref_status}")
    faces = ref["faces"]
    ref_measures = measure_snapshot(ref[end], faces)
    rows = []
    for label, integrator, dt in configs:
        wall, status, pos = run_config(integrator, dt, subdivisions, t_end)
        row = PrecisionRow(integrator=label, dt=dt, wall_s=round(wall, 3), status=status.split(";")[0][:160])
        if end in pos:
            m = measure_snapshot(pos[end], faces)
            row.shape_error_early = relative_shape_error(pos[early], ref[early])
            row.shape_error_mid = relative_shape_error(pos[mid], ref[mid])
            row.shape_error_end = relative_shape_error(pos[end], ref[end])
            row.gi = m.gyrification_index
            row.gi_error = abs(m.gyrification_index - ref_measures.gyrification_index)
            row.mean_abs_k_error = abs(m.mean_abs_gaussian_curvature - ref_measures.mean_abs_gaussian_curvature)
        rows.append(row)
    explicit = {r.dt: r for r in rows if r.integrator == "explicit" and r.shape_error_mid is not None}
    richardson = {}
    if 0.05 in explicit and 0.025 in explicit:
        for when in ("early", "mid", "end"):
            fine = getattr(explicit[0.025], f"shape_error_{when}")
            if fine:
                richardson[when] = getattr(explicit[0.05], f"shape_error_{when}") / fine
    return {"n_vertices": int(ref[end].shape[0]), "t_end": t_end,
            "reference": {"integrator": REFERENCE[0], "dt": REFERENCE[2], "wall_s": round(ref_wall, 3),
                          "gi": ref_measures.gyrification_index},
            "richardson_ratios": richardson, "rows": [asdict(r) for r in rows]}


def plot_precision(result: dict, path) -> None:
    """Wall time against the shape error at a quarter, half and all of the run, per integrator (log-log)."""
    from foldframe.report.figures import _matplotlib

    _, plt = _matplotlib()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), dpi=110)
    for label in dict.fromkeys(r["integrator"] for r in result["rows"]):
        rows = [r for r in result["rows"] if r["integrator"] == label and r["shape_error_mid"]]
        for ax, key in zip(axes, ("shape_error_early", "shape_error_mid", "shape_error_end")):
            ax.loglog([r[key] for r in rows], [r["wall_s"] for r in rows], "o-", label=label)
            for r in rows:
                ax.annotate(f"dt={r['dt']:g}", (r[key], r["wall_s"]), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
    for ax, when in zip(axes, ("t = t_end / 4", "t = t_end / 2", "t = t_end")):
        ax.set_xlabel(f"relative shape error at {when} (RMS / RMS radius)")
        ax.set_ylabel("wall time of the run (s)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"work-precision, paper model, {result['n_vertices']} vertices, "
                 f"reference: explicit dt = {result['reference']['dt']}")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def format_precision(result: dict) -> str:
    lines = [f"{result['n_vertices']} vertices, t = 0..{result['t_end']:g}; reference explicit dt = "
             f"{result['reference']['dt']} ({result['reference']['wall_s']:.1f} s, GI {result['reference']['gi']:.4f})",
             "Richardson ratios of the explicit shape errors, dt 0.05 / 0.025 (3: first order, 5: second): "
             + ", ".join(f"t_end/{ {'early': 4, 'mid': 2, 'end': 1}[k] }: {v:.2f}"
                         for k, v in result["richardson_ratios"].items()),
             f"{'integrator':<18}{'dt':>7}{'wall s':>9}{'err t/4':>11}{'err t/2':>11}{'err end':>11}{'GI':>8}"
             f"{'GI err':>9}  status"]
    for r in result["rows"]:
        def f(v, fmt):
            return format(v, fmt) if v is not None else "-"
        lines.append(f"{r['integrator']:<18}{r['dt']:>7g}{r['wall_s']:>9.2f}{f(r['shape_error_early'], '.2e'):>11}"
                     f"{f(r['shape_error_mid'], '.2e'):>11}{f(r['shape_error_end'], '.2e'):>11}"
                     f"{f(r['gi'], '.4f'):>8}{f(r['gi_error'], '.4f'):>9}  {r['status'][:60]}")
    return "\n".join(lines)
