"""The layer-on-substrate study: Allen's law, the Kuhn slab, its boundary and growth, the profile measures,
and (slow) the wrinkle wavelength and onset strain of the volumetric model against the law."""
from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from foldframe.studies.layer_wrinkling import (WrinklingCase, allen_onset_strain, allen_wavelength,
                                               compressible_theory, crease_depth_ratio, dominant_wavelength,
                                               spectral_wavelengths,
                                               height_deviation, run_case, simulation, slab)


def test_allen_law_and_its_compressible_correction():
    assert allen_wavelength(3.0) == pytest.approx(2 * math.pi)
    assert allen_onset_strain(3.0) == pytest.approx(0.25)
    assert allen_wavelength(24.0, thickness=2.0) == pytest.approx(4 * math.pi * 2.0)
    wavelength, strain = compressible_theory(10.0, bulk_ratio=1e7)  # nearly incompressible: Allen's
    assert wavelength == pytest.approx(allen_wavelength(10.0), rel=1e-5)
    assert strain == pytest.approx(allen_onset_strain(10.0), rel=1e-5)
    wavelength, strain = compressible_theory(10.0, bulk_ratio=20.0)  # the study's K = 20 mu_c
    assert -0.02 < wavelength / allen_wavelength(10.0) - 1 < -0.005
    assert 0.01 < strain / allen_onset_strain(10.0) - 1 < 0.04


def test_the_slab_is_kuhn_cubes_graded_below_a_uniform_layer():
    s = slab(length=6.0, depth=8.0, per_thickness=4, imperfection=0.0)
    volume = s.volume
    nx, nz = 24, len(np.unique(np.round(volume.nodes[:, 2], 9))) - 1
    assert volume.n_tets == 6 * nx * nz
    assert (volume.tet_volumes() > 0).all()
    assert volume.tet_volumes().sum() == pytest.approx(s.length * 0.25 * s.depth)
    assert s.depth >= 8.0
    np.testing.assert_allclose(volume.nodes[s.top, 2], 0.0)
    np.testing.assert_allclose(volume.nodes[s.interface, 2], -1.0)
    levels = np.unique(np.round(volume.nodes[:, 2], 9))[::-1]
    steps = -np.diff(levels)
    np.testing.assert_allclose(steps[:8], 0.25)  # the layer and one thickness below: cells of t / 4
    assert steps.max() <= 1.0 + 1e-9 and steps[-1] > 0.5  # coarser with depth, at most 4 cells


def test_the_boundary_clamps_the_bottom_and_lets_the_ends_and_faces_slide_only():
    case = WrinklingCase(ratio=3.0, waves=1.0, depth_waves=0.5)
    s = case.slab()
    sim, _ = simulation(case, s)
    boundary = sim.constraints[0]
    x_old = sim.state.position.copy()
    x_new = x_old + np.random.default_rng(1).normal(0, 0.01, x_old.shape)
    proposed = x_new.copy()
    boundary.restrict(sim.state, x_old, x_new)
    reference = s.volume.nodes
    bottom = reference[:, 2] < -s.depth + 1e-9
    np.testing.assert_array_equal(x_new[bottom], reference[bottom])
    ends = (reference[:, 0] < 1e-9) | (reference[:, 0] > s.length - 1e-9)
    np.testing.assert_array_equal(x_new[ends, 0], reference[ends, 0])
    np.testing.assert_array_equal(x_new[:, 1], reference[:, 1])  # one cell wide: every node is on a y-face
    free = ~bottom & ~ends
    np.testing.assert_array_equal(x_new[free][:, [0, 2]], proposed[free][:, [0, 2]])


def test_the_layer_alone_grows_and_is_the_stiff_part():
    case = WrinklingCase(ratio=3.0, waves=1.0, depth_waves=0.5)
    s = case.slab()
    sim, growth = simulation(case, s)
    for _ in range(200):
        sim.step()
    grown = growth.growth(sim.state.t)
    assert grown > 0
    extra = sim.state.extra
    layer = extra["cortical_fraction"] == 1.0
    assert layer.sum() == 6 * int(round(s.length * 4)) * 4  # 4 cells of the layer in every column
    # G = diag(1 + s, 1, 1) in the layer, I below
    np.testing.assert_array_equal(extra["growth_direction"][layer], np.tile([1.0, 0.0, 0.0], (layer.sum(), 1)))
    np.testing.assert_allclose(extra["growth_normal"][layer], 1 + grown, rtol=1e-15)
    assert (extra["growth_normal"][~layer] == 1.0).all() and (extra["growth_tangential"] == 1.0).all()
    added = extra["rest_node_volume"].sum() - s.volume.tet_volumes().sum()
    assert added == pytest.approx(grown * s.length * 0.25 * 1.0, rel=1e-3)  # the layer grew by s (the imperfection: 1e-4)
    assert np.isfinite(height_deviation(sim.state.position, s)).all()


