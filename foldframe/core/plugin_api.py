"""What a plugin is: a name, a pydantic parameter model, declared state, and a few methods.

A force plugin is a thin Python class whose force is either a set of element terms
(:meth:`Force.element_terms`, run by the core in its fused passes, and by itself through a pass of
its own) or an :meth:`Force.add_force` calling one numba kernel that *adds* into ``state.force``
(the core zeroes it first).  A
constraint plugin restricts the move the integrator proposes, in place.  Both
are registered through the pluggy hooks in :mod:`foldframe.core.hookspecs` and found
through the ``foldframe`` entry-point group.

When each method runs within a step is said once, in :mod:`foldframe.core.stages`; each
integrator declares its order (``foldframe plugins`` prints it).  With the default integrator
(explicit ``newmark``, ``rest_update = "before-forces"``) one step is::

    integrator: propose the move         x_new from x, v, a
    constrain:  every constraint's restrict(state, x_old, x_new), in spec order
    integrator: take the move            state.position = x_new
    rest-update: every plugin's update(state, dt): the rest state of the new time, forces then
                constraints, in spec order on odd steps and reversed on even ones
    forces:     state.force zeroed, every force's add_force(state), in spec order, at the new
                positions and the new rest state
    integrator: accelerations and velocities from the forces

so ``update`` sees the new positions but the velocities of the predictor, and the forces of the
same step already see what it changed.  With ``rest_update = "after-step"`` (the paper's order)
``update`` runs after the whole step instead.

Declarations (``reads``, ``writes``, ``provides``, ``runs_after``) are checked when the
simulation is built (:mod:`foldframe.core.declarations`); the core allocates ``provides`` arrays.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from foldframe.core.fusion.standalone import add_own_force, update_own
from foldframe.core.variables import Variable

if TYPE_CHECKING:
    from collections.abc import Sequence

    from foldframe.core.fusion.terms import ElementTerm


class Params(BaseModel):
    """Base of every plugin's parameter model: unknown keys are errors; values are checked."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


def param(default: Any, units: str, description: str, **constraints: Any) -> Any:
    """A plugin parameter with units and a description (pydantic ``Field``).

    ``constraints`` are pydantic's (``gt=0``, ``ge=0``, ``le=1`` ...).  Units appear in
    ``foldframe plugins``, in the JSON schema and in the output's attrs.
    """
    return Field(default, description=description, json_schema_extra={"units": units}, **constraints)


def param_units(model: type[BaseModel], name: str) -> str:
    """The units declared for parameter ``name`` of ``model`` ("" when none)."""
    extra = model.model_fields[name].json_schema_extra
    return extra.get("units", "") if isinstance(extra, dict) else ""


@dataclass(frozen=True)
class MatrixBlocks:
    """A force's contribution to a symmetric (3 n_vertices)^2 matrix, in 3x3 blocks.

    Used by implicit integrators for the stiffness ``K = -dF/dx`` (force/mm) and the
    damping matrix ``C = -dF/dv`` (mass/time).  Two kinds of terms, both optional:

    pairs : (n_pairs, 2) int64, vertices ``(i, j)`` of two-body terms; with
    blocks : (n_pairs, 3, 3) float64, symmetric ``B_s``: the term adds ``B_s`` to the
        blocks ``(i, i)`` and ``(j, j)`` and ``-B_s`` to ``(i, j)`` and ``(j, i)`` (a spring's
        or a dashpot's Hessian);
    diagonal : (n_vertices,) float64 ``d_i``: adds ``d_i I_3`` to the block ``(i, i)``
        (absolute drag ``c m_i``);
    elements : (n_elements, k) int64, the vertices of k-body terms (a hinge's four, a
        triangle's three, one vertex's own 3x3 block with k = 1); with
    element_blocks : (n_elements, k, k, 3, 3) float64, the element's whole matrix: block
        ``[e, a, b]`` is added at ``(elements[e, a], elements[e, b])``; it must be symmetric,
        ``element_blocks[e, b, a] = element_blocks[e, a, b].T``.

    A plugin should return the same ``pairs`` (and ``elements``) array object every call (a surface
    array, or one made at setup): the core builds the sparsity pattern once per
    ``pairs`` object and only refills the numbers afterwards.
    """

    pairs: np.ndarray | None = None
    blocks: np.ndarray | None = None
    diagonal: np.ndarray | None = None
    elements: np.ndarray | None = None
    element_blocks: np.ndarray | None = None


