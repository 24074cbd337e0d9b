"""Writing a scene to GIFTI/NIfTI files other tools open, and loading a user's scene back."""
from __future__ import annotations

import nibabel as nib
import nibabel.freesurfer as fs
import numpy as np
import pytest

from foldframe.errors import FoldframeError, MaskError
from foldframe.core.scene import Scene
from foldframe.io.scene_files import load_scene, write_label_gifti, write_scene
from foldframe.io.scenes import builtin_scene
from foldframe.io.surface_files import save_gifti


@pytest.fixture(scope="module")
def fetal() -> Scene:
    return builtin_scene("fetal22")


@pytest.fixture(scope="module")
def written(fetal, tmp_path_factory) -> dict:
    return write_scene(fetal, tmp_path_factory.mktemp("fetal22"))


def test_write_scene_writes_three_files(written):
    assert {k: p.name for k, p in written.items()} == {
        "surface": "surface.gii", "mask": "mask.nii.gz", "regions": "regions.label.gii"}
    assert all(p.stat().st_size > 0 for p in written.values())


def test_round_trip_keeps_surface_mask_and_regions(fetal, written):
    back = load_scene(written["surface"], written["mask"], written["regions"])
    np.testing.assert_allclose(back.surface.vertices, fetal.surface.vertices, atol=1e-4)  # float32 in GIFTI
    np.testing.assert_array_equal(back.surface.faces, fetal.surface.faces)
    np.testing.assert_array_equal(back.mask.labels, fetal.mask.labels)
    np.testing.assert_allclose(back.mask.affine, fetal.mask.affine)
    assert back.mask.label_names == fetal.mask.label_names
    assert set(back.regions) == set(fetal.regions)
    for name, region in fetal.regions.items():
        np.testing.assert_array_equal(back.regions[name], region)
    assert back.name == "surface" and "mask.nii.gz" in back.description


def test_the_label_file_is_a_plain_gifti_label_file(fetal, written):
    img = nib.load(written["regions"])
    assert {d.intent for d in img.darrays} == {nib.nifti1.intent_codes["NIFTI_INTENT_LABEL"]}
    assert [d.meta["Name"] for d in img.darrays] == list(fetal.regions)  # one array per (overlapping) region
    assert img.labeltable.get_labels_as_dict() == {0: "???", 1: "central", 2: "left", 3: "right"}


def test_a_scene_without_mask_or_regions_writes_only_the_surface(fetal, tmp_path):
    paths = write_scene(Scene(surface=fetal.surface), tmp_path)
    assert list(paths) == ["surface"]
    back = load_scene(paths["surface"], name="bare")
    assert back.mask is None and back.regions == {} and back.name == "bare"


def test_regions_from_a_freesurfer_annot(fetal, written, tmp_path):
    labels = np.where(fetal.regions["central"], 1, np.where(fetal.regions["left"], 0, -1)).astype(np.int32)
    ctab = np.array([[200, 200, 200, 0], [220, 20, 20, 0]], dtype=np.int32)
    fs.write_annot(tmp_path / "lh.fetal.annot", labels, ctab, ["cortex", "precentral_band"], fill_ctab=True)
    back = load_scene(written["surface"], regions_path=tmp_path / "lh.fetal.annot")
    assert set(back.regions) == {"cortex", "precentral_band"}
    np.testing.assert_array_equal(back.regions["precentral_band"], fetal.regions["central"])
    np.testing.assert_array_equal(back.regions["cortex"], fetal.regions["left"] & ~fetal.regions["central"])


def write_ascii_label(path, vertices: np.ndarray, indices: np.ndarray) -> None:
    """A FreeSurfer .label file (nibabel reads these but has no writer)."""
    rows = "".join(f"{i} {x:.3f} {y:.3f} {z:.3f} 0.0\n" for i, (x, y, z) in zip(indices, vertices[indices]))
    path.write_text(f"#!ascii label, from foldframe tests\n{len(indices)}\n{rows}")


def test_regions_from_freesurfer_label_and_npy_files(fetal, written, tmp_path):
    central = np.flatnonzero(fetal.regions["central"])
    write_ascii_label(tmp_path / "lh.central.label", fetal.surface.vertices, central)
    np.save(tmp_path / "right.npy", fetal.regions["right"])
    back = load_scene(written["surface"], regions_path=[tmp_path / "lh.central.label", tmp_path / "right.npy"])
    assert set(back.regions) == {"lh.central", "right"}
    np.testing.assert_array_equal(back.regions["lh.central"], fetal.regions["central"])
    np.testing.assert_array_equal(back.regions["right"], fetal.regions["right"])


def test_region_files_that_do_not_match_the_surface_are_refused(written, tmp_path):
    n = 10_242
    write_label_gifti(tmp_path / "other.label.gii", {"patch": np.ones(2562, dtype=bool)})
    with pytest.raises(FoldframeError, match=rf"other\.label\.gii: region file has 2562 vertices but surface "
                                             rf".*surface\.gii has {n}"):
        load_scene(written["surface"], regions_path=tmp_path / "other.label.gii")
    fs.write_annot(tmp_path / "rh.small.annot", np.zeros(100, dtype=np.int32),
                   np.array([[1, 2, 3, 0]], dtype=np.int32), ["all"], fill_ctab=True)
    with pytest.raises(FoldframeError, match=rf"rh\.small\.annot: region file has 100 vertices .* has {n}"):
        load_scene(written["surface"], regions_path=tmp_path / "rh.small.annot")
    write_ascii_label(tmp_path / "far.label", np.zeros((n + 6, 3)), np.array([3, n + 5]))
    with pytest.raises(FoldframeError, match=rf"far\.label: label refers to vertices 3\.\.{n + 5}"):
        load_scene(written["surface"], regions_path=tmp_path / "far.label")
    np.save(tmp_path / "short.npy", np.zeros(7, dtype=bool))
    with pytest.raises(FoldframeError, match=r"short\.npy: region file has 7 vertices"):
        load_scene(written["surface"], regions_path=tmp_path / "short.npy")


def test_other_region_file_mistakes(written, tmp_path):
    with pytest.raises(FoldframeError, match=r"nothere\.annot: region file not found"):
        load_scene(written["surface"], regions_path=tmp_path / "nothere.annot")
    (tmp_path / "regions.csv").write_text("1,0,1\n")
    with pytest.raises(FoldframeError, match=r"regions\.csv: unknown region file type '\.csv'"):
        load_scene(written["surface"], regions_path=tmp_path / "regions.csv")
    with pytest.raises(FoldframeError, match=r"surface\.gii: GIFTI file has no NIFTI_INTENT_LABEL"):
        load_scene(written["surface"], regions_path=written["surface"])
    with pytest.raises(FoldframeError, match="region 'central' is also defined"):
        load_scene(written["surface"], regions_path=[written["regions"], written["regions"]])


def test_a_mask_that_misses_the_surface_is_refused(fetal, written, tmp_path):
    scanner = save_gifti(tmp_path / "scanner.gii", fetal.surface.vertices + [0.0, 0.0, 80.0], fetal.surface.faces)
    with pytest.raises(MaskError) as err:
        load_scene(scanner, mask_path=written["mask"])
    message = str(err.value)
    assert "mask.nii.gz" in message and "scanner.gii" in message and "\n" not in message
    assert "mask extent x [-32.6, 32.6]" in message and "surface extent" in message
    assert "affine in another space" in message
    in_microns = save_gifti(tmp_path / "microns.gii", fetal.surface.vertices * 1000.0, fetal.surface.faces)
    with pytest.raises(MaskError, match="same units"):
        load_scene(in_microns, mask_path=written["mask"])
