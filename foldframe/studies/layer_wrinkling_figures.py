"""Figures of the layer-on-substrate study (:mod:`foldframe.studies.layer_wrinkling`): the wrinkled top
surfaces, the wavelength and onset strain against Allen's law, and a cross-section of the slab (a
wrinkle beside the equal-moduli crease).  Inputs are plain arrays, so saved runs can be drawn again."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from foldframe.studies.layer_wrinkling import allen_onset_strain, allen_wavelength


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def profiles_figure(rows: Sequence[tuple[str, np.ndarray, np.ndarray]], path: Path) -> None:
    """The top surface's height deviation ``w(x)`` (t) of each ``(label, x, w)``, stacked, to ``path`` (PNG)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 1.2 + 1.1 * len(rows)))
    for k, (label, x, w) in enumerate(rows):
        offset = -1.2 * k
        ax.plot(x, w + offset, lw=1.2)
        ax.text(x[-1] * 1.01, offset, label, va="center", fontsize=9)
    ax.set_xlabel("x / t (reference)")
    ax.set_ylabel("height deviation / t (stacked)")
    ax.set_yticks([])
    ax.set_title("Top surface of the grown slab at the measurement (RMS deviation 0.1 t; crease: 0.3 t)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def law_figure(measured: dict[str, Sequence[tuple[float, float, float]]], path: Path) -> None:
    """Wavelength and onset strain against the modulus ratio: ``measured[label]`` rows of
    ``(ratio, wavelength, onset strain)`` (t), with Allen's law; to ``path`` (PNG)."""
    plt = _pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2))
    ratios = np.geomspace(2.5, 40, 100)
    left.plot(ratios, [allen_wavelength(r) for r in ratios], "k-", label="Allen")
    left.fill_between(ratios, [0.9 * allen_wavelength(r) for r in ratios], [1.1 * allen_wavelength(r) for r in ratios],
                      color="0.9", label="Allen +-10%")
    right.plot(ratios, [allen_onset_strain(r) for r in ratios], "k-", label="Allen")
    right.fill_between(ratios, [0.85 * allen_onset_strain(r) for r in ratios],
                       [1.15 * allen_onset_strain(r) for r in ratios], color="0.9", label="Allen +-15%")
    for (label, rows), marker in zip(measured.items(), "os^Dv<>ph"):
        rows = np.array(rows, dtype=float)
        left.plot(rows[:, 0], rows[:, 1], marker, mfc="none", ms=8, label=label)
        right.plot(rows[:, 0], rows[:, 2], marker, mfc="none", ms=8, label=label)
    for ax, name in ((left, "wavelength / t"), (right, "onset strain s / (1 + s)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.minorticks_off()
        ax.set_xticks([3, 6, 10, 20, 30], ["3", "6", "10", "20", "30"])
        ax.set_xlabel("mu_c / mu_s")
        ax.set_ylabel(name)
        ax.legend(fontsize=8)
    left.set_yticks([5, 6, 8, 10, 12, 15], ["5", "6", "8", "10", "12", "15"])
    right.set_yticks([0.04, 0.06, 0.1, 0.15, 0.2, 0.3], ["0.04", "0.06", "0.1", "0.15", "0.2", "0.3"])
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def section_figure(sections: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray]], path: Path,
                   depth: float = 3.0, width: float = 25.0) -> None:
    """Cross-sections of slabs: each ``(label, nodes, positions, faces)`` (reference and current node
    positions (n, 3), the boundary triangles (m, 3)), the triangles of its ``y = 0`` face within ``depth``
    below the top and ``width`` along x drawn at their current (x, z), the layer shaded; to ``path`` (PNG)."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(sections), 1, figsize=(10, 2.2 * len(sections)), squeeze=False)
    for ax, (label, nodes, positions, faces) in zip(axes[:, 0], sections):
        front = faces[(np.abs(nodes[faces, 1]) < 1e-9).all(axis=1)]
        centre = nodes[front].mean(axis=1)
        front, centre = front[(centre[:, 2] > -depth) & (centre[:, 0] < width)], centre[(centre[:, 2] > -depth)
                                                                                        & (centre[:, 0] < width)]
        layer = (centre[:, 2] > -1.0).astype(float)
        ax.tripcolor(positions[:, 0], positions[:, 2], front, facecolors=layer, cmap="Oranges", vmin=-0.3, vmax=1.3,
                     edgecolors="0.4", linewidth=0.2)
        ax.set_aspect("equal")
        ax.set_xlim(0, width)
        ax.set_ylim(-depth, positions[:, 2].max() + 0.2)
        ax.set_title(label, fontsize=10)
        ax.set_ylabel("z / t")
    axes[-1, 0].set_xlabel("x / t")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
