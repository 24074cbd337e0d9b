"""A fit's target and loss: how far one run is from what it is fitted to.

Each loss term gives a vector of residuals in units of its ``scale``; the term's loss is
``weight * mean(residual^2)`` and the fit's loss their sum (a least-squares loss, so that
:func:`residuals` stacked with ``sqrt(weight / n)`` has the loss as its squared norm, which the
loss curvature of :mod:`foldframe.experiments.fit_uncertainty` uses):

* ``vertex-distance``: ``|x_i - x*_i|`` of every vertex at every compared time, mm (the run and
  the target share the mesh: the same vertex count and faces), as the signed residuals
  ``sqrt(3) (x_i - x*_i)``, ``(n_times * n_vertices * 3,)``, whose mean square is the mean squared
  distance and whose differences give the loss curvature even where the loss is near 0; with ``smooth = s`` mm, of the
  positions smoothed first by a Gaussian of width ``s`` over the target's first surface (the
  row-normalised smoothing of :func:`foldframe.experiments.claims.smoothing_matrix`), which keeps
  the shape growth makes and drops the fold pattern a seed changes;
* ``surface-distance``: the distance of every vertex of each surface to the nearest vertex of the
  other, both ways (a symmetric, mesh-independent distance), after aligning the run's surface to
  the target by ICP (``align = "rigid"`` or ``"similarity"``, which also scales; trimesh's point-to-point
  ICP, which is local: it removes a small misalignment, as between two surfaces of one brain, and
  may stop in a wrong one from a large rotation);
* ``measure``: ``(m - m*) / scale`` of a named measure (``gyrification_index``, ``area``,
  ``fold_wavelength``, ``smoothed_abs_gaussian_curvature``, ...) at every compared time.

The *persistence baseline* (:func:`baseline_loss`) is the loss of the unfolded start (the run's
first snapshot) standing in for every compared time: a fit is credited only for beating it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from foldframe.errors import SpecError

if TYPE_CHECKING:
    import xarray as xr

    from foldframe.experiments.fit_spec import FitPlan, LossTerm

#: measures a store target compares (every scalar a run records at its snapshots)
STORE_MEASURES = ("area", "gyrification_index", "mean_abs_gaussian_curvature", "smoothed_abs_gaussian_curvature",
                  "smoothed_abs_mean_curvature", "integral_abs_gaussian_curvature", "fold_wavelength",
                  "intracranial_volume")


@dataclass
class Target:
    """What runs are compared with, at each compared time.

    times : the compared model times (``"end"``: each run's last snapshot)
    positions : (n_times, n_vertices, 3) float64 mm, or None (a measures target)
    faces : (n_faces, 3) int64, or None
    measures : name -> (n_times,) values
    sigmas : name -> uncertainty of a measures target's value
    """

    times: list[float | str]
    positions: np.ndarray | None = None
    faces: np.ndarray | None = None
    measures: dict[str, np.ndarray] = field(default_factory=dict)
    sigmas: dict[str, float] = field(default_factory=dict)
    start: np.ndarray | None = None
    _smoothers: dict = field(default_factory=dict, repr=False)

    def smoother(self, sigma: float):
        """The Gaussian smoothing of width ``sigma`` mm over the target's first surface, (n, n) sparse."""
        if sigma not in self._smoothers:
            from foldframe.experiments.claims import smoothing_matrix

            self._smoothers[sigma] = smoothing_matrix(self.start, sigma)
        return self._smoothers[sigma]


def load_target(fit_plan: FitPlan) -> Target:
    """The fit's target, read from its store, surface file or measures."""
    spec = fit_plan.fit.target
    base = fit_plan.base_dir
    if spec.measures:
        return Target(spec.times, measures={k: np.array([v]) for k, (v, _) in spec.measures.items()},
                      sigmas={k: s for k, (_, s) in spec.measures.items()})
    if spec.surface is not None:
        from foldframe.geometry.snapshot_measures import measure_snapshot
        from foldframe.io.surface_files import load_surface

        surface = load_surface(_resolved(spec.surface, base))
        measured = measure_snapshot(surface.vertices, surface.faces)
        return Target(spec.times, surface.vertices[None].copy(), np.asarray(surface.faces),
                      {k: np.array([getattr(measured, k)]) for k in STORE_MEASURES if hasattr(measured, k)},
                      start=np.asarray(surface.vertices, dtype=float))
    from foldframe.experiments.results import open_run

    ds = open_run(_resolved(spec.store, base), dask=False)
    snaps = [snapshot(ds, t) for t in spec.times]
    return Target(spec.times, np.stack([np.asarray(s.position.values) for s in snaps]),
                  np.asarray(ds.faces.values), {k: np.array([float(s[k]) for s in snaps])
                                                for k in STORE_MEASURES if k in ds},
                  start=np.asarray(ds.position.isel(time=0).values))


def check_target(fit_plan: FitPlan) -> None:
    """The target exists and can be compared with the runs; the loss terms fit it (one SpecError line)."""
    from foldframe.errors import FoldframeError
    from foldframe.io.store_policy import store_status

    fit, origin, spec = fit_plan.fit, fit_plan.origin, fit_plan.plan.spec
    target = fit.target
    if target.store is not None:
        status = store_status(_resolved(target.store, fit_plan.base_dir))
        if status.kind != "complete":
            raise SpecError(origin.error(["fit", "target", "store"], f"{target.store!r} is not a complete result "
                                         f"store ({status.kind})"))
    for t in target.times:
        if t != "end" and not (0 <= t <= spec.time.t_end):
            raise SpecError(origin.error(["fit", "target", "at"], f"{t:g} is outside the runs' model time "
                                         f"0..{spec.time.t_end:g}"))
    try:
        loaded = load_target(fit_plan)
    except FoldframeError as exc:
        raise SpecError(origin.error(["fit", "target"], str(exc))) from None
    n_vertices = len(fit_plan.plan.scene().surface.vertices)
    for k, term in enumerate(fit.loss_terms()):
        where = ["fit", "loss", k]
        if term.kind != "measure" and loaded.positions is None:
            raise SpecError(origin.error(where, f"kind = {term.kind!r} needs a store or surface target"))
        if term.kind == "vertex-distance" and loaded.positions.shape[1] != n_vertices:
            raise SpecError(origin.error(where, f"vertex-distance needs the target on the runs' mesh "
                                         f"({n_vertices} vertices), it has {loaded.positions.shape[1]}; "
                                         "use kind = 'surface-distance'"))
        if term.kind == "measure" and term.measure not in loaded.measures:
            raise SpecError(origin.error([*where, "measure"], f"the target has no measure {term.measure!r}; "
                                         f"it has: {', '.join(loaded.measures)}"))


def _resolved(path: str, base: Path | None) -> Path:
    p = Path(path)
    return p if p.is_absolute() or base is None else Path(base) / p


def snapshot(ds: xr.Dataset, t: float | str) -> xr.Dataset:
    """The snapshot of ``ds`` at time ``t`` (``"end"``: the last); a missing time is a SpecError."""
    if t == "end":
        return ds.isel(time=-1)
    times = np.asarray(ds.time.values)
    i = int(np.argmin(np.abs(times - float(t))))
    if abs(times[i] - float(t)) > 1e-6 * max(1.0, abs(float(t))):
        raise SpecError(f"no snapshot at t = {t:g} (snapshots: {times[0]:g}..{times[-1]:g})")
    return ds.isel(time=i)


def residuals(ds: xr.Dataset, target: Target, terms: list[LossTerm], *, start: bool = False) -> dict[str, np.ndarray]:
    """Term label -> residuals of the run ``ds`` (dimensionless, in units of each term's scale).

    start : compare the run's first snapshot (the unfolded start) at every time: the persistence baseline
    """
    snaps = [ds.isel(time=0) if start else snapshot(ds, t) for t in target.times]
    out = {}
    for term in terms:
        if term.kind == "measure":
            values = np.array([float(s[term.measure]) for s in snaps])
            scale = term.scale or target.sigmas.get(term.measure, 1.0)
            out[term.label] = (values - target.measures[term.measure]) / scale
            continue
        positions = [np.asarray(s.position.values) for s in snaps]
        scale = term.scale or 1.0
        if term.kind == "vertex-distance":
            ours, theirs = np.stack(positions), target.positions
            if term.smooth > 0:
                smooth = target.smoother(term.smooth)
                ours = np.stack([smooth @ x for x in ours])
                theirs = np.stack([smooth @ x for x in theirs])
            # signed: the components of x_i - x*_i times sqrt(3), so that mean(residual^2) is the mean
            # squared distance and a central difference across the best point does not cancel
            out[term.label] = np.sqrt(3.0) * (ours - theirs).ravel() / scale
        else:
            faces = np.asarray(ds.faces.values)
            out[term.label] = np.concatenate([surface_distances(x, faces, y, target.faces, term.align)
                                              for x, y in zip(positions, target.positions)]) / scale
    return out


def surface_distances(x: np.ndarray, faces: np.ndarray, y: np.ndarray, target_faces: np.ndarray,
                      align: str = "none") -> np.ndarray:
    """Distances of every vertex of ``x`` to the nearest of ``y`` and back, mm, ``(len(x) + len(y),)``.

    x, y : (n, 3) and (m, 3) float64 vertices, mm; ``align``: first move ``x`` onto ``y`` by ICP
    (trimesh), ``"rigid"`` or ``"similarity"`` (also scaled)
    """
    from scipy.spatial import cKDTree

    if align != "none":
        import trimesh

        # point to point (the target's vertices): no spatial index beyond scipy's needed
        _, x, _ = trimesh.registration.icp(x, y, scale=align == "similarity", reflection=False, max_iterations=50)
    there, _ = cKDTree(y).query(x)
    back, _ = cKDTree(x).query(y)
    return np.concatenate([there, back])


def loss_terms(res: dict[str, np.ndarray], terms: list[LossTerm]) -> dict[str, float]:
    """Term label -> ``weight * mean(residual^2)``."""
    return {t.label: float(t.weight * np.mean(res[t.label] ** 2)) for t in terms}


def weighted_residuals(res: dict[str, np.ndarray], terms: list[LossTerm]) -> np.ndarray:
    """Every residual times ``sqrt(weight / n)`` of its term, stacked: its squared norm is the loss."""
    return np.concatenate([np.sqrt(t.weight / res[t.label].size) * res[t.label] for t in terms])


def baseline_loss(ds: xr.Dataset, target: Target, terms: list[LossTerm]) -> float:
    """The loss of the unfolded start (the first snapshot of ``ds``) at every compared time."""
    return float(sum(loss_terms(residuals(ds, target, terms, start=True), terms).values()))
