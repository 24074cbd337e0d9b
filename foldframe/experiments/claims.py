"""A hypothesis' claims, checked against the runs of its sweep.

A claim compares a measure between two selections of runs::

    [[claims]]
    description = "the skull folds the cortex"
    measure = "gyrification_index"
    left = { skull_mode = "static" }
    op = ">"
    right = { skull_mode = "none" }

``left`` and ``right`` select runs by coordinates (or one run by name).  Runs
are paired on every other coordinate (so one claim covers "for every column of
Table 1, static > none", and each seed separately); the claim is supported when
it holds for every pair.  Scalar measures are compared at time ``at``.

The map measure ``mean_curvature`` with ``op = "!="`` asks whether two runs'
curvature maps differ by more than run-to-run noise: the RMS difference of the
maps (restricted to ``where = "inside"`` or ``"outside"`` the scene region
``region``) must exceed the largest RMS difference between runs that differ
only in their seed, in the baseline run's group (same skull mode and so on).
Maps are first smoothed with a Gaussian of ``smooth`` mm (default 5 mm, on the
surface at t = 0): a different seed moves individual folds (a few mm wide)
anywhere they form, so unsmoothed maps of chaotic fold patterns decorrelate
everywhere; the claim is about the pattern at the scale of the region.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from foldframe.errors import SpecError
from foldframe.experiments.spec import Claim, Origin
from foldframe.geometry.fold_size import VARIABLE_ATTRS as _FOLD_SIZE

SCALAR_MEASURES = {"area", "gyrification_index", "mean_abs_gaussian_curvature"} | set(_FOLD_SIZE)
MAP_MEASURES = {"mean_curvature"}
OPS = {">": np.greater, "<": np.less, ">=": np.greater_equal, "<=": np.less_equal}


@dataclass
class RunRecord:
    """One finished run: its name, swept coordinates and lazily opened Dataset."""

    name: str
    coords: dict[str, Any]
    dataset: Any  # xarray.Dataset


@dataclass
class ClaimResult:
    claim: Claim
    supported: bool
    lines: list[str] = field(default_factory=list)

    def format(self) -> str:
        verdict = "SUPPORTED" if self.supported else "NOT SUPPORTED"
        title = self.claim.description or _describe(self.claim)
        return "\n".join([f"[{verdict}] {title}", *[f"    {line}" for line in self.lines]])


def known_measures(reported: Sequence[str] = ()) -> set[str]:
    """Measure names a claim may use: the core measures and what the spec's plugins report."""
    return SCALAR_MEASURES | MAP_MEASURES | set(reported)


def validate_claims(claims: Sequence[Claim], reported: Sequence[str], origin: "Origin | str") -> None:
    """One-line SpecError for a claim naming an unknown measure, an impossible comparison, or
    a region and ``where`` that do not go together (``origin``: the spec's file)."""
    origin = origin if isinstance(origin, Origin) else Origin(origin)
    names = known_measures(reported)
    for k, claim in enumerate(claims):
        if claim.measure not in names:
            raise SpecError(origin.error(["claims", k, "measure"], f"no such measure {claim.measure!r}; "
                                         f"known: {', '.join(sorted(names))}"))
        if claim.measure in MAP_MEASURES and claim.op != "!=":
            raise SpecError(origin.error(["claims", k, "op"], f"the map measure {claim.measure!r} supports only "
                                         "op = '!=' (maps differ by more than seed noise)"))
        if claim.measure not in MAP_MEASURES and claim.op == "!=":
            raise SpecError(origin.error(["claims", k, "op"], "op = '!=' is for the map measure 'mean_curvature'"))
        if claim.measure not in MAP_MEASURES and (claim.region is not None or claim.where != "all"):
            raise SpecError(origin.error(["claims", k, "region" if claim.region is not None else "where"],
                                         f"region and where are for the map measure 'mean_curvature', "
                                         f"not {claim.measure!r}"))
        if claim.where != "all" and claim.region is None:
            raise SpecError(origin.error(["claims", k, "where"], f"where = {claim.where!r} needs a region"))


