"""Results survive what happens to real processes: two writers, kill -9, SIGTERM, a full disk, a rerun.

Every test here runs ``python -m foldframe.cli run ...`` in child processes on a small
spec (642 vertices, a snapshot every step) and looks at the store they leave.
"""
import json
import signal
import subprocess
import sys
import time
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import zarr

from foldframe.cli import main
from foldframe.errors import StoreWarning
from foldframe.experiments.experiment import run_experiment
from foldframe.experiments.sweep_runner import pool_context
from foldframe.experiments.results import open_run
from foldframe.experiments.spec_loader import spec_from_file
from foldframe.io.store_commit import read_commit, uncommitted_snapshots

#: the CLI with a file-size limit (RLIMIT_FSIZE) set once N snapshots are committed: a disk that fills mid-run
FULL_DISK = """
import resource, sys
from foldframe.cli import main
from foldframe.io import run_store

after, limit = int(sys.argv[1]), int(sys.argv[2])
write = run_store.RunWriter.write_snapshot

def write_then_limit(self, *args, **kwargs):
    write(self, *args, **kwargs)
    if self.n_committed == after:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))

run_store.RunWriter.write_snapshot = write_then_limit
sys.exit(main(sys.argv[3:]))
"""


@pytest.fixture
def tiny(write_spec):
    """``tiny(t_end=..., m=..., name=..., extra=...)`` writes the small spec of tests/conftest.py with a
    snapshot every step (so that kills land in snapshot writes) and returns its path."""

    def write(t_end=0.5, m=0.002, name="tiny.toml", extra=""):
        return write_spec(name=name, t_end=t_end, snapshot_every=0.05, extra=extra, m=m, spec_name="tiny")

    return write


