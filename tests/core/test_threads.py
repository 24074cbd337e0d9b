"""numba's thread count for a run: one place sets it, a bad count is one line."""
import os

import numba
import pytest

from foldframe.errors import FoldframeError
from foldframe.core.threads import max_threads, resolve_threads, threads_per_worker, use_threads


def test_use_threads_sets_numba_count_and_restores_it():
    before = numba.get_num_threads()
    with use_threads(1) as n:
        assert n == 1 and numba.get_num_threads() == 1
    assert numba.get_num_threads() == before


def test_by_default_a_run_takes_every_core_the_process_may_use():
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert max_threads() == min(cores, numba.config.NUMBA_NUM_THREADS)
    with use_threads(None) as n:
        assert n == max_threads() and numba.get_num_threads() == n


@pytest.mark.parametrize("bad", [0, -1, 10_000, 1.5, True])
def test_a_bad_count_is_a_one_line_error_naming_the_option(bad):
    before = numba.get_num_threads()
    with pytest.raises(FoldframeError, match=rf"^--threads {bad!r}: expected a whole number from 1 to "
                                            rf"{max_threads()} ") as info:
        with use_threads(bad):
            pass
    assert "\n" not in str(info.value) and numba.get_num_threads() == before


def test_sweep_workers_share_the_cores():
    top = max_threads()
    assert threads_per_worker(1) == top
    assert threads_per_worker(top) == 1 and threads_per_worker(10 * top) == 1
    assert threads_per_worker(top, threads=1) == 1
    with pytest.raises(FoldframeError):
        threads_per_worker(2, threads=0)


def test_the_cli_refuses_a_bad_thread_count_in_one_line(write_spec, capsys):
    from foldframe.cli import main

    assert main(["run", str(write_spec()), "--threads", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("foldframe: error: --threads 0: expected a whole number") and "\n" not in err