class Plugin:
    """Common part of force and constraint plugins.

    Class attributes a plugin sets:
    name : the name used in specs ("elasticity")
    Params : its parameter model, a subclass of :class:`Params`
    reads, writes : names of the state variables it reads and writes (core ones from
        :data:`foldframe.core.variables.CORE_VARIABLES`, ``restricted``, or ones it or another
        plugin provides); a variable not declared ``shared`` may have one writer per run
    provides : arrays it keeps in ``state.extra``, with their declarations; the core allocates
        them (dims, dtype, fill) before ``setup``, which sets their initial values
    reports : scalar series it records at snapshots (:meth:`report`), with their declarations
        (dims ``("time",)``); they become variables of the output Dataset with those units
    runs_after : plugins that must be in the run and listed before this one (regional growth
        changes the growth rate logistic growth sets)
    """

    kind: ClassVar[str] = "plugin"
    name: ClassVar[str]
    Params: ClassVar[type[Params]] = Params
    reads: ClassVar[tuple[str, ...]] = ()
    writes: ClassVar[tuple[str, ...]] = ()
    provides: ClassVar[dict[str, Variable]] = {}
    reports: ClassVar[dict[str, Variable]] = {}
    runs_after: ClassVar[tuple[str, ...]] = ()

    def __init__(self, params: Params) -> None:
        self.params = params

    def setup(self, state: "State") -> None:  # noqa: F821
        """Called once before the first step: read the scene, set the initial values of the
        ``provides`` arrays (``state.extra[name]``, already allocated by the core), keep views."""

    def update(self, state: "State", dt: float) -> None:  # noqa: F821
        """Rest-state update by ``dt`` of model time (plasticity, growth, dynamic skull), in the
        ``rest-update`` stage (:mod:`foldframe.core.stages`: under the default integrator between
        the move and the force sum, so this step's forces see it). Default: nothing."""

    def restored(self, state: "State") -> None:  # noqa: F821
        """The state's arrays were just replaced in place (a checkpoint resumed, a rejected
        sub-step rolled back): rebuild whatever the plugin derives from them. Default: nothing."""

    def report(self, state: "State") -> dict[str, float]:  # noqa: F821
        """Scalars to record at snapshots, ``{name: value}`` (e.g. intracranial volume). Default: none."""
        return {}


