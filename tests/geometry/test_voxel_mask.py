"""VoxelMask: label look-up at world points, NIfTI files, coverage checks."""
from __future__ import annotations

import nibabel as nib
import numpy as np
import pytest

from foldframe.errors import MaskError
from foldframe.geometry.voxel_mask import (BASAL_GANGLIA_THALAMI, FREE, SKULL, STANDARD_LABEL_NAMES, VENTRICLES, VoxelMask,
                            lookup_labels)


@pytest.fixture
def mask() -> VoxelMask:
    """A 4 x 5 x 6 grid of 2 mm voxels whose voxel (0, 0, 0) is centred at (10, 20, 30) mm."""
    labels = np.zeros((4, 5, 6), dtype=np.uint8)
    labels[1, 2, 3] = SKULL
    labels[3, 4, 5] = VENTRICLES
    labels[0, 0, 0] = BASAL_GANGLIA_THALAMI
    affine = np.array([[2.0, 0, 0, 10], [0, 2.0, 0, 20], [0, 0, 2.0, 30], [0, 0, 0, 1]])
    return VoxelMask(labels=labels, affine=affine, source="test-mask")


def test_standard_labels():
    assert (FREE, SKULL, VENTRICLES, BASAL_GANGLIA_THALAMI) == (0, 1, 2, 3)
    assert STANDARD_LABEL_NAMES[SKULL] == "skull"


def test_lookup_finds_the_nearest_voxel_centre(mask):
    # voxel (1, 2, 3) is centred at (10 + 2*1, 20 + 2*2, 30 + 2*3) = (12, 24, 36) mm
    centre = np.array([12.0, 24.0, 36.0])
    inside_its_cell = centre + np.array([0.99, -0.99, 0.5])
    next_cell = centre + np.array([1.01, 0.0, 0.0])  # nearer voxel (2, 2, 3)
    assert mask.lookup(np.stack([centre, inside_its_cell, next_cell])).tolist() == [SKULL, SKULL, FREE]
    assert mask.lookup(np.array([[16.0, 28.0, 40.0], [10.0, 20.0, 30.0]])).tolist() == [VENTRICLES,
                                                                                        BASAL_GANGLIA_THALAMI]


def test_points_outside_the_grid_are_free(mask):
    lo, hi = mask.bounds_mm()
    outside = np.array([lo - 0.01, hi + 0.01, [-1e6, 0, 0], [np.nan, 24.0, 36.0]])
    assert mask.lookup(outside).tolist() == [0, 0, 0, 0]
    assert mask.lookup(np.array([lo + 0.01])).tolist() == [BASAL_GANGLIA_THALAMI]  # corner voxel (0, 0, 0)


def test_the_numba_kernel_works_on_plain_arrays(mask):
    points = np.array([[12.0, 24.0, 36.0], [0.0, 0.0, 0.0]])
    out = np.full(2, 99, dtype=np.uint8)
    lookup_labels(points, mask.inverse_affine, mask.labels, out)
    assert out.tolist() == [SKULL, 0]


def test_geometry(mask):
    assert mask.voxel_size.tolist() == [2.0, 2.0, 2.0]
    np.testing.assert_allclose(mask.bounds_mm(), [[9, 19, 29], [17, 29, 41]])
    np.testing.assert_allclose(mask.inverse_affine @ mask.affine, np.eye(4), atol=1e-12)
    assert mask.counts() == {FREE: 4 * 5 * 6 - 3, SKULL: 1, VENTRICLES: 1, BASAL_GANGLIA_THALAMI: 1}


def test_nifti_round_trip_keeps_labels_affine_and_names(mask, tmp_path):
    mask.label_names[7] = "lesion"
    path = mask.to_nifti(tmp_path / "mask.nii.gz")
    back = VoxelMask.from_nifti(path)
    assert back.labels.dtype == np.uint8 and back.labels.flags.c_contiguous
    np.testing.assert_array_equal(back.labels, mask.labels)
    np.testing.assert_allclose(back.affine, mask.affine)
    assert back.label_names[7] == "lesion"
    assert back.source == str(path)
    header = nib.load(path).header
    assert int(header["sform_code"]) > 0 and int(header["qform_code"]) > 0
    assert header.get_data_dtype() == np.uint8


