"""Runs shaped like the skull hypothesis' results, made here (no simulation), for the report tests."""
from __future__ import annotations

import numpy as np
import xarray as xr

SKULL_MODES = ("static", "none", "dynamic")


def folding_runs(subdivisions: int = 3, n_times: int = 21, t_end: float = 200.0,
                 amplitudes: tuple[float, ...] = (1.0, 0.0, 0.5)) -> xr.Dataset:
    """Runs along ``run`` shaped like ``open_runs`` of the skull hypothesis: a sphere of radius 30 mm
    whose surface ripples (folds) grow in time by each run's amplitude; mean curvature follows them."""
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=30.0)
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    unit = vertices / np.linalg.norm(vertices, axis=1, keepdims=True)
    pattern = np.sin(6 * np.arctan2(unit[:, 1], unit[:, 0])) * np.sin(5 * np.arccos(unit[:, 2]))
    times = np.linspace(0.0, t_end, n_times)
    growth = times / t_end
    amplitude = np.asarray(amplitudes)[:, None, None]                                # (R, 1, 1)
    radius = 30.0 * (1 + 0.2 * growth)[None, :, None] * (1 + 0.06 * amplitude * growth[None, :, None] * pattern)
    position = radius[..., None] * unit                                            # (R, T, V, 3)
    curvature = 1 / radius - 0.5 * amplitude * growth[None, :, None] * pattern     # (R, T, V) 1/mm
    gi = 1 + 0.1 * amplitude[:, :, 0] * growth[None, :] ** 2
    n = len(amplitudes)
    modes = [SKULL_MODES[i % 3] for i in range(n)]
    columns = {} if n <= 3 else {"column": ("run", [i // 3 for i in range(n)])}  # Table 1's 7 columns x 3 modes
    names = [f"skull_mode={m}" + (f",column={i // 3}" if columns else "") for i, m in enumerate(modes)]
    ds = xr.Dataset(
        {"position": (("run", "time", "vertex", "xyz"), position),
         "mean_curvature": (("run", "time", "vertex"), curvature, {"units": "1/mm"}),
         "faces": (("face", "corner"), faces),
         "gyrification_index": (("run", "time"), gi),
         "area": (("run", "time"), 4 * np.pi * (30.0 * (1 + 0.2 * growth[None, :])) ** 2 * gi),
         "mean_abs_gaussian_curvature": (("run", "time"), np.abs(curvature).mean(axis=2) ** 2)},
        coords={"run": names, "skull_mode": ("run", modes), **columns,
                "status": ("run", ["complete"] * n), "time": times, "xyz": ["x", "y", "z"]},
        attrs={"title": "skull-constraint"})
    return ds.set_xindex("skull_mode")