def cli(*args, **popen):
    return subprocess.Popen([sys.executable, "-m", "foldframe.cli", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **popen)


def forked_run(spec_path, store):
    """``foldframe run SPEC --out STORE --no-progress`` in a process forked from the sweep runner's fork
    server (foldframe imported once, :func:`foldframe.experiments.sweep_runner.pool_context`) instead
    of a new interpreter: the kill trials test what a kill does to a writer, not the imports (about 2 s
    of CPU) a fresh interpreter pays before its first snapshot."""
    proc = pool_context().Process(target=main, args=(["run", str(spec_path), "--out", str(store), "--no-progress"],))
    proc.start()
    return proc


def wait_for_commits(store, proc, n, timeout=120):
    """Wait until ``store`` has ``n`` committed snapshots (or the process, a Popen or a Process, ended)."""
    deadline = time.time() + timeout
    running = proc.is_alive if hasattr(proc, "is_alive") else lambda: proc.poll() is None
    while time.time() < deadline and running():
        try:
            if read_commit(store)["n_committed"] >= n:
                return
        except Exception:
            pass
        time.sleep(0.005)


def one_line(stderr):
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def assert_same_result(store, reference):
    """Every variable of ``store`` equals the reference run's, bitwise, and it is complete."""
    got, want = open_run(store, dask=False), open_run(reference, dask=False)
    assert got.attrs["status"] == "complete" and got.sizes == want.sizes
    for name in want.variables:
        np.testing.assert_array_equal(got[name].values, want[name].values, err_msg=name)


def test_two_runs_on_one_out_one_writes_the_other_is_refused_in_one_line(tiny, tmp_path):
    spec, store = tiny(t_end=1.5), tmp_path / "run.zarr"
    first = cli("run", spec, "--out", store, "--no-progress")
    wait_for_commits(store, first, 1)
    # the first writer is paused while the second starts (on a loaded machine the second's start-up can
    # outlast the whole first run): it still holds its lock, which is what the second must meet
    first.send_signal(signal.SIGSTOP)
    with warnings.catch_warnings():
        warnings.simplefilter("error", StoreWarning)  # a store being written is read quietly ...
        live = open_run(store).position.load()  # ... up to its last commit
    second = cli("run", spec, "--out", store, "--no-progress")
    try:
        _, err = second.communicate(timeout=120)
    finally:
        first.send_signal(signal.SIGCONT)
    assert second.returncode == 2
    line = one_line(err)
    assert line.startswith(f"foldframe: error: {store}: being written by pid {first.pid} on "), line
    assert first.wait(timeout=300) == 0

    ds = open_run(store)
    assert ds.attrs["status"] == "complete" and ds.sizes["time"] == 31
    np.testing.assert_array_equal(live.values, ds.position.values[:live.sizes["time"]])
    check = subprocess.run([sys.executable, "-m", "foldframe.cli", "check", str(store)], capture_output=True,
                           text=True)
    assert check.returncode == 0 and "clean" in check.stdout.splitlines()[0]


def test_two_invocations_of_one_sweep_share_the_runs_and_finish_each_exactly_once(tiny, tmp_path):
    grid = '[sweep.grid]\n"forces.logistic-growth.m" = [0.001, 0.002, 0.003, 0.004]\n'
    spec, out = tiny(t_end=1.0, extra=grid), tmp_path / "sweep"
    procs = [cli("run", spec, "--out", out, "--workers", "1") for _ in range(2)]
    outputs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outputs
    names = [f"logistic_growth_m={m}" for m in (0.001, 0.002, 0.003, 0.004)]
    ran = {name: 0 for name in names}
    for stdout, stderr in outputs:
        for name in names:
            line = next(l for l in stdout.splitlines() if l.startswith("[") and f"] {name}: " in l)
            if f"{name}: complete in" in line:
                ran[name] += 1
            else:
                # the holder's pid, or "another process" in the instant before its sidecar is written
                assert ("running elsewhere (being written by pid" in line
                        or "running elsewhere (being written by another process)" in line
                        or "(already complete)" in line), line
    assert ran == {name: 1 for name in names}  # each run written by exactly one of the two
    index = json.loads((out / "sweep.json").read_text())
    assert [(r["name"], r["status"]) for r in index["runs"]] == [(n, "complete") for n in names]
    for name in names:
        assert open_run(out / f"{name}.zarr").sizes["time"] == 21


@pytest.mark.slow  # 20 kills need 20 writers and 20 resumes (the property is statistical: fewer trials, fewer torn tails)
def test_kill_9_at_random_moments_always_leaves_a_store_that_opens_and_resumes_bitwise(tiny, tmp_path):
    spec_path = tiny(t_end=0.5)
    spec = spec_from_file(spec_path)
    reference = run_experiment(spec, tmp_path / "reference.zarr", progress=False).path
    ref_position = open_run(reference).position.values
    trials, torn, lost = 20, 0, []
    delays = np.random.default_rng(12).uniform(0.0, 1.0, trials)  # 11 snapshots take about 1.5 s

    def start_and_kill(trial: int) -> None:
        store = tmp_path / f"killed{trial}.zarr"
        proc = forked_run(spec_path, store)
        wait_for_commits(store, proc, 1)
        time.sleep(delays[trial])  # a moment within the run; about 6 in 10 fall mid-write
        proc.kill()  # SIGKILL
        proc.join()

    with ThreadPoolExecutor(2) as pool:  # two runs at a time, one per core; then each store is checked
        list(pool.map(start_and_kill, range(trials)))
    for trial in range(trials):
        store = tmp_path / f"killed{trial}.zarr"
        try:
            n = read_commit(store)["n_committed"]
            torn += uncommitted_snapshots(store, n) > 0
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", StoreWarning)
                kept = open_run(store)
                assert kept.sizes["time"] == n and n >= 1
                np.testing.assert_array_equal(kept.position.values, ref_position[:n])
                run_experiment(spec, store, progress=False, resume=True)
            assert_same_result(store, reference)
        except Exception as exc:  # a store lost: count it, say why, fail at the end
            lost.append(f"trial {trial}: {type(exc).__name__}: {exc}")
    print(f"kill -9 trials: {trials}, killed mid-write (torn tail): {torn}, stores lost: {len(lost)}")
    assert not lost, lost
    # a coverage guard, not the property: 11-12 of 20 kills landed mid-write here (serial or two at a
    # time), so asking for half (10) would fail on an unlucky draw (binomial spread about 2)
    assert torn >= trials // 4, "too few kills landed while a snapshot was being written"


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_or_ctrl_c_stops_between_snapshots_in_one_line_and_resume_is_bitwise(tiny, tmp_path, signum):
    spec_path = tiny(t_end=0.5)
    reference = run_experiment(spec_from_file(spec_path), tmp_path / "reference.zarr", progress=False).path
    store = tmp_path / "stopped.zarr"
    proc = cli("run", spec_path, "--out", store, "--no-progress")
    wait_for_commits(store, proc, 3)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signum
    line = one_line(err)
    name = signal.Signals(signum).name
    assert f"{store}: stopped by {name}; " in line and "committed snapshots (up to t = " in line, line
    assert line.endswith("continue with --resume")
    attrs = read_commit(store)
    assert attrs["status"] == "interrupted" and uncommitted_snapshots(store, attrs["n_committed"]) == 0

    resumed = subprocess.run([sys.executable, "-m", "foldframe.cli", "run", str(spec_path), "--out", str(store),
                              "--no-progress", "--resume"], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert_same_result(store, reference)


def test_a_disk_that_fills_mid_run_ends_in_one_line_and_the_store_resumes_bitwise(tiny, tmp_path):
    spec_path = tiny(t_end=0.5)
    reference = run_experiment(spec_from_file(spec_path), tmp_path / "reference.zarr", progress=False).path
    store = tmp_path / "full.zarr"
    harness = tmp_path / "full_disk.py"
    harness.write_text(FULL_DISK)
    limited = subprocess.run([sys.executable, str(harness), "3", "1024", "run", str(spec_path), "--out", str(store),
                              "--no-progress"], capture_output=True, text=True)
    assert limited.returncode == 2
    line = one_line(limited.stderr)
    assert line.startswith(f"foldframe: error: {store}: writing snapshot 4 failed (OSError: [Errno 27] File too "
                           "large); 3 committed snapshots (up to t = 0.1)"), line
    assert line.endswith("free space and continue with --resume")
    assert read_commit(store)["n_committed"] == 3
    with pytest.warns(StoreWarning, match=r"status 'running' but no process writes it: the run stopped after "
                                          r"snapshot 3 \(t = 0.1\); continue it with --resume"):
        assert open_run(store).sizes["time"] == 3

    resumed = subprocess.run([sys.executable, "-m", "foldframe.cli", "run", str(spec_path), "--out", str(store),
                              "--no-progress", "--resume"], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert_same_result(store, reference)


def test_a_rerun_keeps_what_is_there_unless_told_and_says_what_to_type(tiny, tmp_path, capsys):
    store = tmp_path / "run.zarr"
    spec_a, spec_b = tiny(t_end=0.1, name="a.toml"), tiny(t_end=0.1, m=0.004, name="b.toml")
    assert main(["run", str(spec_a), "--out", str(store), "--no-progress"]) == 0
    before = open_run(store).position.values
    capsys.readouterr()

    # another spec's result: kept, with or without --resume, until --overwrite
    assert main(["run", str(spec_b), "--out", str(store), "--no-progress"]) == 2
    line = one_line(capsys.readouterr().err)
    assert line == (f"foldframe: error: {store}: holds a result of a different spec ('tiny', complete, 3 snapshots); "
                    "keep it and choose another --out, or replace it with --overwrite")
    assert main(["run", str(spec_b), "--out", str(store), "--no-progress", "--resume"]) == 2
    assert "holds a result of a different spec" in one_line(capsys.readouterr().err)
    np.testing.assert_array_equal(open_run(store).position.values, before)
    assert json.loads(open_run(store).attrs["spec"])["forces"]["logistic-growth"]["m"] == 0.002

    # the same spec, complete: done, untouched
    record = store / ".zmetadata"
    mtime = record.stat().st_mtime_ns
    assert main(["run", str(spec_a), "--out", str(store), "--no-progress"]) == 0
    assert "already complete with this spec; nothing to do" in capsys.readouterr().out
    assert record.stat().st_mtime_ns == mtime

    assert main(["run", str(spec_b), "--out", str(store), "--no-progress", "--overwrite"]) == 0
    assert json.loads(open_run(store).attrs["spec"])["forces"]["logistic-growth"]["m"] == 0.004
    capsys.readouterr()

    # an unfinished run of the same spec: --resume or --overwrite
    attrs = read_commit(store)
    zarr.open_group(str(store), mode="r+", use_consolidated=False).attrs.put({**attrs, "status": "interrupted"})
    zarr.consolidate_metadata(str(store))
    assert main(["run", str(spec_b), "--out", str(store), "--no-progress"]) == 2
    assert one_line(capsys.readouterr().err) == (
        f"foldframe: error: {store}: holds an unfinished run of this spec (3 snapshots committed, status "
        "'interrupted'); continue it with --resume, or start it again with --overwrite")

    # a folder that is not a result store is never replaced
    other = tmp_path / "notes"
    other.mkdir()
    (other / "todo.txt").write_text("keep me")
    assert main(["run", str(spec_a), "--out", str(other), "--no-progress", "--overwrite"]) == 2
    assert "is not a foldframe result store" in one_line(capsys.readouterr().err)
    assert (other / "todo.txt").read_text() == "keep me"
    foreign = tmp_path / "theirs.zarr"
    zarr.open_group(str(foreign), mode="w", zarr_format=2).create_array("x", data=np.arange(3))
    assert main(["run", str(spec_a), "--out", str(foreign), "--no-progress", "--overwrite"]) == 2
    assert "is not a foldframe result store" in one_line(capsys.readouterr().err)
    assert list(zarr.open_group(str(foreign), mode="r")["x"][:]) == [0, 1, 2]
