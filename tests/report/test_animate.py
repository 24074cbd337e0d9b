"""Animations: one frame per snapshot, runs side by side, as GIF or MP4."""
from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest
from folding_data import folding_runs

from foldframe.errors import FoldframeError
from foldframe.report.animate import animate


@pytest.fixture(scope="module")
def runs():
    return folding_runs(subdivisions=2, n_times=4)


def test_gif_has_a_frame_per_snapshot_and_the_folds_change_it(runs, tmp_path):
    frames = iio.imread(animate(runs, tmp_path / "skull.gif", progress=False), index=None)
    assert frames.shape[0] == 4
    assert frames.shape[2] > 2 * frames.shape[1]                       # three panels side by side
    assert np.abs(frames[-1].astype(float) - frames[0]).mean() > 1.0


def test_mp4_is_written_with_imageio_ffmpeg(runs, tmp_path):
    path = animate(runs, tmp_path / "skull.mp4", fps=2, progress=False)
    import imageio.v2 as iio2

    with iio2.get_reader(path, format="FFMPEG") as reader:
        assert reader.count_frames() == 4
        assert reader.get_meta_data()["fps"] == pytest.approx(2)


def test_unknown_suffix_is_a_user_error(runs, tmp_path):
    with pytest.raises(FoldframeError, match=r"\.gif or \.mp4"):
        animate(runs, tmp_path / "skull.avi", progress=False)
