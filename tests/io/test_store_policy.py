"""One vocabulary for what a store is, and the one rule a run follows with it."""
import json

import pytest
import zarr

from foldframe.errors import StoreError
from foldframe.experiments.experiment import run_experiment
from foldframe.experiments.spec_loader import spec_from_file
from foldframe.io.store_policy import final_gi, run_decision, store_status


@pytest.fixture
def complete(write_spec, tmp_path):
    """A complete 2-snapshot run and its spec's JSON."""
    spec = spec_from_file(write_spec(t_end=1.0))
    return run_experiment(spec, tmp_path / "run.zarr", progress=False).path, spec.model_dump_json()


def set_status(path, status: str) -> None:
    zarr.open_group(str(path), mode="r+", use_consolidated=False).attrs["status"] = status
    zarr.consolidate_metadata(str(path))


def decide(status, resume=False, overwrite=False) -> str:
    return run_decision(status, resume=resume, overwrite=overwrite)


def test_nothing_there_is_absent_and_a_run_starts(tmp_path):
    (tmp_path / "empty").mkdir()
    for path in (tmp_path / "missing.zarr", tmp_path / "empty"):
        status = store_status(path, "{}")
        assert status.kind == "absent" and decide(status) == "start"


def test_what_foldframe_did_not_write_is_never_replaced(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "data.csv").write_text("1,2")
    foreign = zarr.open_group(str(tmp_path / "foreign.zarr"), mode="w", zarr_format=2)
    foreign.attrs["owner"] = "someone else"
    for name in ("notes.txt", "folder", "foreign.zarr"):
        status = store_status(tmp_path / name)
        assert status.kind == "not_foldframe"
        with pytest.raises(StoreError, match="exists and is not a foldframe result store; choose another --out"):
            decide(status, overwrite=True)


def test_a_complete_run_of_this_spec_is_kept_and_of_another_refused_unless_overwritten(complete):
    path, spec_json = complete
    status = store_status(path, spec_json)
    assert status.kind == "complete" and decide(status) == decide(status, resume=True) == "keep"
    assert decide(status, overwrite=True) == "start"
    assert final_gi(status) == pytest.approx(float(zarr.open_group(str(path))["gyrification_index"][-1]))

    other = json.dumps({**json.loads(spec_json), "seed": 1})
    status = store_status(path, other)
    assert status.kind == "other_spec" and final_gi(status) is None
    with pytest.raises(StoreError) as info:
        decide(status, resume=True)
    assert str(info.value) == (f"{path}: holds a result of a different spec ('small', complete, 2 snapshots); "
                               "keep it and choose another --out, or replace it with --overwrite")
    assert decide(status, overwrite=True) == "start"
    assert store_status(path).kind == "complete"  # no spec asked about: what it is


def test_an_unfinished_run_continues_only_when_asked(complete):
    path, spec_json = complete
    set_status(path, "interrupted")
    status = store_status(path, spec_json)
    assert status.kind == "unfinished" and status.resumable and final_gi(status) is not None
    assert decide(status, resume=True) == "resume" and decide(status, overwrite=True) == "start"
    with pytest.raises(StoreError, match=r"holds an unfinished run of this spec \(2 snapshots committed, "
                                         r"status 'interrupted'\); continue it with --resume"):
        decide(status)


def test_a_store_whose_first_snapshot_never_committed_holds_nothing_and_a_damaged_one_is_kept(complete):
    path, spec_json = complete
    record = path / ".zmetadata"
    text = record.read_text()
    record.write_text("{ not json")
    status = store_status(path, spec_json)
    assert status.kind == "damaged" and "commit record unreadable" in status.detail
    with pytest.raises(StoreError, match="commit record unreadable .*; start it again with --overwrite"):
        decide(status, resume=True)
    assert decide(status, overwrite=True) == "start"

    record.write_text(text)
    record.unlink()  # a run killed before its first commit: the arrays, no record
    status = store_status(path, spec_json)
    assert status.kind == "absent" and decide(status) == "start"
