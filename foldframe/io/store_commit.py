"""The commit record of a result store: what a reader can trust after any interruption.

A store is zarr format 2.  Every snapshot is written in this order:

1. its chunk of every ``time`` variable (zarr's local store writes each file to a
   temporary name and renames it into place, so a chunk is whole or absent);
2. the full state, into the checkpoint group that the last commit does not name;
3. the commit: the root attrs ``n_committed`` (snapshots committed) and ``checkpoint``
   (the group holding the state at the last of them), then the consolidated metadata
   ``.zmetadata``, one file renamed into place (built by zarr from the whole store, or
   updated from the documents the snapshot wrote: :func:`commit`).

``.zmetadata`` is the commit record.  Readers open the store through it only, so they
see the shapes, attrs and checkpoint of the last commit, whatever a kill, a full disk or
an error left after it; :func:`rollback` cuts that uncommitted tail off before a run
continues.  Every chunk of a ``time`` variable holds one snapshot, so committed chunks are
never rewritten.
"""
from __future__ import annotations

import itertools
import json
import math
import os
from pathlib import Path
from typing import Any

from foldframe.errors import StoreError

COMMIT_FILE = ".zmetadata"


def is_store(path: str | Path) -> bool:
    """Whether ``path`` is a zarr group folder (committed or not)."""
    path = Path(path)
    return (path / ".zgroup").exists() or (path / COMMIT_FILE).exists() or (path / "zarr.json").exists()


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The committed metadata: ``{".zattrs": root attrs, "<array>/.zarray": ..., ...}``.

    Raises :class:`StoreError` (one line) when there is no store, no commit yet, or the
    record cannot be read.
    """
    path = Path(path)
    if not path.exists():
        raise StoreError(f"{path}: no such result store")
    if not is_store(path):
        raise StoreError(f"{path}: not a foldframe result store (no .zgroup or {COMMIT_FILE} in it)")
    record = path / COMMIT_FILE
    if not record.exists():
        raise StoreError(f"{path}: no committed snapshot (the run stopped before its first snapshot was complete)")
    try:
        meta = json.loads(record.read_text())["metadata"]
        if not isinstance(meta.get(".zattrs", {}), dict):
            raise ValueError("root attrs are not a table")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise StoreError(f"{path}/{COMMIT_FILE}: commit record unreadable ({type(exc).__name__}: {exc})") from None
    return meta


def read_commit(path: str | Path) -> dict[str, Any]:
    """The root attrs of the last commit, with ``n_committed`` (int) always present."""
    attrs = dict(read_metadata(path).get(".zattrs", {}))
    n = attrs.get("n_committed", attrs.get("n_snapshots"))  # n_snapshots: stores written before commits
    if not isinstance(n, int) or n < 0:
        raise StoreError(f"{path}: commit record has no snapshot count (root attr n_committed = {n!r})")
    attrs["n_committed"] = n
    return attrs


def commit(path: str | Path, attrs: dict[str, Any], record: dict[str, Any] | None = None,
           changed: list[str] = ()) -> dict[str, Any]:
    """Make everything written so far visible: root attrs, then ``.zmetadata`` (the record).

    With ``record`` (the last commit's, as this function returned it) only the metadata documents
    named in ``changed`` (``"area/.zarray"``, ``"checkpoint_a/.zattrs"``, ...; the root attrs always)
    are read again and the record is written, renamed into place, without zarr's
    ``consolidate_metadata``, which re-reads every document of the store (about 100 in a run
    store; what that costs: docs/results.md).  A document written since the last commit
    must be named in ``changed``, or the record misses it; without ``record``, zarr consolidates
    the whole store.  Returns the record written."""
    import zarr

    path = Path(path)
    group = zarr.open_group(str(path), mode="r+", use_consolidated=False)
    group.attrs.put(attrs)
    if record is None:
        zarr.consolidate_metadata(str(path))
        return json.loads((path / COMMIT_FILE).read_text())
    record = {**record, "metadata": dict(record["metadata"])}
    for key in (".zattrs", *changed):
        record["metadata"][key] = json.loads((path / key).read_text())
    tmp = path / f"{COMMIT_FILE}.partial"  # one writer per store; rollback removes a kill's leftover
    tmp.write_text(json.dumps(record, indent=4, sort_keys=True))
    os.replace(tmp, path / COMMIT_FILE)
    return record


def _live_time_arrays(path: Path) -> dict[str, dict[str, Any]]:
    """``.zarray`` of every top-level array with a leading ``time`` dim, as on disk now."""
    out = {}
    for entry in os.scandir(path):
        zarray, zattrs = Path(entry.path, ".zarray"), Path(entry.path, ".zattrs")
        if not entry.is_dir() or not zarray.exists():
            continue
        try:
            dims = json.loads(zattrs.read_text()).get("_ARRAY_DIMENSIONS", []) if zattrs.exists() else []
            if dims and dims[0] == "time":
                out[entry.name] = json.loads(zarray.read_text())
        except (OSError, ValueError):
            out[entry.name] = {"shape": [math.inf]}  # unreadable: certainly not what was committed
    return out


def uncommitted_snapshots(path: str | Path, n_committed: int) -> int:
    """How many snapshots past the last commit some ``time`` array holds on disk (0 when none)."""
    arrays = _live_time_arrays(Path(path))
    longest = max((a["shape"][0] for a in arrays.values()), default=n_committed)
    return 0 if longest == math.inf else max(0, int(longest) - n_committed)


def rollback(path: str | Path, n_committed: int) -> None:
    """Cut every ``time`` array back to ``n_committed`` snapshots and drop unfinished writes.

    Only the writer holding the store's lock may call this.
    """
    import zarr

    path = Path(path)
    for partial in path.rglob("*.partial"):  # a temporary file a kill left behind
        partial.unlink(missing_ok=True)
    live = _live_time_arrays(path)
    if not any(a["shape"][0] != n_committed for a in live.values()):
        return
    root = zarr.open_group(str(path), mode="r+", use_consolidated=False)
    for name in live:
        array = root[name]
        if array.shape[0] < n_committed:
            raise StoreError(f"{path}: variable '{name}' has {array.shape[0]} snapshots, "
                             f"fewer than the {n_committed} committed; the store is damaged")
        if array.shape[0] > n_committed:
            array.resize((n_committed, *array.shape[1:]))


def verify(path: str | Path, meta: dict[str, Any], n_committed: int, groups: tuple[str, ...] = ()) -> None:
    """Check that every committed chunk is on disk; raise :class:`StoreError` naming the first missing one.

    ``meta`` is :func:`read_metadata`'s; the top-level ``time`` variables are checked up to
    ``n_committed`` snapshots, and every array of each group in ``groups`` (a checkpoint) whole.
    """
    path = Path(path)
    for key, zarray in meta.items():
        if not key.endswith("/.zarray"):
            continue
        name = key[: -len("/.zarray")]
        group = name.rpartition("/")[0]
        dims = meta.get(f"{name}/.zattrs", {}).get("_ARRAY_DIMENSIONS", [])
        if group == "" and dims and dims[0] == "time":
            if zarray["shape"][0] < n_committed:
                raise StoreError(f"{path}: variable '{name}' has {zarray['shape'][0]} snapshots in the commit "
                                 f"record, fewer than the {n_committed} committed; the store is damaged")
            missing = _first_missing_chunk(path / name, zarray, n_committed)
        elif group and group in groups:
            missing = _first_missing_chunk(path / name, zarray, None)
        else:
            continue
        if missing is not None:
            what = f"checkpoint '{group}'" if group else "snapshot data"
            raise StoreError(f"{path}: {what} is incomplete: chunk {name}/{missing} is missing; the store is damaged")


def _first_missing_chunk(folder: Path, zarray: dict[str, Any], n_time: int | None) -> str | None:
    """The first chunk key of an array (its first ``n_time`` rows when given) that has no file."""
    shape, chunks = list(zarray["shape"]), list(zarray["chunks"])
    sep = zarray.get("dimension_separator") or "."
    if n_time is not None:
        shape[0] = n_time
    if not shape:
        keys = ["0"]
    else:
        if math.prod(shape) == 0:
            return None
        keys = (sep.join(map(str, idx)) for idx in
                itertools.product(*(range(math.ceil(s / c)) for s, c in zip(shape, chunks))))
    present = set(os.listdir(folder)) if folder.exists() and sep == "." else None
    for key in keys:
        if (key not in present) if present is not None else not (folder / key).exists():
            return key
    return None
