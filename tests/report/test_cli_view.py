"""The view, animate and export commands, and the page that ``foldframe run`` writes, on a tiny real run."""
from __future__ import annotations

import pytest

from foldframe.cli import main


@pytest.fixture
def store(write_spec, tmp_path, capsys):
    """A real run (642 vertices, t = 0..2) written by ``foldframe run``, with its page."""
    out = tmp_path / "small.zarr"
    assert main(["run", str(write_spec(t_end=2.0, snapshot_every=1.0)), "--out", str(out), "--no-progress"]) == 0
    assert f"results page: {tmp_path / 'small.html'}" in capsys.readouterr().out
    return out


def test_run_writes_the_page_unless_told_not_to(store, write_spec, tmp_path):
    html = (tmp_path / "small.html").read_text()
    assert "three.js 0.170.0" in html and "<script type=\"importmap\">" in html
    assert main(["run", str(write_spec(t_end=1.0, name="quiet.toml")), "--out", str(tmp_path / "quiet.zarr"),
                 "--no-progress", "--no-view"]) == 0
    assert not (tmp_path / "quiet.html").exists()


def test_view_command_writes_one_page_for_several_stores(store, tmp_path, capsys):
    page = tmp_path / "pages" / "two.html"
    copy = tmp_path / "copy.zarr"
    import shutil

    shutil.copytree(store, copy)
    assert main(["view", str(store), str(copy), "--out", str(page)]) == 0
    assert f"results page: {page}" in capsys.readouterr().out
    assert page.read_text().count('"n_valid"') == 2


def test_view_of_a_missing_result_is_one_line(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nothing.zarr")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"foldframe: error: {tmp_path / 'nothing.zarr'}: no such result store or sweep folder"]


def test_export_writes_gifti_shape_files_and_a_paraview_series(store, tmp_path):
    out = tmp_path / "export"
    assert main(["export", str(store), "--out", str(out)]) == 0
    assert len(list(out.glob("*_t?.gii"))) == 3
    assert len(list(out.glob("*.shape.gii"))) == 3
    assert len(list((out / "paraview").glob("*.vtu"))) == 3 and len(list((out / "paraview").glob("*.pvd"))) == 1


def test_animate_writes_a_gif(store, tmp_path, capsys):
    assert main(["animate", str(store), "--out", str(tmp_path / "run.gif"), "--no-progress"]) == 0
    assert (tmp_path / "run.gif").stat().st_size > 1000


def test_view_of_a_sweep_folder_shows_its_claims_verdicts(store, tmp_path, capsys):
    """A sweep folder as run_sweep leaves it (two copies of one run as two skull modes): the page
    carries the claim re-evaluated from the spec in sweep.json (equal runs: not supported)."""
    import json
    import shutil

    import xarray as xr

    sweep = tmp_path / "sweep"
    runs = []
    for mode in ("static", "none"):
        shutil.copytree(store, sweep / f"skull_mode={mode}.zarr")
        runs.append({"name": f"skull_mode={mode}", "coords": {"skull_mode": mode},
                     "store": f"skull_mode={mode}.zarr", "status": "complete"})
    spec = json.loads(xr.open_zarr(store).attrs["spec"])
    spec["sweep"] = {"grid": {"constraints.skull.mode": ["static", "none"]}}
    spec["claims"] = [{"description": "the skull folds", "measure": "gyrification_index",
                       "left": {"skull_mode": "static"}, "op": ">", "right": {"skull_mode": "none"}}]
    (sweep / "sweep.json").write_text(json.dumps({"name": "two", "coords": {"skull_mode": "constraints.skull.mode"},
                                                  "spec": spec, "runs": runs}))
    assert main(["view", str(sweep)]) == 0
    assert f"results page: {sweep / 'view.html'}" in capsys.readouterr().out
    html = (sweep / "view.html").read_text()
    assert '"description":"the skull folds","supported":false' in html
    assert '"label":"skull_mode=static"' in html and '"label":"skull_mode=none"' in html


def test_a_sweep_ends_by_writing_its_page_with_the_verdicts(write_spec, tmp_path, capsys):
    claim = ('[[claims]]\ndescription = "the skull folds"\nmeasure = "gyrification_index"\n'
             'left = { skull_mode = "static" }\nop = ">"\nright = { skull_mode = "none" }\n')
    spec = write_spec(t_end=1.0, extra='[sweep.grid]\n"constraints.skull.mode" = ["static", "none"]\n' + claim)
    out = tmp_path / "sweep"
    main(["run", str(spec), "--out", str(out), "--workers", "1", "--no-progress"])
    assert f"results page: {out / 'view.html'}" in capsys.readouterr().out
    html = (out / "view.html").read_text()
    assert '"description":"the skull folds","supported":' in html and html.count('"n_valid"') == 2
    (out / "view.html").unlink()
    main(["run", str(spec), "--out", str(out), "--workers", "1", "--no-progress", "--no-view"])  # runs kept
    assert "results page" not in capsys.readouterr().out and not (out / "view.html").exists()