def check_claim_runs(claims: Sequence[Claim], runs: Sequence[RunRecord], origin: "Origin | str",
                     t_end: float | None = None) -> None:
    """One-line SpecError for a claim that cannot compare any runs of the sweep: a selection
    naming a coordinate no run has, a value no run has for it, a run name no run has, or
    selections no run pair matches; and a time ``at`` after ``t_end`` (the earliest end of a
    run).  ``runs``' datasets are not read (None is fine)."""
    origin = origin if isinstance(origin, Origin) else Origin(origin)
    values: dict[str, list[Any]] = {}
    for run in runs:
        for key, value in run.coords.items():
            if not any(_same(value, v) for v in values.setdefault(key, [])):
                values[key].append(value)
    for k, claim in enumerate(claims):
        for side in ("left", "right"):
            _check_selection(getattr(claim, side), runs, values, origin, ["claims", k, side])
        pairs = _pairs(runs, claim)
        if not pairs:
            raise SpecError(origin.error(["claims", k], f"no run of {_selection(claim.left)} pairs with one of "
                                         f"{_selection(claim.right)} on the coordinates they vary in"))
        if claim.measure in MAP_MEASURES:
            lonely = next((b for _, b in pairs if sum(_noise_key(r) == _noise_key(b) for r in runs) < 2), None)
            if lonely is not None:
                raise SpecError(origin.error(["claims", k, "right"], f"no run differs from '{lonely.name}' only in "
                                             "its seed, so the seed noise is unknown; add sweep.seeds or a seed "
                                             "variant"))
        if t_end is not None and claim.at != "end" and not 0 <= claim.at <= t_end:
            raise SpecError(origin.error(["claims", k, "at"], f"{claim.at:g} is outside the runs' model time "
                                         f"0..{t_end:g}"))


def _check_selection(sel: str | dict[str, Any], runs: Sequence[RunRecord], values: dict[str, list[Any]],
                     origin: Origin, loc: list) -> None:
    if isinstance(sel, str):
        if not any(run.name == sel for run in runs):
            raise SpecError(origin.error(loc, f"no run is named {sel!r}; runs: {_listed([r.name for r in runs])}"))
        return
    for key, value in sel.items():
        if key not in values:
            known = ", ".join(values) if values else "none (the spec has no sweep)"
            raise SpecError(origin.error([*loc, key], f"no run of the sweep has the coordinate {key!r}; "
                                         f"coordinates: {known}"))
        if not any(_same(value, v) for v in values[key]):
            raise SpecError(origin.error([*loc, key], f"no run has {key} = {value!r}; its values: "
                                         f"{_listed([repr(v) for v in values[key]])}"))
    if not any(_matches(run, sel) for run in runs):
        raise SpecError(origin.error(loc, f"no run has {_selection(sel)} together"))


def _same(a: Any, b: Any) -> bool:
    """Equal as :func:`_matches` compares a selection's value with a run's coordinate (0 == 0.0,
    "0.05" != 0.05)."""
    return bool(a == b)


def _listed(items: Sequence[str], most: int = 12) -> str:
    head = ", ".join(items[:most])
    return head + (f", ... ({len(items)} in all)" if len(items) > most else "")


def _describe(claim: Claim) -> str:
    return f"{claim.measure} of {_selection(claim.left)} {claim.op} {_selection(claim.right)}"


def _selection(sel: str | dict[str, Any]) -> str:
    return sel if isinstance(sel, str) else ", ".join(f"{k}={v}" for k, v in sel.items())


def _matches(run: RunRecord, sel: str | dict[str, Any]) -> bool:
    if isinstance(sel, str):
        return run.name == sel
    return all(k in run.coords and run.coords[k] == v for k, v in sel.items())


def _pairs(runs: Sequence[RunRecord], claim: Claim) -> list[tuple[RunRecord, RunRecord]]:
    """Left and right runs paired on the coordinates that vary within either selection.

    Coordinates that are constant within a side (the variant's own parameters, e.g.
    ``growth_m = 0.004`` for variant b) are what the claim compares, not what pairs.
    """
    lefts = [r for r in runs if _matches(r, claim.left)]
    rights = [r for r in runs if _matches(r, claim.right)]
    if isinstance(claim.left, str) or isinstance(claim.right, str):
        return [(a, b) for a in lefts for b in rights]
    keys = _varying(lefts) | _varying(rights)

    def key(run: RunRecord) -> tuple:
        return tuple((k, str(run.coords.get(k))) for k in sorted(keys))

    by_key = {key(b): b for b in rights}
    return [(a, by_key[key(a)]) for a in lefts if key(a) in by_key]


