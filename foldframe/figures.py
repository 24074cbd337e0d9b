"""Figures, made headless with matplotlib (Agg): surface renders and the paper's plots.

Surfaces are drawn by projecting the triangles onto the view plane and painting
them back to front with a 2D ``PolyCollection`` (flat-shaded by the light
direction, coloured by a per-vertex value).  That is far faster than
``mplot3d``'s ``plot_trisurf`` on 20k triangles and looks the same for a closed
surface seen from outside; we wrote it ourselves for that reason.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

# view name -> (right, up) world axes of the image; the viewer looks along right x up
VIEWS = {
    "sagittal": (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])),   # from the left: anterior to the right
    "sagittal-left": (np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])),
    "axial": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])),      # from above
    "coronal": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])),
}
PAPER_CURVATURE_RANGE = (-0.6, 0.8)  # the paper's colour bar for mean curvature, 1/mm


def _matplotlib():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return matplotlib, plt


def draw_surface(ax, positions: np.ndarray, faces: np.ndarray, values: np.ndarray | None = None,
                 view: str = "sagittal", vmin: float = PAPER_CURVATURE_RANGE[0],
                 vmax: float = PAPER_CURVATURE_RANGE[1], cmap: str = "jet"):
    """Paint a surface into a matplotlib Axes; returns the ScalarMappable for a colour bar.

    positions : (n_vertices, 3) mm; faces : (n_faces, 3); values : (n_vertices,) per-vertex
    colour values (e.g. mean curvature, 1/mm) or None for plain grey.
    """
    matplotlib, _ = _matplotlib()
    from matplotlib.collections import PolyCollection

    right, up = VIEWS[view]
    toward_viewer = np.cross(right, up)
    tri = positions[faces]                                   # (F, 3, 3)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    facing = normals @ toward_viewer
    keep = facing > 0
    depth = (tri[keep].mean(axis=1) @ toward_viewer)
    order = np.argsort(depth)
    kept = np.flatnonzero(keep)[order]
    xy = np.stack([tri[kept] @ right, tri[kept] @ up], axis=-1)
    light = 0.35 + 0.65 * np.clip(facing[kept], 0.0, 1.0)
    norm = matplotlib.colors.Normalize(vmin=vmin, vmax=vmax)
    cm = matplotlib.colormaps[cmap]
    if values is None:
        rgb = np.full((len(kept), 3), 0.8)
    else:
        rgb = cm(norm(values[faces[kept]].mean(axis=1)))[:, :3]
    colors = np.clip(rgb * light[:, None], 0, 1)
    ax.add_collection(PolyCollection(xy, facecolors=colors, edgecolors="none", antialiased=False))
    ax.set_xlim(xy[..., 0].min() - 1, xy[..., 0].max() + 1)
    ax.set_ylim(xy[..., 1].min() - 1, xy[..., 1].max() + 1)
    ax.set_aspect("equal")
    ax.axis("off")
    return matplotlib.cm.ScalarMappable(norm=norm, cmap=cm)


def render_surface(path: str | Path, positions: np.ndarray, faces: np.ndarray,
                   values: np.ndarray | None = None, view: str = "sagittal", title: str = "",
                   colorbar_label: str = "mean curvature (1/mm)") -> Path:
    """Write a PNG of one surface, coloured by ``values`` in the paper's range (-0.6..0.8)."""
    _, plt = _matplotlib()
    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=120)
    mappable = draw_surface(ax, positions, faces, values, view)
    if values is not None:
        fig.colorbar(mappable, ax=ax, shrink=0.7, label=colorbar_label)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