def test_the_periodogram_finds_a_wavelength_between_the_fft_bins():
    x = np.arange(0, 40.0001, 0.25)
    assert dominant_wavelength(x, np.cos(2 * math.pi * x / 5.3), shortest=2.0) == pytest.approx(5.3, rel=0.01)
    noisy = np.sin(2 * math.pi * x / 9.1 + 0.4) + 0.2 * np.random.default_rng(0).standard_normal(len(x))
    assert dominant_wavelength(x, noisy, shortest=2.0) == pytest.approx(9.1, rel=0.03)


def test_creases_are_deep_narrow_troughs_and_wrinkles_are_not():
    x = np.linspace(0, 40, 161)
    assert crease_depth_ratio(np.cos(2 * math.pi * x / 6)) == pytest.approx(1.0, rel=0.01)
    cusps = -np.exp(-np.abs((x % 8) - 4) / 0.4)
    assert crease_depth_ratio(cusps - cusps.mean()) > 3.0


def test_the_centroid_is_the_mean_of_a_packet_of_modes():
    x = np.arange(0, 48.0001, 0.25)
    packet = np.cos(11 * math.pi * x / 48) + 0.9 * np.cos(13 * math.pi * x / 48)  # half-waves 11 and 13
    peak, centroid = spectral_wavelengths(x, packet, shortest=2.0)
    assert peak == pytest.approx(96 / 11, rel=0.04)  # pulled 2.6% toward mode 13 by its leakage
    assert centroid == pytest.approx(96 / 12, rel=0.03)  # between them, nearer the stronger


@pytest.fixture(scope="session")
def shared_folder(tmp_path_factory, testrun_uid):
    """A folder every worker of this test run sees (under pytest-xdist each worker's basetemp is inside it)."""
    base = tmp_path_factory.getbasetemp()
    folder = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / f"shared-{testrun_uid}"
    folder.mkdir(exist_ok=True)
    return folder


RATIOS = (3.0, 6.0)


@pytest.mark.slow
@pytest.mark.parametrize("ratio", RATIOS)
def test_wrinkles_of_two_modulus_ratios_follow_allens_law(ratio, shared_folder):
    """The issue's check on its two cheapest documented cases (ratios 3 and 6, 4 cells per t): the
    wavelength within 10% of Allen's, the onset strain within 15%, a wrinkle (not a crease), and the
    wavelength growing with the ratio as the law says.  One case a test, so that two workers run them side by
    side (about 65 s of CPU together, measured; ratio 6 is two thirds of it): the growth must be slow for the
    onset to be quasi-static (docs/volume_wrinkling.md).  Each case leaves its wavelength in a folder the
    workers share; the case that ends second (each writes before it looks) checks the ratio between them."""
    result = run_case(WrinklingCase(ratio=ratio, per_thickness=4))
    assert abs(result.wavelength_error) < 0.10  # measured: +4.6% (3), -2.6% (6)
    assert abs(result.onset_error) < 0.15  # measured: -3.4% (3), +3.0% (6)
    assert result.crease_ratio < 1.5  # measured: 1.05, 1.0 (a crease: 3.6)
    mine = shared_folder / f"wavelength_{ratio:g}.json"
    mine.with_suffix(".tmp").write_text(json.dumps(result.wavelength))
    mine.with_suffix(".tmp").replace(mine)
    found = {r: shared_folder / f"wavelength_{r:g}.json" for r in RATIOS}
    if all(path.exists() for path in found.values()):
        wavelength = {r: json.loads(path.read_text()) for r, path in found.items()}
        growth = wavelength[6.0] / wavelength[3.0]
        assert growth == pytest.approx(2.0 ** (1.0 / 3.0), rel=0.10)  # measured: 1.17 against 1.26
