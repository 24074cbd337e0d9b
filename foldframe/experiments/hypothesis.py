"""After a hypothesis' sweep: its claims' verdicts with the numbers, a table like the paper's Table 1, figures."""
from __future__ import annotations

import json
from pathlib import Path

from foldframe.experiments.claims import ClaimResult, RunRecord, evaluate_claim, pivot_table
from foldframe.experiments.plan import Plan
from foldframe.experiments.spec import Spec


def load_records(sweep_dir: str | Path) -> list[RunRecord]:
    """The complete runs of a sweep folder (from its ``sweep.json``), opened lazily, without dask (a report
    reads a few values of each run: dask's task graphs cost more than the reads)."""
    from foldframe.experiments.results import open_run

    sweep_dir = Path(sweep_dir)
    index = json.loads((sweep_dir / "sweep.json").read_text())
    return [RunRecord(r["name"], dict(r["coords"]), open_run(sweep_dir / r["store"], dask=False))
            for r in index["runs"] if r["status"] == "complete"]


def summary_table(records: list[RunRecord]) -> str:
    """Final GI as rows x columns when the runs span two coordinates (skull mode first), else a list."""
    from foldframe.report.compare import final_measures, format_table, with_coordinates

    names = list(dict.fromkeys(k for r in records for k in r.coords if k != "seed"))
    varying = [k for k in names if len({str(r.coords.get(k)) for r in records}) > 1]
    if "variant" in varying:  # a variant's own parameters follow its name: not axes of their own
        varying = [k for k in varying if k == "variant" or not _follows(records, k, "variant")]
    if len(varying) == 2:
        rows, columns = (varying if varying[1] == "variant" or "skull_mode" not in varying
                         else [varying[1], varying[0]])
        return pivot_table(records, rows, columns)
    df = final_measures({r.name: r.dataset for r in records})
    return format_table(with_coordinates(df, {r.name: r.coords for r in records}))


def report(plan: Plan, sweep_dir: str | Path, figures: bool = True) -> tuple[str, list[ClaimResult]]:
    """Evaluate every claim of ``plan``'s spec on its finished sweep; write the comparison figures.

    Returns the printable report and the claim results.
    """
    return _report(plan.spec, plan.base_dir, sweep_dir, figures)


def _report(spec: Spec, base_dir: Path | None, sweep_dir: str | Path,
            figures: bool) -> tuple[str, list[ClaimResult]]:
    from foldframe.experiments.experiment import scene_for

    records = load_records(sweep_dir)
    lines: list[str] = []
    results: list[ClaimResult] = []
    if spec.claims:
        regions = scene_for(spec, base_dir).regions if any(c.region for c in spec.claims) else {}
        results = [evaluate_claim(claim, records, regions) for claim in spec.claims]
        n_ok = sum(r.supported for r in results)
        lines.append(f"claims of {spec.name}: {n_ok} of {len(results)} supported")
        lines.extend(r.format() for r in results)
    if records:
        lines.append("")
        lines.append("final 3D gyrification index" if "variant" in records[0].coords or
                     len(records[0].coords) == 2 else "final measures")
        lines.append(summary_table(records))
    if figures and records:
        from foldframe.report.compare import write_comparison

        paths = write_comparison({r.name: r.dataset for r in records}, Path(sweep_dir) / "compare",
                                 coords={r.name: r.coords for r in records})
        lines.append("")
        lines.append("figures: " + ", ".join(str(p) for p in paths if p.suffix == ".png"))
    return "\n".join(lines), results


def verdicts(results: list[ClaimResult]) -> list[dict]:
    """Claim results as the results page takes them: ``{"description", "supported", "lines"}``."""
    return [{"description": r.format().splitlines()[0].split("] ", 1)[1], "supported": r.supported,
             "lines": list(r.lines)} for r in results]


def sweep_verdicts(sweep_dir: str | Path) -> list[dict]:
    """The verdicts of the claims of the spec recorded in a sweep's ``sweep.json`` (see :func:`verdicts`)."""
    from pydantic import ValidationError

    from foldframe.errors import SpecError

    index = Path(sweep_dir) / "sweep.json"
    try:
        spec = Spec.model_validate(json.loads(index.read_text())["spec"])
    except (ValueError, KeyError, ValidationError) as exc:
        raise SpecError(f"{index}: its 'spec' is not a valid spec ({type(exc).__name__})") from None
    return verdicts(_report(spec, None, sweep_dir, figures=False)[1]) if spec.claims else []


def _follows(records: list[RunRecord], key: str, by: str) -> bool:
    """True when every value of coordinate ``by`` goes with one value of ``key``."""
    seen: dict[str, set[str]] = {}
    for r in records:
        seen.setdefault(str(r.coords.get(by)), set()).add(str(r.coords.get(key)))
    return all(len(values) == 1 for values in seen.values())