def test_an_oblique_affine_round_trips(tmp_path):
    angle = np.radians(20)
    affine = np.eye(4)
    affine[:3, :3] = 0.8 * np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0],
                                     [0, 0, 1]])
    affine[:3, 3] = [-30, 12, 5]
    labels = np.arange(60, dtype=np.uint8).reshape(3, 4, 5) % 4
    back = VoxelMask.from_nifti(VoxelMask(labels, affine).to_nifti(tmp_path / "oblique.nii"))
    np.testing.assert_allclose(back.affine, affine, atol=1e-5)  # NIfTI stores the sform as float32
    world = np.array([affine @ [2, 1, 3, 1]])[:, :3]
    assert back.lookup(world).tolist() == [labels[2, 1, 3]]


def test_a_user_mask_of_another_integer_type_is_accepted(tmp_path):
    labels = np.zeros((3, 3, 3, 1), dtype=np.int16)  # e.g. an ITK-SNAP segmentation, trailing time axis
    labels[1, 1, 1] = 2
    nib.save(nib.Nifti1Image(labels, np.eye(4)), tmp_path / "seg.nii.gz")
    back = VoxelMask.from_nifti(tmp_path / "seg.nii.gz", label_names={2: "ventricles"})
    assert back.shape == (3, 3, 3) and back.counts() == {0: 26, 2: 1}
    assert back.label_names == {2: "ventricles"}


def test_check_covers_names_the_mask_the_surface_and_both_extents(mask):
    mask.check_covers(np.array([[12.0, 24.0, 36.0]]), source="lh.pial")  # covered: no error
    points_in_metres = np.array([[0.012, 0.024, 0.036], [0.013, 0.025, 0.037]])
    with pytest.raises(MaskError) as err:
        mask.check_covers(points_in_metres, source="lh.pial")
    message = str(err.value)
    assert "\n" not in message
    assert "test-mask" in message and "lh.pial" in message and "2 of 2" in message
    assert "x [9.0, 17.0]" in message  # the mask's extent
    assert "x [0.0, 0.0]" in message   # the surface's extent
    assert "units" in message


def test_check_covers_suggests_another_space_for_shifted_points(mask):
    with pytest.raises(MaskError, match="affine in another space"):
        mask.check_covers(np.array([[10.0, 20.0, 30.0], [16.0, 28.0, 40.0]]) - 100.0, source="surface.gii")


def test_from_nifti_refuses_a_float_image(tmp_path):
    path = tmp_path / "prob.nii.gz"
    nib.save(nib.Nifti1Image(np.zeros((3, 3, 3), dtype=np.float32), np.eye(4)), path)
    with pytest.raises(MaskError, match=r"prob\.nii\.gz: mask must hold integer labels, got float32"):
        VoxelMask.from_nifti(path)


def test_from_nifti_errors_name_the_file(tmp_path):
    with pytest.raises(MaskError, match=r"missing\.nii\.gz: mask file not found"):
        VoxelMask.from_nifti(tmp_path / "missing.nii.gz")
    nib.save(nib.Nifti1Image(np.zeros((3, 3), dtype=np.uint8), np.eye(4)), tmp_path / "flat.nii")
    with pytest.raises(MaskError, match=r"flat\.nii: mask must be a 3D label volume"):
        VoxelMask.from_nifti(tmp_path / "flat.nii")
    (tmp_path / "junk.nii").write_bytes(b"not a nifti file")
    with pytest.raises(MaskError, match=r"junk\.nii: cannot read mask"):
        VoxelMask.from_nifti(tmp_path / "junk.nii")


def test_a_singular_affine_is_refused():
    affine = np.diag([1.0, 1.0, 0.0, 1.0])
    with pytest.raises(MaskError, match="singular"):
        VoxelMask(np.zeros((2, 2, 2), dtype=np.uint8), affine, source="flat.nii")
