"""A hypothesis file end to end: sweep, claims with their numbers, the table, the figures."""
import pytest

from foldframe.cli import main


@pytest.fixture
def growth_hypothesis(write_spec):
    write_spec(name="base.toml", t_end=3.0, snapshot_every=1.0)
    return write_spec("""
        extends = "base.toml"
        name = "growth-rate"
        [sweep]
        grid = { "forces.logistic-growth.m" = [0.002, 0.02] }

        [[claims]]
        description = "faster growth makes more area"
        measure = "area"
        left = { logistic_growth_m = 0.02 }
        op = ">"
        right = { logistic_growth_m = 0.002 }

        [[claims]]
        description = "a claim that is false: faster growth makes less area"
        measure = "area"
        left = { logistic_growth_m = 0.02 }
        op = "<"
        right = { logistic_growth_m = 0.002 }
        """, name="growth.toml")


def test_run_prints_each_claims_verdict_with_numbers(growth_hypothesis, tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main(["run", str(growth_hypothesis), "--out", str(out), "--workers", "2", "--no-progress"])
    text = capsys.readouterr().out
    assert code == 0
    assert "claims of growth-rate: 1 of 2 supported" in text
    assert "[SUPPORTED] faster growth makes more area" in text
    assert "[NOT SUPPORTED] a claim that is false" in text
    assert "logistic_growth_m=0.02:" in text and ">" in text
    for name in ("measures.png", "snapshots.png", "gi_bars_logistic_growth_m.png", "final_measures.csv"):
        assert (out / "compare" / name).exists()

    code = main(["compare", str(out), "--out", str(tmp_path / "cmp")])
    text = capsys.readouterr().out
    assert code == 0 and "logistic_growth_m" in text and (tmp_path / "cmp" / "measures.png").exists()


def test_export_writes_gifti_per_snapshot(write_spec, tmp_path, capsys):
    store = tmp_path / "one.zarr"
    assert main(["run", str(write_spec(t_end=2.0)), "--out", str(store), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["export", str(store), "--out", str(tmp_path / "gii"), "--times", "0", "2"]) == 0
    assert len(list((tmp_path / "gii").glob("*_t?.gii"))) == 2
    assert len(list((tmp_path / "gii").glob("*.shape.gii"))) == 2
