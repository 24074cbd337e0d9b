"""The error against the mesh: measures per level, step errors against the same mesh, mesh errors between levels."""
import pytest

from foldframe.studies.mesh_convergence import format_mesh_study, mesh_study


@pytest.fixture(scope="module")
def study():
    configs = [("explicit", {"name": "newmark", "gamma": 0.5}, None),
               ("implicit", {"name": "implicit-newmark"}, 1.0)]
    return mesh_study(levels=(3,), reference_level=4, t_end=4.0, configs=configs)


def test_every_level_runs_every_configuration_and_the_reference_only_the_explicit_scheme(study):
    rows = [(r["subdivisions"], r["integrator"]) for r in study["rows"]]
    assert rows == [(3, "explicit"), (3, "implicit"), (4, "explicit")]
    assert [r["n_vertices"] for r in study["rows"]] == [642, 642, 2562]
    assert all(r["status"] == "complete" and r["gi"] > 1.0 and r["wall_s"] > 0 for r in study["rows"])


def test_step_errors_are_against_the_explicit_run_on_the_same_mesh(study):
    explicit, implicit, _ = study["rows"]
    assert explicit["gi_step_error"] == 0.0
    assert implicit["gi_step_error"] == pytest.approx(abs(implicit["gi"] - explicit["gi"]))


def test_the_mesh_error_is_the_coarse_level_against_the_next_finer(study):
    (error,) = study["mesh_errors"]
    coarse, fine = study["rows"][0], study["rows"][2]
    assert error["subdivisions"] == 3 and error["against"] == 4
    assert error["gi_error"] == pytest.approx(abs(coarse["gi"] - fine["gi"]))
    assert error["mean_abs_k_error"] == pytest.approx(abs(coarse["mean_abs_k"] - fine["mean_abs_k"]))
    text = format_mesh_study(study)
    assert "mesh error of 3 subdivisions against 4" in text and "implicit" in text