def _varying(runs: Sequence[RunRecord]) -> set[str]:
    names = {k for r in runs for k in r.coords}
    return {k for k in names if len({str(r.coords.get(k)) for r in runs}) > 1}


def _at(ds, at: float | str):
    return ds.isel(time=-1) if at == "end" else ds.sel(time=float(at), method="nearest")


def evaluate_claim(claim: Claim, runs: Sequence[RunRecord], regions: dict[str, np.ndarray]) -> ClaimResult:
    """Check one claim on the finished runs; see the module docstring."""
    pairs = _pairs(runs, claim)
    if not pairs:
        return ClaimResult(claim, False, [f"no runs match {_selection(claim.left)} and {_selection(claim.right)}"])
    if claim.measure in MAP_MEASURES:
        return _evaluate_map_claim(claim, pairs, runs, regions)
    compare = OPS[claim.op]
    lines, ok = [], True
    for a, b in pairs:
        va = float(_at(a.dataset, claim.at)[claim.measure])
        vb = float(_at(b.dataset, claim.at)[claim.measure])
        holds = bool(compare(va, vb))
        ok &= holds
        lines.append(f"{'ok ' if holds else 'NO '} {a.name}: {va:.4f} {claim.op} {b.name}: {vb:.4f}")
    return ClaimResult(claim, ok, lines)


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values ** 2))) if values.size else float("nan")


_SMOOTHERS: dict[tuple[bytes, float], object] = {}  # the last few smoothing matrices, by positions and sigma
_SMOOTHERS_KEPT = 2


def smoothing_matrix(positions: np.ndarray, sigma: float):
    """Row-normalised Gaussian smoothing over vertices within 3 sigma, (n, n) scipy CSR; sigma in mm.

    The last two matrices are kept (by a digest of ``positions`` and ``sigma``): the map claims of one
    hypothesis smooth every run on the same first snapshot, and building the matrix costs more than
    all the maps it smooths (1-1.5 s on fetal22 at 5 mm).  Treat the returned matrix as read-only."""
    import hashlib

    positions = np.ascontiguousarray(positions, dtype=np.float64)
    key = (hashlib.blake2b(positions.tobytes(), digest_size=16).digest() + repr(positions.shape).encode(),
           float(sigma))
    if key not in _SMOOTHERS:
        while len(_SMOOTHERS) >= _SMOOTHERS_KEPT:
            _SMOOTHERS.pop(next(iter(_SMOOTHERS)))
        _SMOOTHERS[key] = _smoothing_matrix(positions, sigma)
    return _SMOOTHERS[key]


def _smoothing_matrix(positions: np.ndarray, sigma: float):
    from scipy.sparse import diags
    from scipy.spatial import cKDTree

    tree = cKDTree(positions)
    dist = tree.sparse_distance_matrix(tree, 3.0 * sigma, output_type="coo_matrix")
    dist.data = np.exp(-0.5 * (dist.data / sigma) ** 2)
    weights = dist.tocsr()
    weights.setdiag(1.0)
    return diags(1.0 / np.asarray(weights.sum(axis=1)).ravel()) @ weights


class _Maps:
    """Smoothed curvature maps at one time, computed once per run."""

    def __init__(self, runs: Sequence[RunRecord], at, sigma: float) -> None:
        self.at, self.sigma, self._cache = at, sigma, {}
        first = runs[0].dataset
        self.smoother = smoothing_matrix(np.asarray(first.position.isel(time=0).values), sigma) if sigma > 0 else None

    def __call__(self, run: RunRecord) -> np.ndarray:
        if run.name not in self._cache:
            h = np.asarray(_at(run.dataset, self.at)["mean_curvature"].values)
            self._cache[run.name] = h if self.smoother is None else self.smoother @ h
        return self._cache[run.name]

    def difference(self, a: RunRecord, b: RunRecord, where: np.ndarray | None) -> float:
        diff = self(a) - self(b)
        return _rms(diff if where is None else diff[where])


