"""A seeded smooth random field in space, evaluated at vertex positions: mesh-independent noise.

The field is a sum of random plane waves (random Fourier features of a Gaussian covariance):
``f(x) = sqrt(2 / n) sum_j cos(k_j . x + phi_j)`` with wave vectors ``k_j ~ N(0, I / ell^2)`` and
phases ``phi_j ~ U(0, 2 pi)``, drawn from the seed alone.  Its covariance tends to
``exp(-|x - y|^2 / (2 ell^2))`` (unit variance) as ``n`` grows, so the correlation length is
``ell`` mm whatever mesh samples it: the same seed gives the same field in mm at every resolution,
and its curvature content does not grow with subdivision as independent per-vertex noise does.
Written here because numpy/scipy have no random field sampler; the plane-wave sum costs
``O(n_points n_waves)`` once per run.
"""
from __future__ import annotations

import numpy as np

N_WAVES = 512


def smooth_field(points: np.ndarray, length: float, seed: int, n_waves: int = N_WAVES) -> np.ndarray:
    """Unit-variance smooth random field of correlation length ``length`` mm at ``points``.

    ``points`` (n, 3) float64 mm; returns (n,) float64, dimensionless (mean 0, variance 1 over
    the ensemble of seeds).  The waves depend only on ``seed``, ``length`` and ``n_waves``.
    """
    if length <= 0:
        raise ValueError(f"length = {length}: expected a correlation length > 0 mm")
    rng = np.random.default_rng([seed, 0x5EED])
    k = rng.normal(0.0, 1.0 / length, size=(n_waves, 3))
    phase = rng.uniform(0.0, 2.0 * np.pi, size=n_waves)
    points = np.ascontiguousarray(points, dtype=np.float64)
    out = np.empty(len(points))
    chunk = max(1, 4_000_000 // n_waves)
    for start in range(0, len(points), chunk):
        p = points[start:start + chunk]
        out[start:start + chunk] = np.cos(p @ k.T + phase).sum(axis=1)
    return out * np.sqrt(2.0 / n_waves)
