"""The work-precision study: errors shrink with the step, each row has its cost."""
from foldframe.studies.precision import format_precision, plot_precision, precision_study


def test_explicit_errors_shrink_with_dt_and_the_table_and_plot_are_made(tmp_path):
    configs = [("explicit", {"name": "newmark", "gamma": 0.5}, 0.05),
               ("explicit", {"name": "newmark", "gamma": 0.5}, 0.025),
               ("implicit", {"name": "implicit-newmark"}, 0.5)]
    study = precision_study(subdivisions=3, t_end=4.0, configs=configs)
    rows = {(r["integrator"], r["dt"]): r for r in study["rows"]}
    coarse, fine = rows[("explicit", 0.05)], rows[("explicit", 0.025)]
    assert all(r["status"] == "complete" for r in study["rows"])
    assert 0 < fine["shape_error_mid"] < coarse["shape_error_mid"]
    # against a reference at dt / 4 the ratio is (2 - 1/2) / (1 - 1/2) = 3 for a first-order scheme and
    # (4 - 1/4) / (1 - 1/4) = 5 for a second-order one; growth and plasticity update the rest state after
    # the step (a first-order splitting), so the whole scheme measures about 3
    assert 2.5 < study["richardson_ratios"]["early"] < 6.0
    assert rows[("implicit", 0.5)]["shape_error_mid"] > coarse["shape_error_mid"]  # bigger steps, bigger error
    assert "Richardson" in format_precision(study)
    plot_precision(study, tmp_path / "wp.png")
    assert (tmp_path / "wp.png").stat().st_size > 10_000
