"""Springs between vertex pairs with plastic rest lengths: elasticity and bending, defined once.

:class:`SpringForce` is the whole plugin; ``elasticity`` (edges, ``Kc``, ``tau_ce``) and
``bending`` (hinges, ``Kb``, ``tau_cb``) are its two parameterisations (:func:`spring_force`).
Its force and plasticity are one element term of the pass over its pairs
(:func:`spring_term_force`, :func:`spring_term_update`); the kernels here compute what a term does
not: the energy, the stiffness rows and the Hessian blocks.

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
(n_springs, 2) int64, ``rest`` (n_springs,) float64 mm, and add into (or write) their output.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from numba import njit

from foldframe.plugin import ElementTerm, Force, InstabilityError, MatrixBlocks, Params, PluginError, Variable, param
from foldframe.geometry.pair_offsets import pair_offset
from pydantic import create_model

if TYPE_CHECKING:
    from foldframe.core.state import State

LENGTH_GUARD = 1e-12
"""Relative length below which a spring is treated as degenerate (see the module docstring)."""

SpringForm = Literal["length", "strain"]
PlasticityUpdate = Literal["exponential", "euler"]
PlasticityLength = Literal["step-average", "end"]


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


@njit(cache=True, inline="always")
def spring_term_force(e: int, i: int, j: int, d: float, rate: float, data: tuple) -> float:
    """Element term (pair kind, :class:`foldframe.plugin.ElementTerm`): the spring's ``-k (d - r)``,
    0 for a degenerate spring.  ``data``: :meth:`SpringForce.term_data`."""
    rest, k, strain_form, alpha, last_length, average = data
    r = rest[e]
    if d <= LENGTH_GUARD * r:
        return 0.0
    return -k * (d - r)


@njit(cache=True, inline="always")
def strain_spring_term_force(e: int, i: int, j: int, d: float, rate: float, data: tuple) -> float:
    """:func:`spring_term_force` in the strain form, ``-k (d - r) / r`` (a function of its own: a
    select between the two forms computed the division for every spring, 15% of the pass)."""
    rest, k, strain_form, alpha, last_length, average = data
    r = rest[e]
    if d <= LENGTH_GUARD * r:
        return 0.0
    return -k * (d - r) / r


@njit(cache=True, inline="always")
def spring_term_update(e: int, i: int, j: int, d: float, data: tuple) -> None:
    """Element term: plasticity of one spring, ``rest += alpha (target - rest)`` (mm), ``target`` the
    mean of its length at the last update (``last_length``) and now when ``average`` (trapezoidal:
    second order in dt), else its length now; ``last_length`` then holds the length now."""
    rest, k, strain_form, alpha, last_length, average = data
    target = 0.5 * (d + last_length[e]) if average else d
    relaxed = rest[e] + alpha * (target - rest[e])
    last_length[e] = d
    rest[e] = relaxed  # stored last: a term after this one reads it straight back (no wait on memory)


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


def spring_params(model: str, module: str, constant: str, default: float, tau: str, springs: str,
                  rest: str) -> type[Params]:
    """The parameter model ``module.model`` of a :class:`SpringForce`: its spring constant
    ``constant`` (``default``), its relaxation time ``tau`` and the three choices every spring force
    shares; ``springs`` and ``rest`` name its springs and their rest lengths in the descriptions."""
    return create_model(
        model, __base__=Params, __module__=module,
        **{constant: (float, param(default, "force/mm", f"{springs} spring constant (force in the strain form)", ge=0)),
           tau: (float, param(1000.0, "time", f"relaxation time of the {springs} {rest} (inf: no plasticity)",
                              gt=0)),
           "form": (SpringForm, param("length", "", f"'length': force {constant} (d - r); 'strain': force "
                                      f"{constant} (d - r) / r")),
           "plasticity_update": (PlasticityUpdate, param(
               "exponential", "", "'exponential': exact r += (1 - exp(-dt/tau)) (d - r); "
               "'euler': r += dt/tau (d - r), refused for dt > tau")),
           "plasticity_lengths": (PlasticityLength, param(
               "step-average", "", "length the rest length relaxes towards over a step: 'step-average' of its "
               "start and end (second order in dt) or 'end' (the paper's, first order)"))})


class SpringForce(Force):
    """A force made of linear springs with plastic rest lengths, one spring per row of a pair array.

    Subclasses name the element set of their pairs (``pairs_name``: ``"edges"``, ``"hinges"``), the
    :class:`~foldframe.core.state.State` array of rest lengths (``rest_name``), and their
    parameters (:func:`spring_params`) holding the spring constant (``constant_name``) and the
    plasticity's relaxation time (``tau_name``); ``reads``, ``writes`` and ``provides`` follow.
    The force and the plasticity are one element term; the rest are single kernel calls.
    """

    pairs_name: ClassVar[str]
    rest_name: ClassVar[str]
    constant_name: ClassVar[str]
    tau_name: ClassVar[str]

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        cls.reads = ("position", cls.rest_name)
        cls.writes = ("force", cls.rest_name)
        what = "edge lengths" if cls.pairs_name == "edges" else "hinge distances"
        cls.provides = {f"{cls.name}_last_length": Variable(
            ("edge",), "mm", f"{what} at the last plasticity update: the start of the next step's average")}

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
        self._alpha, self._alpha_key = 0.0, None
        force = strain_spring_term_force if self.strain_form else spring_term_force
        return [ElementTerm(self.pairs_name, self.term_data, force, spring_term_update)]

    def term_data(self) -> tuple:
        """``(rest, k, strain_form, alpha, last_length, average)`` for the term's functions."""
        return (self._rest, self.spring_constant, self.strain_form, self._alpha, self._last_length,
                self.params.plasticity_lengths == "step-average")

    _alpha_key: tuple | None = None  # (dt, tau, update) self._alpha was computed for

    def fused_update(self, state: State, dt: float) -> None:
        """This step's plasticity fraction, for the term's update in the coming pass (computed again
        only when ``dt`` or the parameters change)."""
        key = (dt, self.relaxation_time, self.params.plasticity_update)
        if key != self._alpha_key:
            self._alpha = plasticity_fraction(dt, key[1], key[2], f"{self.name}.{self.tau_name}")
            self._alpha_key = key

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


def spring_force(cls_name: str, module: str, name: str, pairs: str, rest: str, constant: str, default: float,
                 tau: str, doc: str) -> type[SpringForce]:
    """The :class:`SpringForce` plugin ``module.cls_name`` named ``name`` in specs: springs on the
    element set ``pairs`` (``"edges"``, ``"hinges"``) with the rest lengths ``State.<rest>``, the
    spring constant parameter ``constant`` (``default``) and the relaxation time ``tau``; ``doc`` is
    its docstring (its first line is what ``foldframe plugins`` shows)."""
    springs, lengths = ("edge", "rest lengths") if pairs == "edges" else ("hinge", "rest distances")
    params = spring_params(f"{cls_name}Params", module, constant, default, tau, springs, lengths)
    return type(cls_name, (SpringForce,), {
        "__module__": module, "__doc__": doc, "name": name, "Params": params, "pairs_name": pairs,
        "rest_name": rest, "constant_name": constant, "tau_name": tau})
