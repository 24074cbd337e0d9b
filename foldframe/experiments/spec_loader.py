"""Loading a spec: read it, check everything it says against a registry, before any run.

:func:`load_spec` (a TOML file) and :func:`spec_from_dict` (a dict, for the Python API)
check, in this order, with one :class:`SpecError` line ``file:line: key: what is wrong``
for the first mistake:

1. the spec's own keys and types (:func:`foldframe.experiments.spec.parse_spec`);
2. plugins, integrator, scene and region names (:class:`foldframe.experiments.spec_checks.SpecChecker`),
   against the registry given (default: the installed plugins);
3. the claims' measures and comparisons;
4. the sweep: every path, then every run, checked as in 2
   (:func:`foldframe.experiments.sweep_grid.expand_sweep`);
5. the claims against the runs: every coordinate and value a selection names is one
   some run has, and the selections pair at least two runs
   (:func:`foldframe.experiments.claims.check_claim_runs`).

``foldframe run SPEC --check`` runs :func:`load_runs` and stops there.
"""
from __future__ import annotations

from pathlib import Path

from foldframe.experiments.claims import RunRecord, check_claim_runs, validate_claims
from foldframe.experiments.spec import Origin, Spec, extended_files, parse_spec, read_spec_dict
from foldframe.experiments.spec_checks import SpecChecker, reported_measures
from foldframe.experiments.sweep_grid import RunPlan, expand_sweep


def load_spec(path: str | Path, registry=None) -> Spec:
    """Read, merge (``extends``) and check a spec file; relative scene files are relative to its folder."""
    return load_runs(path, registry)[0]


def load_runs(path: str | Path, registry=None) -> tuple[Spec, list[RunPlan]]:
    """:func:`load_spec`, and the runs of its sweep (one run for a spec without one)."""
    path = Path(path)
    origin = Origin(path, bases=tuple(_shown(p) for p in extended_files(path)))
    return _checked(read_spec_dict(path), origin, registry, path.parent)


def _shown(path: Path) -> str:
    """``path`` relative to the working directory when it is inside it (as errors show it)."""
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def spec_from_dict(data: dict, source: str | Origin = "<dict>", registry=None,
                   base_dir: str | Path | None = None) -> Spec:
    """Check a spec given as a dict (``extends`` not resolved); ``source`` names it in errors,
    ``base_dir`` is the folder relative scene files are relative to (default: the working directory)."""
    origin = source if isinstance(source, Origin) else Origin(source)
    return _checked(data, origin, registry, base_dir)[0]


def _checked(data: dict, origin: Origin, registry, base_dir: str | Path | None) -> tuple[Spec, list[RunPlan]]:
    from foldframe.core.registry import discover

    registry = registry or discover()
    spec = parse_spec(data, origin)
    if origin.file is not None:
        spec._source = str(origin.file)
    spec._bases = tuple(str(b) for b in origin.bases)
    spec._base_dir = None if base_dir is None else str(base_dir)
    checker = SpecChecker(registry, base_dir)
    checker.check(spec, origin)
    validate_claims(spec.claims, reported_measures(spec, registry), origin)
    plans = expand_sweep(spec, registry, checker)
    if spec.claims:
        records = [RunRecord(plan.name, plan.coords, None) for plan in plans]
        check_claim_runs(spec.claims, records, origin, t_end=min(plan.spec.time.t_end for plan in plans))
    return spec, plans
