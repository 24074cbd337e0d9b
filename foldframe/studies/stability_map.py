"""The stability map: hard cases run end to end, and what each one did (`foldframe bench --stability`).

Each :class:`HardCase` is the paper model (``hypotheses/base.toml``'s forces with the
static skull and self-intersection, on the default scene) with a few settings
changed: a step above the stability bound, the paper's ``gamma = 0`` without
damping, bending 100 times elasticity, sliver or very uneven triangles, fast
growth, a start against the skull, a closing fold.  The contract (issue 5) is
that each case either runs to its end or stops at once with one line naming the
bound or cause and the setting to change, and that no output ever holds a
non-finite value.  :func:`run_stability_map` runs the cases one after another and
records, per case, the outcome and its message, the wall time, the steps done,
the final 3D GI (against a reference case where one is named), whether every
snapshot was finite, and what the exact checker (:mod:`foldframe.geometry.intersections`)
finds in the last snapshot written: self-intersecting triangle pairs and vertices
inside the voxels the run's skull mode blocks.

The cases are data: to add a row (another integrator, say), append a
``HardCase(name, tests, spec={...}, integrator={"name": ...})`` to a copy of
:data:`DEFAULT_CASES`.  ``expect`` states the outcome the map should show;
``compare_to`` names a case whose final GI this one should reproduce (a purely
numerical change: step, integrator), so that a run that completes with a
different answer is flagged instead of passing unnoticed.
"""
from __future__ import annotations

import copy
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from foldframe.core.registry import PluginRegistry
    from foldframe.core.scene import Scene
    from foldframe.core.simulation import Simulation
    from foldframe.experiments.spec import Spec

COMPLETED = "completed"
REFUSED = "refused at start"
STOPPED = "stopped"
CRASHED = "crashed"  # anything but a FoldframeError: a bug in foldframe, never a user's mistake
OUTCOMES = (COMPLETED, REFUSED, STOPPED, CRASHED)

GI_TOLERANCE = 0.005
"""A completed case whose final GI differs from its ``compare_to`` case's by more is flagged
*suspect*: it ran to the end but gave another answer (the work-precision study,
``docs/speed_vs_error.md``, finds GI errors of at most 0.001 for explicit steps up to dt = 0.2)."""

PAPER_INTEGRATOR: dict[str, Any] = {"name": "newmark", "gamma": 0.5}
UNCHECKED_START = "not run (integrator.stability = 'off')"
NO_START_CHECK = "n/a"  # an integrator outside the explicit family: no start-of-run bound applies
MEASURED = {"stability": "measured"}  # past Gershgorin's bound, within the measured (Lanczos) one
UNCHECKED = {"stability": "off"}  # no start check at all: what the checks are there to prevent


@dataclass(frozen=True)
class HardCase:
    """One row of the stability map.

    name : short unique name (the table's first column)
    tests : what the case tests, one sentence
    spec : overrides merged (``foldframe.experiments.spec.deep_merge``) over the paper spec of
        :func:`base_spec_dict`, e.g. ``{"time": {"dt": 0.2}}`` or
        ``{"forces": {"bending": {"Kb": 100.0}}}``
    integrator : the whole ``[integrator]`` table (replacing the paper's explicit
        ``{"name": "newmark", "gamma": 0.5}``), e.g. ``{"name": "implicit-newmark"}``
    subdivisions : icosphere subdivisions of the mesh (5: the default scene, 10,242 vertices)
    t_end : model time of the run
    surface : ``surface(subdivisions) -> (vertices (n, 3) mm, faces (m, 3))``, a mesh of
        one's own instead of the default scene; it is written as GIFTI into a temporary
        folder and has no mask, so the skull constraint is dropped
    start : ``start(vertices (n, 3) mm, scene) -> vertices (n, 3)``, a change of the
        starting positions (before the spec's seeded noise)
    expect : the outcome the map should show (one of :data:`OUTCOMES`), or None
    compare_to : the name of a case whose final GI this one should reproduce
    """

    name: str
    tests: str
    spec: dict[str, Any] = field(default_factory=dict)
    integrator: dict[str, Any] | None = None
    subdivisions: int = 5
    t_end: float = 50.0
    surface: Callable[[int], tuple[np.ndarray, np.ndarray]] | None = None
    start: Callable[[np.ndarray, "Scene"], np.ndarray] | None = None
    expect: str | None = None
    compare_to: str | None = None


