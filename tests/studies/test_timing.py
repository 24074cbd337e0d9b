"""Timing on a shared machine: every candidate is called in turn, the same number of times."""
from __future__ import annotations

from foldframe.studies.timing import mean, median, thread_counts, time_interleaved, time_interleaved_threads


def test_rows_are_timed_at_each_thread_count():
    calls = []
    ms = time_interleaved_threads({"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, 4)
    threads = thread_counts()
    assert set(ms) == {"a", "b"} and all(set(per) == set(threads) for per in ms.values())
    assert all(value >= 0 for per in ms.values() for value in per.values())
    assert calls.count("a") == calls.count("b") == len(threads) * (3 + 4)  # warm-up, then interleaved


def test_candidates_alternate_within_the_loop():
    calls = []
    time_interleaved({"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, 3)
    assert calls == ["a"] * 5 + ["b"] * 5 + ["a", "b"] * 3  # five warm-up calls each, then in turn


def test_no_samples_give_nan_not_an_error():
    assert median([]) != median([])  # nan
    assert mean([1.0, 2.0, 6.0]) == 3.0 and median([1.0, 2.0, 6.0]) == 2.0