class Force(Plugin):
    """A force plugin adds its force into ``state.force``.

    Optional, for the stability bound computed at the start of a run (docs/model.md,
    "Stability"): :meth:`add_stiffness` adds, per vertex, the Gershgorin row sum
    ``sum_j k_ij * max(1, |1 - r_ij / d_ij|)`` of its springs, and
    :meth:`add_damping` adds, per vertex, the damping rate its highest mode sees.
    """

    kind: ClassVar[str] = "force"

    def add_force(self, state: "State") -> None:  # noqa: F821
        """Add this force into ``state.force`` (n_vertices, 3), force units.  Default: the force's
        element terms run in a pass of their own (:mod:`foldframe.core.fusion.standalone`); a force
        without terms overrides this with its own kernel."""
        add_own_force(self, state)

    def update(self, state: "State", dt: float) -> None:  # noqa: F821
        """Rest-state update by ``dt`` (see :meth:`Plugin.update`).  Default: :meth:`fused_update`,
        then the element terms' updates in a pass of their own (nothing for a force without terms)."""
        update_own(self, state, dt)

    def element_terms(self, state: "State") -> "Sequence[ElementTerm]":  # noqa: F821
        """Optional: this force as per-element terms (:mod:`foldframe.core.fusion.terms`), asked once
        per state after setup.  The terms are the force: the core runs them in the fused pass of
        their element set with every other force's terms on it, and the inherited
        :meth:`add_force` and :meth:`update` run them in a pass of their own (for code that calls
        the plugin by itself: tests, the stability bound's finite differences, a simulation built
        with ``fuse = False``).  A force with terms writes no kernel of its own for the same
        physics.  Default: none."""
        return ()

    def fused_update(self, state: "State", dt: float) -> None:  # noqa: F821
        """The part of the rest-state update this force's terms do not do (per-face or per-vertex
        arrays, constants of the step that the terms' data carry, such as a plasticity fraction of
        ``dt``); the terms' ``update`` functions then run at the start of the next pass.  Called in
        place of :meth:`update` when the force is in the fused passes, and by the inherited
        :meth:`update` before its own pass.  Default: nothing."""

    def add_stiffness(self, state: "State", out: np.ndarray) -> None:  # noqa: F821
        """Add per-vertex stiffness row sums, (n_vertices,) float64, force/mm. Default: none."""

    def add_damping(self, state: "State", out: np.ndarray) -> None:  # noqa: F821
        """Add per-vertex coefficients of relative (neighbour-to-neighbour) damping,
        (n_vertices,) float64, mass/time: the damping force per unit velocity that the
        vertex's highest mode feels.  Such damping fades with the mode's stiffness.
        Default: none."""

    def add_absolute_damping(self, state: "State", out: np.ndarray) -> None:  # noqa: F821
        """Add per-vertex absolute damping rates, (n_vertices,) float64, 1/time: drag against
        the fixed frame, which damps every mode alike. Default: none."""

    def energy(self, state: "State") -> float | None:  # noqa: F821
        """Potential energy of this force at the current state, or None if it has none."""
        return None

    def stiffness_blocks(self, state: "State", psd: bool = False) -> MatrixBlocks | None:  # noqa: F821
        """Optional, for implicit integrators: the stiffness ``K = -dF/dx`` at the current state,
        force/mm, as symmetric :class:`MatrixBlocks`.  With ``psd = True`` a positive
        semi-definite approximation of it (springs drop their geometric stiffness in
        compression), which an integrator asks for when the exact one makes its matrix
        indefinite.  None (the default): the integrator treats this force explicitly (its force
        is in the right-hand side, its stiffness is not in the matrix)."""
        return None

    def damping_blocks(self, state: "State") -> MatrixBlocks | None:  # noqa: F821
        """Optional, for implicit integrators: the damping matrix ``C = -dF/dv`` at the current
        state, mass/time, as :class:`MatrixBlocks`.  None (the default): not in the matrix."""
        return None


class Constraint(Plugin):
    """A constraint plugin restricts the proposed move in place.

    :meth:`restrict` receives the positions before the step ``x_old`` (which satisfy
    every constraint) and the proposed ``x_new``, both (n_vertices, 3) float64 mm.
    It changes rows of ``x_new`` so that the constraint holds, sets
    ``state.restricted[i] = True`` for every vertex it changed, and returns how many
    it changed.  It must never make ``x_new`` violate a constraint that ran before
    it in a way it cannot see; the guarantee that holds in the end is checked by
    :mod:`foldframe.geometry.intersections` in the tests.  The core then sets the velocity
    of restricted vertices to ``(x_taken - x_old) / dt``, so velocities are
    consistent with the positions actually taken.
    If no safe position exists it raises :class:`~foldframe.errors.ConstraintError`.
    """

    kind: ClassVar[str] = "constraint"

    def restrict(self, state: "State", x_old: np.ndarray, x_new: np.ndarray) -> int:  # noqa: F821
        raise NotImplementedError

    def check(self, state: "State", positions: np.ndarray) -> str | None:  # noqa: F821
        """A one-line description of a violation at ``positions``, or None. Used at setup."""
        return None