# --- meshes and starts of the hard cases -----------------------------------------------------
def sliver_sphere(subdivisions: int, fraction: float = 0.99, every: int = 85,
                  radius: float = 25.0) -> tuple[np.ndarray, np.ndarray]:
    """An icosphere (``radius`` mm) in which one triangle in ``every`` is a sliver: its third
    vertex slid ``fraction`` of the way to the middle of the opposite edge (``0.99``: the
    triangle keeps 1% of its height).  Returns (vertices (n, 3) mm, faces (m, 3) int64)."""
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    v = np.array(mesh.vertices)
    faces = np.array(mesh.faces, dtype=np.int64)
    rng = np.random.default_rng(3)
    chosen = faces[rng.choice(len(faces), max(1, len(faces) // every), replace=False)]
    _, first = np.unique(chosen[:, 2], return_index=True)  # each moved vertex once
    a, b, c = chosen[first].T
    v[c] += fraction * (0.5 * (v[a] + v[b]) - v[c])
    return v, faces


def uneven_sphere(subdivisions: int, squeeze: float = 6.0, radius: float = 25.0) -> tuple[np.ndarray, np.ndarray]:
    """An icosphere whose vertices crowd towards one pole: stereographic projection from the
    other pole, the plane scaled by ``squeeze``, projected back (a conformal map, so the
    triangles stay well shaped but their areas range over about ``squeeze^4``: 1,500 to 1
    at ``squeeze = 6``).  Returns (vertices (n, 3) mm, faces (m, 3) int64)."""
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    v = np.array(mesh.vertices)
    pole = v[:, 2] > 1.0 - 1e-12
    den = np.where(pole, 1.0, 1.0 - v[:, 2])
    px, py = squeeze * v[:, 0] / den, squeeze * v[:, 1] / den
    r2 = px * px + py * py
    w = np.stack([2.0 * px / (1.0 + r2), 2.0 * py / (1.0 + r2), (r2 - 1.0) / (r2 + 1.0)], axis=1)
    w[pole] = (0.0, 0.0, 1.0)
    return radius * w, np.array(mesh.faces, dtype=np.int64)


def push_top_into_skull(vertices: np.ndarray, scene: "Scene", depth: float = 3.0) -> np.ndarray:
    """The top tenth of the surface (by height) moved ``depth`` mm outwards from the centre:
    through the default scene's 2 mm gap into the skull."""
    x = vertices.copy()
    z = x[:, 2]
    top = z > z.max() - 0.1 * (z.max() - z.min())
    r = np.linalg.norm(x[top], axis=1, keepdims=True)
    x[top] *= 1.0 + depth / r
    return x


def _measured(integrator: dict[str, Any]) -> dict[str, Any]:
    return {**integrator, **MEASURED}


def _unchecked(integrator: dict[str, Any]) -> dict[str, Any]:
    return {**integrator, **UNCHECKED}


ADAPTIVE = {"name": "adaptive-newmark"}


GAMMA0 = {"name": "newmark", "gamma": 0.0}
CLOSING_FOLD_GROWTH = {"slab": {"point": [0.0, 0.0, 0.0], "normal": [1.0, 0.0, 0.0], "half_width": 4.0}, "m": 0.1}

DEFAULT_CASES: list[HardCase] = [
    HardCase("baseline", "the paper model at the paper's dt = 0.05 (explicit, gamma = 0.5): the reference",
             expect=COMPLETED),
    HardCase("dt-0.2", "a step above the explicit bound (w_max dt < 2 gives dt < 0.18 here)",
             spec={"time": {"dt": 0.2}}, expect=REFUSED),
    HardCase("dt-0.4", "a step twice further above the bound", spec={"time": {"dt": 0.4}}, expect=REFUSED),
    HardCase("dt-0.125-measured", "dt = 0.125: past Gershgorin's bound, within the measured one "
             "(integrator.stability = 'measured')", spec={"time": {"dt": 0.125}}, integrator=_measured(PAPER_INTEGRATOR),
             expect=COMPLETED, compare_to="baseline"),
    HardCase("dt-0.2-measured", "dt = 0.2 under the measured bound: just above it, refused",
             spec={"time": {"dt": 0.2}}, integrator=_measured(PAPER_INTEGRATOR), expect=REFUSED),
    HardCase("dt-0.4-unchecked", "dt = 0.4 with no check at all (integrator.stability = 'off'): "
             "what the checks prevent", spec={"time": {"dt": 0.4}}, integrator=_unchecked(PAPER_INTEGRATOR),
             compare_to="baseline"),
    HardCase("dt-0.4-adaptive", "adaptive-newmark with time.dt = 0.4: sub-steps under the measured bound",
             spec={"time": {"dt": 0.4}}, integrator=ADAPTIVE, expect=COMPLETED, compare_to="baseline"),
    HardCase("gamma0-c0", "the paper's corner beta = gamma = 0 without damping: amplifies at every dt",
             spec={"forces": {"damping": {"c": 0.0}}}, integrator=GAMMA0, expect=REFUSED),
    HardCase("gamma0-c0-measured", "the same under the measured bound: unstable at every dt, refused",
             spec={"forces": {"damping": {"c": 0.0}}}, integrator=_measured(GAMMA0), expect=REFUSED),
    HardCase("gamma0-c0-unchecked", "the same with no check at all",
             spec={"forces": {"damping": {"c": 0.0}}}, integrator=_unchecked(GAMMA0), compare_to="baseline"),
    HardCase("gamma0-c0-adaptive", "adaptive-newmark at gamma = 0 without damping: no stable sub-step exists",
             spec={"forces": {"damping": {"c": 0.0}}}, integrator={**ADAPTIVE, "gamma": 0.0}, expect=STOPPED),
    HardCase("gamma0-c1", "the paper's corner with relative damping c = 1 (inside the damping window)",
             spec={"forces": {"damping": {"c": 1.0}}}, integrator=GAMMA0, expect=COMPLETED, compare_to="baseline"),
    HardCase("gamma0-c3.5", "the paper's corner with too much damping (the window's upper end, 2/dt)",
             spec={"forces": {"damping": {"c": 3.5}}}, integrator=GAMMA0, expect=REFUSED),
    HardCase("Kb100", "bending stiffness 100x elasticity (Kb = 100, Kc = 1), explicit at dt = 0.05",
             spec={"forces": {"bending": {"Kb": 100.0}}}, expect=REFUSED),
    HardCase("Kb100-implicit", "the same with the implicit average-acceleration Newmark at dt = 0.25",
             spec={"forces": {"bending": {"Kb": 100.0}}, "time": {"dt": 0.25}},
             integrator={"name": "implicit-newmark"}, expect=COMPLETED),
    HardCase("Kb100-measured", "Kb = 100 explicit at dt = 0.05 under the measured bound",
             spec={"forces": {"bending": {"Kb": 100.0}}}, integrator=_measured(PAPER_INTEGRATOR),
             expect=COMPLETED, compare_to="Kb100-implicit"),
    HardCase("Kb100-dt-0.1-measured", "Kb = 100 explicit at dt = 0.1 under the measured bound: refused",
             spec={"forces": {"bending": {"Kb": 100.0}}, "time": {"dt": 0.1}}, integrator=_measured(PAPER_INTEGRATOR),
             expect=REFUSED),
    HardCase("Kb100-adaptive", "Kb = 100 with adaptive-newmark (time.dt = 0.25)",
             spec={"forces": {"bending": {"Kb": 100.0}}, "time": {"dt": 0.25}}, integrator=ADAPTIVE,
             expect=COMPLETED, compare_to="Kb100-implicit"),
    HardCase("slivers", "a user's sphere in which 1 triangle in 85 is a sliver of 1% of its height",
             surface=sliver_sphere, expect=COMPLETED),
    HardCase("uneven", "a user's sphere whose triangle areas range 1,500 to 1 (vertices crowd to a pole)",
             surface=uneven_sphere, expect=REFUSED),
    HardCase("uneven-dt-0.025", "the same at dt = 0.025, below the bound its refusal names (t_end 20: "
             "self-intersection is costly on this mesh)",
             surface=uneven_sphere, spec={"time": {"dt": 0.025}}, t_end=20.0, expect=COMPLETED),
    HardCase("growth-m0.02", "growth 10x the paper's (m = 0.02) under the static skull",
             spec={"forces": {"logistic-growth": {"m": 0.02}}}, expect=COMPLETED),
    HardCase("skull-gap-0.8", "a start touching the skull (gap 0.8 mm, about one voxel, instead of 2 mm)",
             spec={"scene": {"params": {"skull_gap": 0.8}}}, expect=COMPLETED),
    HardCase("start-in-skull", "a start whose top tenth is pushed 3 mm out, through the skull",
             start=push_top_into_skull, expect=REFUSED),
    HardCase("closing-fold", "the interhemispheric groove's walls grow 50x faster (m = 0.1 within 4 mm of "
             "x = 0) and close it: self-intersection must hold the walls apart; the walls' edges shrink "
             "below health.min_stretch = 1/3 of their rest length",
             spec={"forces": {"regional-growth": CLOSING_FOLD_GROWTH}}, expect=STOPPED),
    HardCase("closing-fold-min-stretch-0.2", "the same with the compression limit the stop names widened "
             "(health.min_stretch = 0.2)",
             spec={"forces": {"regional-growth": CLOSING_FOLD_GROWTH}, "health": {"min_stretch": 0.2}},
             expect=COMPLETED),
]


# --- specs -----------------------------------------------------------------------------------
def base_spec_dict(subdivisions: int, t_end: float) -> dict[str, Any]:
    """The paper model on the default scene (as ``foldframe.studies.precision`` builds it), as a spec dict."""
    from foldframe.experiments.paper_model import paper_constraints, paper_forces

    return {
        "scene": {"builtin": "fetal22", "params": {"subdivisions": subdivisions}, "noise": 0.01},
        "time": {"t_end": t_end, "dt": 0.05},
        "integrator": dict(PAPER_INTEGRATOR),
        "forces": paper_forces(),
        "constraints": paper_constraints(),
    }


def case_spec(case: HardCase, subdivisions: int, t_end: float, workdir: Path) -> "Spec":
    """The validated spec of ``case`` at ``subdivisions`` and ``t_end``; a case's own mesh is
    written to ``workdir``.  Snapshots: about five, each a whole number of steps."""
    from foldframe.experiments.spec import deep_merge
    from foldframe.experiments.spec_loader import spec_from_dict

    data = deep_merge(base_spec_dict(subdivisions, t_end), case.spec)
    if case.integrator is not None:
        data["integrator"] = copy.deepcopy(case.integrator)
    if case.surface is not None:
        from foldframe.io.surface_files import save_gifti

        vertices, faces = case.surface(subdivisions)
        path = workdir / f"{case.name}.gii"
        save_gifti(path, vertices, faces)
        data["scene"] = {"surface": str(path), "noise": 0.0}
        data["constraints"].pop("skull", None)  # a bare mesh has no mask
    dt = float(data["time"]["dt"])
    data["time"].setdefault("snapshot_every", dt * max(1, round(t_end / 5.0 / dt)))
    return spec_from_dict(data, f"stability-map:{case.name}")


def _integrator_label(table: dict[str, Any]) -> str:
    """``name key=value ...``; ``stability = "measured"`` shows as ``measured``, ``"off"`` as ``unchecked``."""
    words = [str(table.get("name", "newmark"))]
    words += [f"{k}={v}" for k, v in table.items() if k not in ("name", "stability")]
    policy = table.get("stability", "error")
    if policy != "error":
        words.append({"off": "unchecked"}.get(policy, str(policy)))
    return " ".join(words)


def _blocking_mask(sim: "Simulation", spec: "Spec"):
    """The voxels the run's skull mode blocks (as ``foldframe check`` counts them), or None."""
    from foldframe.geometry.voxel_mask import SKULL, VoxelMask

    mask = sim.scene.mask
    if mask is None or "skull" not in spec.constraints:
        return None
    if spec.constraints["skull"].get("mode", "static") == "static":
        return mask
    labels = mask.labels.copy()
    labels[labels == SKULL] = 0
    return VoxelMask(labels=labels, affine=mask.affine, label_names=mask.label_names, source=mask.source)


def _start_check(sim: "Simulation") -> str:
    report = sim.stability
    if report is None:
        return UNCHECKED_START if sim.integrator.explicit else NO_START_CHECK
    if report.stable:
        return "passed"
    return f"Gershgorin's bound failed, the measured one passed (dt_max {report.measured_dt_max:.3g})"


def _finite(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


# --- running ---------------------------------------------------------------------------------
def run_case(case: HardCase, subdivisions: int | None = None, t_end: float | None = None,
             registry: "PluginRegistry | None" = None) -> dict[str, Any]:
    """Run one hard case (``subdivisions`` / ``t_end``: the case's own when None); one row.

    Keys: case, tests, integrator, dt, subdivisions, n_vertices, t_end, outcome (one of
    :data:`OUTCOMES`), message (the one-line error, or ""), start_check, wall_s (building
    and running), steps, t_reached, snapshots, gi_start, gi, area_ratio, finite (every
    snapshot's positions, velocities and measures), checked_t (time of the last snapshot,
    the one checked), min_stretch / max_stretch (extremes of edge length over rest length in
    the snapshots), intersecting_pairs, mask_vertices, backoffs (self-intersection
    back-off rounds: contacts), expect, as_expected; gi_delta and suspect are filled in
    by :func:`run_stability_map`.
    """
    from foldframe.errors import FoldframeError

    sub = case.subdivisions if subdivisions is None else subdivisions
    t_end = case.t_end if t_end is None else t_end
    row = _empty_row(case, sub, t_end)
    snaps = SnapshotRecord()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="foldframe-stability-") as tmp:
        try:
            spec, sim = _build_case(case, sub, t_end, Path(tmp), registry, row)
        except FoldframeError as exc:
            row.update(outcome=REFUSED, message=str(exc), wall_s=round(time.perf_counter() - t0, 2))
            return _judged(row)
        except Exception as exc:  # a bug: record it and go on with the map
            row.update(outcome=CRASHED, message=_one_line(exc), wall_s=round(time.perf_counter() - t0, 2))
            return _judged(row)
        row["start_check"] = _start_check(sim)
        try:
            sim.run(on_snapshot=snaps.record, progress=False)
            row["outcome"] = COMPLETED
        except FoldframeError as exc:
            row.update(outcome=STOPPED, message=str(exc))
        except Exception as exc:  # a bug: record it and go on with the map
            row.update(outcome=CRASHED, message=_one_line(exc))
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    _fill_from_run(row, sim, spec, snaps)
    return _judged(row)


def _empty_row(case: HardCase, subdivisions: int, t_end: float) -> dict[str, Any]:
    """A row of :func:`run_case` before the case is built: what the case says, nothing measured."""
    return {
        "case": case.name, "tests": case.tests,
        "integrator": _integrator_label(case.integrator or PAPER_INTEGRATOR),
        "dt": float(case.spec.get("time", {}).get("dt", 0.05)), "subdivisions": subdivisions, "n_vertices": None,
        "t_end": t_end, "outcome": None, "message": "", "start_check": "-", "wall_s": 0.0, "steps": 0,
        "t_reached": 0.0, "snapshots": 0, "gi_start": None, "gi": None, "area_ratio": None, "finite": None,
        "checked_t": None, "min_stretch": None, "max_stretch": None, "intersecting_pairs": None,
        "mask_vertices": None, "backoffs": None,
        "expect": case.expect, "as_expected": None, "gi_delta": None, "suspect": False,
    }


def _one_line(exc: Exception) -> str:
    return f"{type(exc).__name__}: {exc}".splitlines()[0]


def _build_case(case: HardCase, subdivisions: int, t_end: float, workdir: Path,
                registry: "PluginRegistry | None", row: dict[str, Any]) -> tuple["Spec", "Simulation"]:
    """The case's spec and simulation (its own mesh written to ``workdir``, its own start applied);
    ``row`` gets the spec's dt and the mesh's vertex count as soon as they are known."""
    from foldframe.experiments.experiment import build_scene, build_simulation

    spec = case_spec(case, subdivisions, t_end, workdir)
    row["dt"] = spec.time.dt
    scene = build_scene(spec)
    if case.start is not None:
        scene = replace(scene, surface=scene.surface.with_vertices(case.start(scene.surface.vertices.copy(), scene)))
    row["n_vertices"] = scene.surface.n_vertices
    return spec, build_simulation(spec, registry, scene=scene)


class SnapshotRecord:
    """What :func:`run_case` keeps of each snapshot: whether it was finite, its GI, area and the
    range of edge length over rest length, and the last positions (n_vertices, 3) mm and time."""

    def __init__(self) -> None:
        self.finite = True
        self.last: np.ndarray | None = None
        self.t: float | None = None
        self.gi: list[float] = []
        self.area: list[float] = []
        self.stretch: list[tuple[float, float]] = []

    def record(self, state) -> None:
        """The ``on_snapshot`` callback of :meth:`Simulation.run`."""
        from foldframe.core.health import motion_health_kernel
        from foldframe.geometry.snapshot_measures import measure_snapshot

        x, v = state.position, state.velocity
        ok = bool(np.isfinite(x).all() and np.isfinite(v).all())
        if ok:
            m = measure_snapshot(x, state.surface.faces)
            values = (m.gyrification_index, m.area, m.mean_abs_gaussian_curvature)
            ok = all(math.isfinite(float(value)) for value in values) and bool(np.isfinite(m.mean_curvature).all())
            self.gi.append(float(m.gyrification_index))
            self.area.append(float(m.area))
            _, _, _, max_ratio, _, min_ratio, _ = motion_health_kernel(x, v, state.surface.edges,
                                                                      state.rest_edge_length)
            self.stretch.append((float(min_ratio), float(max_ratio)))
        self.finite = self.finite and ok
        self.last, self.t = x.copy(), float(state.t)


def _fill_from_run(row: dict[str, Any], sim: "Simulation", spec: "Spec", snaps: SnapshotRecord) -> None:
    """The row's measured columns: steps, the snapshots' measures, the exact checker on the last
    snapshot (when finite), the self-intersection constraint's back-off rounds."""
    from foldframe.geometry.intersections import check_surface_positions

    row.update(steps=int(sim.state.step), t_reached=round(float(sim.state.t), 6), snapshots=len(snaps.gi),
               finite=snaps.finite, checked_t=snaps.t)
    if snaps.gi:
        row.update(gi_start=snaps.gi[0], gi=snaps.gi[-1], area_ratio=snaps.area[-1] / snaps.area[0],
                   min_stretch=min(lo for lo, _ in snaps.stretch), max_stretch=max(hi for _, hi in snaps.stretch))
    if snaps.last is not None and snaps.finite:
        report = check_surface_positions(snaps.last, sim.state.surface.faces, _blocking_mask(sim, spec),
                                         sim.state.surface.edges)
        row.update(intersecting_pairs=report.n_pairs, mask_vertices=report.n_mask_vertices)
    for constraint in sim.constraints:
        if constraint.name == "self-intersection" and hasattr(constraint, "n_rounds"):
            row["backoffs"] = int(constraint.n_rounds)


def _judged(row: dict[str, Any]) -> dict[str, Any]:
    if row["expect"] is not None:
        row["as_expected"] = row["outcome"] == row["expect"]
    return row


def run_stability_map(cases: list[HardCase] | None = None, subdivisions: int | None = None,
                      t_end: float | None = None, registry: "PluginRegistry | None" = None,
                      on_row: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Run every case in turn (default :data:`DEFAULT_CASES`); one row each (:func:`run_case`).

    ``subdivisions`` / ``t_end``: None runs each case at its own (the documented map);
    a number runs every case at it (a quick look, or the tests).  ``on_row`` is called
    with each row as it is done.  Then each row with ``compare_to`` gets ``gi_delta``
    (its final GI minus that case's) and ``suspect`` (completed, yet ``|gi_delta|`` above
    :data:`GI_TOLERANCE`: a wrong answer that nothing stopped).
    """
    from foldframe.core.registry import discover

    cases = DEFAULT_CASES if cases is None else cases
    names = [case.name for case in cases]
    if len(set(names)) != len(names):
        raise ValueError(f"stability map: case names must be unique, got {names}")
    registry = registry or discover()
    rows = []
    for case in cases:
        row = run_case(case, subdivisions, t_end, registry)
        rows.append(row)
        if on_row is not None:
            on_row(row)
    by_name = {row["case"]: row for row in rows}
    for case, row in zip(cases, rows):
        ref = by_name.get(case.compare_to) if case.compare_to else None
        if ref is not None and row["gi"] is not None and ref["gi"] is not None:
            row["gi_delta"] = row["gi"] - ref["gi"]
            row["suspect"] = row["outcome"] == COMPLETED and abs(row["gi_delta"]) > GI_TOLERANCE
    return rows


# --- the table -------------------------------------------------------------------------------
def _cell(value: Any, fmt: str = "") -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "NO"
    return format(value, fmt)


def _stretch(row: dict[str, Any]) -> str:
    if row["min_stretch"] is None:
        return "-"
    return f"{row['min_stretch']:.2f}-{row['max_stretch']:.2f}"


def format_stability_map(rows: list[dict[str, Any]]) -> str:
    """A fixed-width table of :func:`run_stability_map`'s rows, then each case's message in full."""
    w = max([len("case")] + [len(r["case"]) for r in rows]) + 1
    iw = max([len("integrator")] + [len(r["integrator"]) for r in rows]) + 1
    header = (f"{'case':<{w}}{'integrator':<{iw}}{'dt':>6}{'sub':>4}{'verts':>7}{'t_end':>6}  {'outcome':<17}"
              f"{'wall s':>7}{'steps':>6}{'GI':>8}{'dGI':>8}{'d/r':>11}{'finite':>7}{'pairs':>6}{'mask':>5}"
              f"{'contacts':>9}  flag")
    lines = [header, "-" * len(header)]
    for r in rows:
        flag = []
        if r["as_expected"] is False:
            flag.append(f"UNEXPECTED (expected {r['expect']})")
        if r["suspect"]:
            flag.append(f"SUSPECT: completed, GI off by {r['gi_delta']:+.4f}")
        if r["intersecting_pairs"] or r["mask_vertices"]:
            flag.append("VIOLATIONS")
        if r["finite"] is False:
            flag.append("NON-FINITE OUTPUT")
        lines.append(f"{r['case']:<{w}}{r['integrator']:<{iw}}{r['dt']:>6g}{r['subdivisions']:>4}"
                     f"{_cell(r['n_vertices']):>7}{r['t_end']:>6g}  {r['outcome']:<17}{r['wall_s']:>7.1f}"
                     f"{r['steps']:>6}{_cell(r['gi'], '.4f'):>8}{_cell(r['gi_delta'], '+.4f'):>8}{_stretch(r):>11}"
                     f"{_cell(r['finite']):>7}{_cell(r['intersecting_pairs']):>6}{_cell(r['mask_vertices']):>5}"
                     f"{_cell(r['backoffs']):>9}  {'; '.join(flag)}")
    total = sum(r["wall_s"] for r in rows)
    lines.append(f"{len(rows)} cases in {total:.1f} s; dGI: final GI minus the compare_to case's; pairs / mask: "
                 "the exact checker on the last snapshot; d/r: range of edge length over rest length in the snapshots "
                 "(the blow-up checks stop a run outside health.min_stretch..max_stretch, 0.33-3 by default); contacts: self-intersection back-off rounds")
    notes = [(r["case"], r["message"] or f"start check {r['start_check']}") for r in rows
             if r["message"] or r["start_check"] not in ("passed", "-", NO_START_CHECK)]
    if notes:
        lines.append("messages:")
        lines.extend(f"  {name}: {text}" for name, text in notes)
    return "\n".join(lines)