def _noise_key(run: RunRecord) -> tuple:
    return tuple(sorted((k, str(v)) for k, v in run.coords.items() if k not in ("seed", "variant")))


def _seed_noise(baseline: RunRecord, runs: Sequence[RunRecord], maps: _Maps,
                where: np.ndarray | None) -> tuple[float, int]:
    """Largest map difference between runs of the baseline's group that differ only in seed."""
    group = [r for r in runs if _noise_key(r) == _noise_key(baseline)]
    diffs = [maps.difference(group[i], group[j], where) for i in range(len(group))
             for j in range(i + 1, len(group))]
    return (max(diffs), len(diffs)) if diffs else (float("nan"), 0)


def _evaluate_map_claim(claim: Claim, pairs, runs, regions) -> ClaimResult:
    where = None
    region = claim.region
    if region is not None:
        mask = regions[region]
        where = mask if claim.where == "inside" else ~mask if claim.where == "outside" else None
    maps = _Maps(runs, claim.at, claim.smooth)
    place = "" if where is None else f" ({claim.where} {region})"
    lines, ok = [f"maps smoothed over {claim.smooth:g} mm; noise = largest RMS difference between seeds"], True
    for a, b in pairs:
        noise, n_noise = _seed_noise(b, runs, maps, where)
        if n_noise == 0:
            ok = False
            lines.append(f"NO  {b.name}: no runs differing from it only in seed; add sweep.seeds or a seed variant")
            continue
        d = maps.difference(a, b, where)
        holds = d > noise
        ok &= holds
        lines.append(f"{'ok ' if holds else 'NO '} {a.name} vs {b.name}{place}: {d:.4f} 1/mm, "
                     f"seed noise {noise:.4f} 1/mm")
    return ClaimResult(claim, ok, lines)


def pivot_table(runs: Sequence[RunRecord], rows: str, columns: str, measure: str = "gyrification_index") -> str:
    """A text table of a final measure, ``rows`` x ``columns`` coordinates (as the paper's Table 1)."""
    row_values = list(dict.fromkeys(r.coords.get(rows) for r in runs))
    col_values = list(dict.fromkeys(r.coords.get(columns) for r in runs))
    cell: dict[tuple, list[float]] = {}
    for r in runs:
        cell.setdefault((r.coords.get(rows), r.coords.get(columns)), []).append(
            float(r.dataset[measure].isel(time=-1)))
    width = max(8, *(len(str(c)) + 1 for c in col_values))
    head = f"{rows:<10}" + "".join(f"{str(c):>{width}}" for c in col_values)
    lines = [head, "-" * len(head)]
    for rv in row_values:
        values = [np.mean(cell[(rv, cv)]) if (rv, cv) in cell else np.nan for cv in col_values]
        lines.append(f"{str(rv):<10}" + "".join(f"{v:>{width}.3f}" for v in values))
    return "\n".join(lines)


def fit_claim(name: str, summary: dict[str, Any], other_name: str, other: dict[str, Any]) -> ClaimResult:
    """Whether hypothesis ``name``'s fit explains a target better than ``other_name``'s fit to it.

    ``summary``, ``other``: the two fits' summaries (``fit.json``'s, :mod:`foldframe.experiments.fit_result`).
    Supported when its best loss is below the other's by more than the seed noise of the loss (the
    larger of the two fits'), and both fits beat their persistence baseline by more than it.
    """
    noise = max(summary["loss_noise"], other["loss_noise"])
    claim = Claim(measure="loss", left=name, op="<", right=other_name,
                  description=f"{name} fits the target better than {other_name} (best loss, margin: seed noise)")
    wins = summary["best_loss"] + noise < other["best_loss"]
    lines = [f"{'ok ' if wins else 'NO '} {name}: {summary['best_loss']:.5g} < {other_name}: "
             f"{other['best_loss']:.5g} by more than the seed noise {noise:.2g}"]
    credited = True
    for label, s in ((name, summary), (other_name, other)):
        beats = s["best_loss"] + noise < s["baseline_loss"]
        credited &= beats
        lines.append(f"{'ok ' if beats else 'NO '} {label} beats its persistence baseline: {s['best_loss']:.5g} < "
                     f"{s['baseline_loss']:.5g}")
    return ClaimResult(claim, bool(wins and credited), lines)
