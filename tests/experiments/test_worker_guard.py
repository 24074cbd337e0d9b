"""A kill -9 of a sweep leaves no pool worker behind, and the sweep resumes without redoing a run.

``foldframe run`` of a four-run sweep on two workers (642 vertices, a snapshot every step) in a
child process, killed with SIGKILL once one run is complete and another is half written.
"""
import json
import subprocess
import sys
import time

import psutil
import pytest

from foldframe.experiments.results import open_run
from foldframe.experiments.worker_guard import exit_with_parent
from foldframe.io.store_commit import read_commit

GRID = '[sweep.grid]\n"forces.logistic-growth.m" = [0.001, 0.002, 0.003, 0.004]\n'
NAMES = [f"logistic_growth_m={m}" for m in (0.001, 0.002, 0.003, 0.004)]


def _recorded(out) -> dict[str, str]:
    """Run name -> status in ``out/sweep.json`` (empty before it is written)."""
    try:
        return {r["name"]: r["status"] for r in json.loads((out / "sweep.json").read_text())["runs"]}
    except (OSError, ValueError, KeyError):
        return {}


def _committed(store) -> int:
    try:
        return read_commit(store)["n_committed"]
    except Exception:  # not created yet
        return 0


def _running(process: psutil.Process) -> bool:
    """Alive and not a zombie (an exited worker whose parent, the fork server, is gone too: in a
    container nobody may reap it, but it runs nothing and holds no store)."""
    try:
        return process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _ended(processes: list[psutil.Process], within_s: float) -> bool:
    deadline = time.time() + within_s
    while any(_running(p) for p in processes) and time.time() < deadline:
        time.sleep(0.05)
    return not any(_running(p) for p in processes)


def _sweep(spec, out) -> list[str]:
    return [sys.executable, "-m", "foldframe.cli", "run", str(spec), "--out", str(out), "--workers", "2", "--no-view"]


@pytest.mark.slow  # two sweeps of 4 runs in fresh interpreters: 20-30 s on two idle cores, minutes when loaded
def test_kill_9_of_a_sweep_ends_its_workers_and_the_resumed_sweep_redoes_no_finished_run(write_spec, tmp_path):
    spec = write_spec(t_end=1.0, snapshot_every=0.05, extra=GRID, spec_name="tiny")
    out = tmp_path / "sweep"
    proc = subprocess.Popen(_sweep(spec, out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline, finished, mid_run = time.time() + 240, [], []
    while time.time() < deadline and proc.poll() is None and not (finished and mid_run):
        finished = [n for n, status in _recorded(out).items() if status == "complete"]
        mid_run = [n for n in NAMES if n not in finished and _committed(out / f"{n}.zarr") >= 2]
        time.sleep(0.005)
    assert finished and mid_run, "the kill should land with one run finished and another half written"
    helpers = psutil.Process(proc.pid).children()  # the fork server and the resource tracker
    workers = [w for h in helpers for w in h.children()]  # forked by the fork server
    assert len(workers) == 2, (helpers, workers)
    proc.kill()
    proc.wait()

    assert _ended(workers, within_s=5), "a worker outlived the sweep by 5 s"
    assert _ended(helpers, within_s=30)  # they exit by themselves once the last worker is gone
    for name in finished:
        assert open_run(out / f"{name}.zarr").attrs["status"] == "complete"

    again = subprocess.run(_sweep(spec, out), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"{len(finished)} of 4 runs already complete" in again.stdout, again.stdout
    ran = {n: l for n in NAMES for l in again.stdout.splitlines() if f"] {n}: " in l}
    assert sorted(ran) == sorted(set(NAMES) - set(finished)), again.stdout  # the finished ones not run again
    for name in mid_run:
        assert ": complete (resumed) in " in ran[name], ran[name]  # from its kept snapshots
    assert all(status == "complete" for status in _recorded(out).values())


def test_a_process_not_started_by_multiprocessing_has_no_parent_to_watch():
    assert exit_with_parent() is False
