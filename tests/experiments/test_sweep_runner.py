"""Sweep workers share the machine's cores: each sets its numba threads as it starts."""
import zarr

from foldframe.core.threads import max_threads
from foldframe.experiments import load_spec
from foldframe.experiments.sweep_runner import run_sweep


def _threads(store) -> int:
    return zarr.open_group(str(store), mode="r", use_consolidated=True).attrs["numba_threads"]


def test_as_many_workers_as_cores_run_with_one_thread_each(write_spec, tmp_path):
    n = max(2, max_threads())
    values = ", ".join(str(0.002 * (k + 1)) for k in range(n))
    plan = load_spec(write_spec(t_end=0.5, snapshot_every=0.5,
                                extra=f'[sweep.grid]\n"forces.logistic-growth.m" = [{values}]\n'))
    result = run_sweep(plan, tmp_path / "sweep", workers=n, progress=False)
    assert result.ok, result.failures
    assert [_threads(r.store) for r in result.runs] == [1] * n


def test_a_single_run_records_the_threads_it_used(write_spec, tmp_path):
    from foldframe.cli import main

    out = tmp_path / "one.zarr"
    assert main(["run", str(write_spec(t_end=0.5, snapshot_every=0.5)), "--out", str(out), "--threads", "1",
                 "--no-progress", "--no-view"]) == 0
    assert _threads(out) == 1
