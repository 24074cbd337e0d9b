"""Springs between vertex pairs: the numba kernels that elasticity and bending share.

A spring ``s`` joins vertices ``pairs[s, 0] = i`` and ``pairs[s, 1] = j`` with rest
length ``rest[s] = r`` (mm).  With ``d = |x_i - x_j|`` and ``u = (x_i - x_j) / d``:

* length form (docs/model.md eq. 1 and 3): ``f_i += -k (d - r) u``, ``f_j -= the same``;
  energy ``k (d - r)^2 / 2``; ``k`` in force/mm;
* strain form: ``f_i += -k (d - r) / r u``; energy ``k (d - r)^2 / (2 r)``; ``k`` in force
  (a spring's stiffness is then ``k / r``, so short and long springs carry the same
  stress at the same strain).

Plasticity (eq. 2 and 4), ``dr/dt = (d - r) / tau`` at fixed ``d`` over one step, is
``r += alpha (d - r)`` with

* ``alpha = 1 - exp(-dt / tau)`` ("exponential", the default): the exact solution over
  the step; ``0 < alpha < 1`` for every ``dt``, so ``r`` never overshoots ``d``;
* ``alpha = dt / tau`` ("euler"): docs/model.md's forward-Euler reading, which overshoots
  ``d`` when ``dt / tau > 1`` and is refused there (:class:`InstabilityError`).

A spring whose length falls to ``d <= LENGTH_GUARD * r`` has no defined direction: it
gets no force (the pair's momentum stays conserved) and its stiffness is evaluated at
``d = LENGTH_GUARD * r``, which is huge and makes the stability bound refuse the step.

All kernels take plain contiguous arrays: ``x`` (n_vertices, 3) float64 mm, ``pairs``
(n_springs, 2) int64, ``rest`` (n_springs,) float64 mm, and add into their output.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from numba import njit

from foldframe.plugin import ElementTerm, Force, InstabilityError, MatrixBlocks, PluginError
from foldframe.geometry.pair_offsets import pair_offset

if TYPE_CHECKING:
    from foldframe.core.state import State

LENGTH_GUARD = 1e-12
"""Relative length below which a spring is treated as degenerate (see the module docstring)."""

SpringForm = Literal["length", "strain"]
PlasticityUpdate = Literal["exponential", "euler"]
PlasticityLength = Literal["step-average", "end"]


@njit(cache=True)
def add_spring_forces(x: np.ndarray, pairs: np.ndarray, rest: np.ndarray, k: float, strain_form: bool,
                      f: np.ndarray) -> None:
    """Add the forces of every spring to ``f`` (n_vertices, 3), in force units.

    ``k`` (float): force/mm in the length form, force in the strain form;
    ``strain_form`` (bool): divide the stretch by the rest length.
    """
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        r = rest[s]
        dx, dy, dz, d = pair_offset(x, i, j)
        if d <= LENGTH_GUARD * r:
            continue
        tension = k * (d - r)
        if strain_form:
            tension /= r
        scale = tension / d
        fx = scale * dx
        fy = scale * dy
        fz = scale * dz
        f[i, 0] -= fx
        f[i, 1] -= fy
        f[i, 2] -= fz
        f[j, 0] += fx
        f[j, 1] += fy
        f[j, 2] += fz


@njit(cache=True)
def relax_rest_lengths(x: np.ndarray, pairs: np.ndarray, rest: np.ndarray, alpha: float,
                       last_length: np.ndarray, average: bool) -> None:
    """Plasticity: ``rest += alpha (d - rest)`` for every spring, in place (mm).

    ``alpha`` (dimensionless, 0..1) is the fraction of the gap closed in one step.  With
    ``average``, ``d`` is the mean of the length at the start of the step (``last_length``)
    and now (trapezoidal: second order in dt), else the length now (first order); either way
    ``last_length`` (n_springs,) mm then holds the length now.
    """
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        dx, dy, dz, d = pair_offset(x, i, j)
        target = 0.5 * (d + last_length[s]) if average else d
        rest[s] += alpha * (target - rest[s])
        last_length[s] = d


@njit(cache=True)
def add_spring_stiffness(x: np.ndarray, pairs: np.ndarray, rest: np.ndarray, k: float, strain_form: bool,
                         out: np.ndarray) -> None:
    """Add each spring's Gershgorin weight ``k_s max(1, |1 - r/d|)`` to both its ends.

    ``out`` (n_vertices,) float64, force/mm.  ``k_s = k`` (length form) or ``k / r``
    (strain form).  The spring's Hessian block is ``k_s [u u^T + (1 - r/d)(I - u u^T)]``,
    whose 2-norm is that weight; the core turns row sums into ``w_max^2 <= max 2 out/m``.
    """
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        r = rest[s]
        dx, dy, dz, d = pair_offset(x, i, j)
        d = max(d, LENGTH_GUARD * r)
        ks = k / r if strain_form else k
        weight = ks * max(1.0, abs(1.0 - r / d))
        out[i] += weight
        out[j] += weight


@njit(cache=True)
def spring_hessian_blocks(x: np.ndarray, pairs: np.ndarray, rest: np.ndarray, k: float, strain_form: bool,
                          out: np.ndarray, clamp: bool) -> None:
    """Write each spring's Hessian block into ``out`` (with ``clamp``: positive semi-definite).

    ``out`` (n_springs, 3, 3) float64, force/mm:
    ``B_s = k_s [u u^T + (1 - r/d) (I - u u^T)]`` with ``k_s = k`` (length form) or
    ``k / r`` (strain form): the exact Hessian of the spring's energy.  Its geometric part
    ``1 - r/d`` is negative for a compressed spring (``d < r``), which can make an implicit
    integrator's matrix indefinite; ``clamp`` sets it to ``max(0, 1 - r/d)``, which keeps
    every block, and so the assembled stiffness, positive semi-definite (the force stays
    exact, only its linearisation is approximate in compression).  A degenerate spring
    (``d <= LENGTH_GUARD r``, no force, no direction) gets a zero block.
    """
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        r = rest[s]
        dx, dy, dz, d = pair_offset(x, i, j)
        if d <= LENGTH_GUARD * r:
            for a in range(3):
                for b in range(3):
                    out[s, a, b] = 0.0
            continue
        ks = k / r if strain_form else k
        g = 1.0 - r / d
        if clamp and g < 0.0:
            g = 0.0
        u0 = dx / d
        u1 = dy / d
        u2 = dz / d
        axial = ks * (1.0 - g)
        geometric = ks * g
        out[s, 0, 0] = geometric + axial * u0 * u0
        out[s, 1, 1] = geometric + axial * u1 * u1
        out[s, 2, 2] = geometric + axial * u2 * u2
        out[s, 0, 1] = out[s, 1, 0] = axial * u0 * u1
        out[s, 0, 2] = out[s, 2, 0] = axial * u0 * u2
        out[s, 1, 2] = out[s, 2, 1] = axial * u1 * u2


@njit(cache=True)
def spring_energy(x: np.ndarray, pairs: np.ndarray, rest: np.ndarray, k: float, strain_form: bool) -> float:
    """Elastic energy of all springs (force*mm): sum of ``k (d - r)^2 / 2`` (``/ r`` in the strain form)."""
    total = 0.0
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        r = rest[s]
        stretch = pair_offset(x, i, j)[3] - r
        e = 0.5 * k * stretch * stretch
        if strain_form:
            e /= r
        total += e
    return total


@njit(cache=True)
def spring_term_force(e: int, i: int, j: int, d: float, rate: float, data: tuple) -> float:
    """Element term (pair kind, :mod:`foldframe.core.element_terms`): the spring's ``-k (d - r)``
    (``/ r`` in the strain form), 0 for a degenerate spring.  ``data``: :meth:`SpringForce.term_data`."""
    rest, k, strain_form, alpha, last_length, average = data
    r = rest[e]
    if d <= LENGTH_GUARD * r:
        return 0.0
    q = -k * (d - r)
    return q / r if strain_form else q


@njit(cache=True)
def spring_term_update(e: int, i: int, j: int, d: float, data: tuple) -> None:
    """Element term: plasticity of one spring, as :func:`relax_rest_lengths` does for all."""
    rest, k, strain_form, alpha, last_length, average = data
    target = 0.5 * (d + last_length[e]) if average else d
    rest[e] += alpha * (target - rest[e])
    last_length[e] = d


def plasticity_fraction(dt: float, tau: float, update: PlasticityUpdate, who: str) -> float:
    """The fraction ``alpha`` of the gap ``d - r`` that plasticity closes in a step of ``dt``.

    ``dt`` and ``tau`` in model time; ``tau = inf`` gives 0 (no plasticity).  ``who`` names
    the plugin and parameter in the error raised for ``update = "euler"`` with ``dt > tau``.
    """
    if update == "exponential":
        return float(-math.expm1(-dt / tau))
    if dt > tau:
        raise InstabilityError(
            f"{who}: plasticity_update = 'euler' overshoots for dt / tau > 1 "
            f"(dt = {dt:g}, tau = {tau:g}); use dt <= {tau:g} or plasticity_update = 'exponential'")
    return dt / tau


class SpringForce(Force):
    """A force made of linear springs with plastic rest lengths, one spring per row of a pair array.

    Subclasses name the :class:`~foldframe.core.surface.Surface` array of vertex pairs
    (``pairs_name``), the :class:`~foldframe.core.state.State` array of rest lengths
    (``rest_name``), and their parameters holding the spring constant (``constant_name``)
    and the plasticity's relaxation time (``tau_name``); their params must also have
    ``form`` and ``plasticity_update``.  Each method is one kernel call.
    """

    pairs_name: ClassVar[str]
    rest_name: ClassVar[str]
    constant_name: ClassVar[str]
    tau_name: ClassVar[str]

    @property
    def spring_constant(self) -> float:
        """``k``: force/mm in the length form, force in the strain form."""
        return float(getattr(self.params, self.constant_name))

    @property
    def relaxation_time(self) -> float:
        """``tau`` of the plasticity, model time."""
        return float(getattr(self.params, self.tau_name))

    @property
    def strain_form(self) -> bool:
        return self.params.form == "strain"

    def _arrays(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        return getattr(state.surface, self.pairs_name), getattr(state, self.rest_name)

    def setup(self, state: State) -> None:
        rest = getattr(state, self.rest_name)
        bad = np.flatnonzero(~(np.isfinite(rest) & (rest > 0)))
        if bad.size:
            raise PluginError(f"{self.name}: {self.rest_name}[{bad[0]}] = {float(rest[bad[0]])!r}, "
                              f"expected a finite length > 0 mm ({bad.size} such springs)")
        pairs = getattr(state.surface, self.pairs_name)
        x = state.position
        self._last_length = state.extra[self.last_length_name]
        self._last_length[:] = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)

    @property
    def last_length_name(self) -> str:
        """The ``state.extra`` array of the springs' lengths at the last plasticity update, mm."""
        return f"{self.name}_last_length"

    def element_terms(self, state: State) -> list[ElementTerm]:
        """The springs as one term of the pass over their pairs: force and plasticity."""
        self._rest = getattr(state, self.rest_name)
        self._alpha = 0.0
        return [ElementTerm(self.pairs_name, self.term_data, spring_term_force, spring_term_update)]

    def term_data(self) -> tuple:
        """``(rest, k, strain_form, alpha, last_length, average)`` for the term's functions."""
        return (self._rest, self.spring_constant, self.strain_form, self._alpha, self._last_length,
                self.params.plasticity_lengths == "step-average")

    def fused_update(self, state: State, dt: float) -> None:
        self._alpha = plasticity_fraction(dt, self.relaxation_time, self.params.plasticity_update,
                                          f"{self.name}.{self.tau_name}")

    def add_force(self, state: State) -> None:
        pairs, rest = self._arrays(state)
        add_spring_forces(state.position, pairs, rest, self.spring_constant, self.strain_form, state.force)

    def update(self, state: State, dt: float) -> None:
        alpha = plasticity_fraction(dt, self.relaxation_time, self.params.plasticity_update,
                                    f"{self.name}.{self.tau_name}")
        pairs, rest = self._arrays(state)
        relax_rest_lengths(state.position, pairs, rest, alpha, self._last_length,
                           self.params.plasticity_lengths == "step-average")

    def add_stiffness(self, state: State, out: np.ndarray) -> None:
        pairs, rest = self._arrays(state)
        add_spring_stiffness(state.position, pairs, rest, self.spring_constant, self.strain_form, out)

    def energy(self, state: State) -> float:
        pairs, rest = self._arrays(state)
        return float(spring_energy(state.position, pairs, rest, self.spring_constant, self.strain_form))

    _hessian: np.ndarray | None = None  # (n_springs, 3, 3) buffer, allocated on first use

    def stiffness_blocks(self, state: State, psd: bool = False) -> MatrixBlocks:
        """The springs' Hessian blocks; ``psd``: the geometric part of compressed springs clamped at 0
        (see :func:`spring_hessian_blocks`)."""
        pairs, rest = self._arrays(state)
        if self._hessian is None or self._hessian.shape[0] != pairs.shape[0]:
            self._hessian = np.zeros((pairs.shape[0], 3, 3))
        spring_hessian_blocks(state.position, pairs, rest, self.spring_constant, self.strain_form, self._hessian, psd)
        return MatrixBlocks(pairs=pairs, blocks=self._hessian)
