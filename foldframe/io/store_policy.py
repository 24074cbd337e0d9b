"""What a result store is, in one vocabulary, and what a run may do with it.

Every command asks :func:`store_status` before it writes, skips, resumes or opens a store:

* ``absent``: nothing to keep (no path, an empty folder, or a store whose first snapshot
  never committed);
* ``complete``: a finished run (of the spec asked about, when one is given);
* ``unfinished``: a run that stopped, or is still running, after some committed snapshot
  (``resumable`` when its commit record names a checkpoint);
* ``other_spec``: a result of another spec than the one asked about;
* ``damaged``: foldframe's store whose commit record cannot be read;
* ``not_foldframe``: a file, a folder or a zarr store that foldframe did not write.

:func:`run_decision` is the one rule a run follows (docs/results.md): a complete result of
its spec is kept, an unfinished one continues only with ``resume``, anything else of
foldframe's is replaced only with ``overwrite``, and what foldframe did not write never is.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from foldframe.errors import StoreError
from foldframe.io.store_commit import is_store, read_commit

StoreKind = Literal["absent", "complete", "unfinished", "other_spec", "damaged", "not_foldframe"]
RunAction = Literal["start", "resume", "keep"]


@dataclass(frozen=True)
class StoreStatus:
    """What :func:`store_status` found at ``path``.

    kind : one of :data:`StoreKind`
    attrs : the root attrs of the last commit (empty when there is none)
    detail : for ``damaged``, why the commit record cannot be read
    """

    path: Path
    kind: StoreKind
    attrs: dict[str, Any] = field(default_factory=dict)
    detail: str = ""

    @property
    def resumable(self) -> bool:
        """An unfinished run whose last commit names a checkpoint to continue from."""
        return self.kind == "unfinished" and bool(self.attrs.get("checkpoint"))

    def describe(self) -> str:
        """What is there, for messages: ``'small', complete, 1 snapshot``."""
        name = _spec_name(self.attrs)
        return f"{name!r}, {self.attrs.get('status')}, {counted(self.attrs.get('n_committed', 0), 'snapshot')}"


def store_status(path: str | Path, spec_json: str | None = None) -> StoreStatus:
    """What ``path`` holds; with ``spec_json`` (a spec as JSON text), whether it is that spec's run.

    Reads only the commit record (``.zmetadata``) and the root attrs: cheap, no lock taken.
    """
    path = Path(path)
    if not path.exists() or (path.is_dir() and not any(path.iterdir())):
        return StoreStatus(path, "absent")
    if not path.is_dir() or not is_store(path) or not _written_by_foldframe(path):
        return StoreStatus(path, "not_foldframe")
    try:
        attrs = read_commit(path)
    except StoreError as exc:
        if "no committed snapshot" in str(exc):
            return StoreStatus(path, "absent")  # nothing committed: nothing to keep
        return StoreStatus(path, "damaged", detail=str(exc))
    if spec_json is not None and json.loads(attrs.get("spec") or "null") != json.loads(spec_json):
        return StoreStatus(path, "other_spec", attrs)
    return StoreStatus(path, "complete" if attrs.get("status") == "complete" else "unfinished", attrs)


def run_decision(status: StoreStatus, *, resume: bool, overwrite: bool) -> RunAction:
    """What a run does with the store ``status`` describes (asked with the run's spec):
    "start" (from the beginning, replacing what is there), "resume" or "keep" (its result is complete).

    Raises :class:`StoreError` (one line: what is there, what to type) when the store must be kept.
    """
    path, kind = status.path, status.kind
    if kind == "not_foldframe":
        raise StoreError(f"{path}: exists and is not a foldframe result store; choose another --out")
    if kind == "absent" or overwrite:
        return "start"
    if kind == "damaged":
        raise StoreError(f"{status.detail}; start it again with --overwrite")
    if kind == "other_spec":
        raise StoreError(f"{path}: holds a result of a different spec ({status.describe()}); "
                         "keep it and choose another --out, or replace it with --overwrite")
    if kind == "complete":
        return "keep"
    if resume:
        return "resume"
    n = status.attrs.get("n_committed", 0)
    raise StoreError(f"{path}: holds an unfinished run of this spec ({counted(n, 'snapshot')} committed, "
                     f"status {status.attrs.get('status')!r}); "
                     "continue it with --resume, or start it again with --overwrite")


def final_gi(status: StoreStatus) -> float | None:
    """The gyrification index at the last committed snapshot of a complete or unfinished run of
    the spec asked about (None for any other store, or a NaN index)."""
    import zarr

    n = status.attrs.get("n_committed", 0)
    if status.kind not in ("complete", "unfinished") or not n:
        return None
    try:
        gi = zarr.open_group(str(status.path), mode="r", use_consolidated=True)["gyrification_index"]
        value = float(gi[n - 1])
    except (OSError, KeyError, ValueError, IndexError):  # the array, or its chunk, is not there
        return None
    return None if math.isnan(value) else value


def _written_by_foldframe(store: Path) -> bool:
    """Whether a zarr store's root attrs (committed or as on disk) say foldframe made it."""
    for name in (".zmetadata", ".zattrs"):
        try:
            data = json.loads((store / name).read_text())
        except (OSError, ValueError):
            continue
        attrs = data.get("metadata", {}).get(".zattrs", {}) if name == ".zmetadata" else data
        if isinstance(attrs, dict) and "foldframe_version" in attrs:
            return True
    return False


def _spec_name(attrs: dict[str, Any]) -> Any:
    try:
        return json.loads(attrs.get("spec") or "{}").get("name")
    except (ValueError, AttributeError):
        return None


def counted(n: int, what: str) -> str:
    """``n`` and ``what``, plural unless n is 1: ``'3 snapshots'``."""
    return f"{n} {what}" + ("" if n == 1 else "s")
