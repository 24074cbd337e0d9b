"""foldframe bench --volume: both rows take the same steps, and the table says what it measured."""
from foldframe.studies.volume_bench import format_volume_bench, run_volume_bench


def test_the_volume_bench_times_the_same_steps_as_the_hand_written_one():
    result = run_volume_bench(n_tets=2_000, n_steps=3)
    assert 1_500 < result["n_tets"] < 2_600
    assert result["max_difference"] is not None and result["max_difference"] < 1e-12
    names = [row["name"] for row in result["rows"]]
    assert names == ["hand", "foldframe"]
    assert 100 < result["bytes_per_tet"] < 2_000
    assert set(result["cpu_ms_1_thread"]) == {"hand", "foldframe"} and result["cpu_ratio_1_thread"] > 0
    assert {"hand 1", "foldframe 1"} <= set(result["fastest_ms"]) and result["fastest_ratio_1_thread"] > 0
    text = format_volume_bench(result)
    assert "foldframe / hand-written, one thread" in text and "CPU time" in text and "bytes per tet" in text
    assert "fastest steps" in text
