"""The layer-on-substrate law on the volumetric model: a stiff layer grown tangentially on a thick substrate.

A quasi-2D slab (issue 20, "What it must show": the physics): length ``L`` along x, one cell wide along
y, depth ``D`` along z (the top face ``z = 0`` free), cut into Kuhn cubes of six tets, the cells
``h = t / per_thickness`` along x and y, the same along z through the layer and a little below, then
growing geometrically with depth.  The top ``t`` is the layer (cortical fraction 1: shear modulus
``mu_c``), the rest the substrate (fraction 0: ``mu_s``), both `neo-hookean` with one bulk modulus
``K = bulk_ratio * mu_c``.  Boundary conditions (:class:`SlabBoundary`, a study-only constraint): the
bottom clamped, the x-ends and the y-faces sliding (their normal displacement zero), so the slab is in
plane strain and the layer, grown along x by ``G = diag(1 + s, 1, 1)`` (:class:`LayerGrowth`, a
study-only growth, since `cortical-growth` measures the depth to all six faces of a box), is
compressed by ``s / (1 + s)``.  The layer's top nodes carry a seeded random height imperfection in the
reference shape; the growth ramps slowly (damped semi-implicit Euler: quasi-static), and

- the onset is the growth at which the RMS of the top surface's height deviation first exceeds
  ``onset_rms * t``: the onset strain is ``s / (1 + s)`` then;
- the wavelength is the peak of the top profile's periodogram (on a fine wavenumber grid) when the RMS
  first exceeds ``measure_rms * t``.

Theory (Allen 1969, incompressible): ``lambda = 2 pi t (mu_c / (3 mu_s))^(1/3)``,
``eps_c = (1/4) (3 mu_s / mu_c)^(2/3)``; with compressible solids, the plane-strain moduli
``2 mu / (1 - nu)`` and the bonded half-space's stiffness ``4 mu_s (1 - nu_s) / (3 - 4 nu_s) k`` in place
of ``4 mu`` and ``2 mu_s k`` (:func:`compressible_theory`).  Units: lengths in ``t``, moduli in ``mu_s``,
density 1, time in ``t sqrt(rho / mu_s)``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from foldframe.core.simulation import Simulation, TimeSettings
from foldframe.core.threads import use_threads
from foldframe.core.volume import Volume
from foldframe.io.volume_scenes import volume_scene
from foldframe.plugin import Constraint, Force, Params, param

VERBOSE = False
"""Print every check's growth and RMS (for watching a long case)."""

_KUHN = np.array([[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]])
"""The six tets of a cube around its diagonal 0-7, corner ``c`` at offset ``(c >> 2 & 1, c >> 1 & 1, c & 1)``
cells along (x, y, z) (foldframe.testing's pattern)."""


# -- theory ---------------------------------------------------------------------------------------
def allen_wavelength(ratio: float, thickness: float = 1.0) -> float:
    """``2 pi t (mu_c / (3 mu_s))^(1/3)``: the incompressible layer-on-substrate wrinkle wavelength."""
    return 2.0 * math.pi * thickness * (ratio / 3.0) ** (1.0 / 3.0)


def allen_onset_strain(ratio: float) -> float:
    """``(1/4) (3 mu_s / mu_c)^(2/3)``: the layer's compressive strain at the wrinkling onset."""
    return 0.25 * (3.0 / ratio) ** (2.0 / 3.0)


def poisson_ratio(bulk: float, mu: float) -> float:
    """``(3 K - 2 mu) / (2 (3 K + mu))``."""
    return (3.0 * bulk - 2.0 * mu) / (2.0 * (3.0 * bulk + mu))


def compressible_theory(ratio: float, bulk_ratio: float, thickness: float = 1.0) -> tuple[float, float]:
    """Allen's wavelength and onset strain for compressible solids (``K = bulk_ratio mu_c`` in both): the
    layer's plane-strain modulus ``2 mu_c / (1 - nu_c)`` and the substrate's bonded surface stiffness
    ``c k``, ``c = 4 mu_s (1 - nu_s) / (3 - 4 nu_s)``; ``lambda = 2 pi t (E_c / (6 c))^(1/3)``,
    ``eps_c = (1/4) (6 c / E_c)^(2/3)`` (both reduce to Allen's at ``nu = 1/2``)."""
    bulk = bulk_ratio * ratio
    nu_c, nu_s = poisson_ratio(bulk, ratio), poisson_ratio(bulk, 1.0)
    layer = 2.0 * ratio / (1.0 - nu_c)
    substrate = 4.0 * (1.0 - nu_s) / (3.0 - 4.0 * nu_s)
    return (2.0 * math.pi * thickness * (layer / (6.0 * substrate)) ** (1.0 / 3.0),
            0.25 * (6.0 * substrate / layer) ** (2.0 / 3.0))


# -- the slab -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Slab:
    """A structured Kuhn slab and the node sets the study needs.

    volume : the tets (surface nodes first: every index below is into ``volume.nodes``)
    top : (nx + 1, ny + 1) int64, the top face's nodes by (x column, y row)
    top_x : (nx + 1,) float64, the top columns' reference x (t)
    interface : (nx + 1, ny + 1) int64, the nodes at the layer's base ``z = -thickness``
    thickness, length, depth : the layer's thickness, the slab's length and depth (t)
    """

    volume: Volume
    top: np.ndarray
    top_x: np.ndarray
    interface: np.ndarray
    thickness: float
    length: float
    depth: float


def depth_levels(cell: float, thickness: float, depth: float, grading: float, max_aspect: float) -> np.ndarray:
    """The z levels from ``-depth`` (or a little below) up to 0, ascending: cells of ``cell`` through the
    layer and one more thickness below it, then each ``grading`` times the one above, at most
    ``max_aspect * cell``."""
    levels, z, dz = [0.0], 0.0, cell
    while z > -depth + 1e-9:
        if z < -2.0 * thickness + 1e-9:
            dz = min(dz * grading, max_aspect * cell)
        z -= dz
        levels.append(z)
    return np.array(levels[::-1])


def imperfection_field(x: np.ndarray, length: float, shortest: float, rms: float, seed: int) -> np.ndarray:
    """A seeded random height field at ``x`` (n,): ``sum_m g_m cos(m pi x / length)`` over the box's modes
    ``m = 1 .. 2 length / shortest`` with Gaussian ``g_m`` (a flat spectrum down to ``shortest``), scaled to
    RMS ``rms`` on ``x``.  The same field at any resolution."""
    modes = np.arange(1, int(2.0 * length / shortest) + 1)
    weights = np.random.default_rng(seed).standard_normal(len(modes))
    w = np.cos(np.pi * np.outer(x, modes) / length) @ weights
    return w * (rms / np.sqrt(np.mean(w ** 2)))


def slab(length: float, depth: float, per_thickness: int, thickness: float = 1.0, width_cells: int = 1,
         grading: float = 1.2, max_aspect: float = 4.0, imperfection: float = 1e-3, seed: int = 0,
         imperfection_kind: str = "modes") -> Slab:
    """The slab ``[0, length] x [0, width_cells h] x [-depth, 0]`` in Kuhn cubes (``h = thickness /
    per_thickness``; ``length`` rounded to whole cells), the top nodes raised by a seeded imperfection of
    RMS ``imperfection * thickness``, the same along y (plane strain): ``"modes"``,
    :func:`imperfection_field` down to wavelengths of ``thickness`` (the same field at every resolution);
    ``"nodes"``, independent Gaussian heights per node column (a different field at each resolution)."""
    h = thickness / per_thickness
    nx, ny = max(int(round(length / h)), 2), width_cells
    zs = depth_levels(h, thickness, depth, grading, max_aspect)
    nz = len(zs) - 1
    X, Y, Z = np.meshgrid(np.arange(nx + 1) * h, np.arange(ny + 1) * h, zs, indexing="ij")
    if imperfection_kind == "nodes":
        bump = imperfection * thickness * np.random.default_rng(seed).standard_normal(nx + 1)
    else:
        bump = imperfection_field(np.arange(nx + 1) * h, nx * h, thickness, imperfection * thickness, seed)
    Z[:, :, -1] += bump[:, None]
    nodes = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    origin = ((i * (ny + 1) + j) * (nz + 1) + k).ravel()
    corner = np.array([(c >> 2 & 1) * (ny + 1) * (nz + 1) + (c >> 1 & 1) * (nz + 1) + (c & 1) for c in range(8)])
    tets = (origin[:, None, None] + corner[_KUHN][None]).reshape(-1, 4)
    volume = Volume.from_arrays(nodes, tets, source=f"slab {nx}x{ny}x{nz}")
    new_index = np.empty(len(nodes), dtype=np.int64)
    new_index[volume.file_order] = np.arange(len(nodes))
    columns = (np.arange(nx + 1)[:, None] * (ny + 1) + np.arange(ny + 1)[None, :]) * (nz + 1)
    base = int(np.argmin(np.abs(zs + thickness)))  # the level at the layer's base
    return Slab(volume=volume, top=np.ascontiguousarray(new_index[columns + nz]), top_x=np.arange(nx + 1) * h,
                interface=np.ascontiguousarray(new_index[columns + base]), thickness=thickness,
                length=nx * h, depth=float(-zs[0]))


# -- the study's growth and boundary --------------------------------------------------------------
class LayerGrowthParams(Params):
    fast_rate: float = param(1e-2, "1/time", "the growth rate up to fast_until", ge=0)
    fast_until: float = param(0.0, "", "the growth s up to which it runs at fast_rate", ge=0)
    rate: float = param(1e-3, "1/time", "the growth rate after", ge=0)
    thickness: float = param(1.0, "length", "the layer: the tets whose centroid lies less deep than this", gt=0)


class LayerGrowth(Force):
    """Study-only growth: the layer (centroid above ``z = -thickness``) grows along x by ``s(t)``, at
    ``fast_rate`` up to ``fast_until`` and at ``rate`` after; it sets the cortical fraction (1 in the
    layer, 0 below) once at setup.  `neo-hookean` sums the grown nodal rest volumes from ``g_n = 1 + s``
    (``V0 = V0_ref + s V0_layer``, the layer tets' quarter volumes).  Masses stay the reference's (the study is
    quasi-static)."""

    name = "layer-growth"
    Params = LayerGrowthParams
    reads = ("position",)
    writes = ("growth_direction", "growth_normal", "cortical_fraction")
    runs_after = ("neo-hookean",)

    def setup(self, state) -> None:
        volume, extra = state.scene.volume, state.extra
        x = extra["reference_position"]
        layer = x[volume.tets, 2].mean(axis=1) > -self.params.thickness
        self.layer_tets = np.ascontiguousarray(np.flatnonzero(layer))
        extra["cortical_fraction"][:] = layer
        extra["growth_direction"][self.layer_tets] = (1.0, 0.0, 0.0)  # G = diag(1 + s, 1, 1): g_n = 1 + s along x

    def growth(self, t: float) -> float:
        """The layer's growth ``s`` at time ``t``."""
        p = self.params
        if p.fast_rate * t <= p.fast_until:
            return p.fast_rate * t
        return p.fast_until + p.rate * (t - p.fast_until / p.fast_rate)

    def add_force(self, state) -> None:
        """No force: growth acts on the rest state."""

    def update(self, state, dt: float) -> None:
        s = self.growth(state.t + dt)
        state.extra["growth_normal"][self.layer_tets] = 1.0 + s


class SlabBoundaryParams(Params):
    pass


class SlabBoundary(Constraint):
    """Study-only constraint on a box's faces (from the reference bounds): the bottom clamped, the x-ends
    held in x and the y-faces in y (sliding); the top free."""

    name = "slab-boundary"
    Params = SlabBoundaryParams
    reads = ("position",)
    writes = ("position", "restricted")

    def setup(self, state) -> None:
        x = state.extra["reference_position"][:state.n_surface].copy()
        self.reference = x
        low, high = x.min(axis=0), x.max(axis=0)
        near = 1e-9 * (high - low).max()
        self.bottom = np.flatnonzero(x[:, 2] < low[2] + near)
        self.ends = np.flatnonzero((x[:, 0] < low[0] + near) | (x[:, 0] > high[0] - near))
        self.sides = np.flatnonzero((x[:, 1] < low[1] + near) | (x[:, 1] > high[1] - near))

    def restrict(self, state, x_old: np.ndarray, x_new: np.ndarray) -> int:
        x_new[self.ends, 0] = self.reference[self.ends, 0]
        x_new[self.sides, 1] = self.reference[self.sides, 1]
        x_new[self.bottom] = self.reference[self.bottom]
        held = state.restricted
        held[self.ends] = True
        held[self.sides] = True
        held[self.bottom] = True
        return len(self.ends) + len(self.sides) + len(self.bottom)


# -- measuring the top surface --------------------------------------------------------------------
def height_deviation(positions: np.ndarray, slab_: Slab) -> np.ndarray:
    """The top surface's height along x, averaged over y, minus its mean and minus the reference's
    (the imperfection): (nx + 1,) float64 (t)."""
    reference = slab_.volume.nodes[slab_.top, 2].mean(axis=1)
    w = positions[slab_.top, 2].mean(axis=1) - reference
    return w - w.mean()


def layer_thickness(positions: np.ndarray, slab_: Slab) -> float:
    """The layer's mean current thickness: the mean height of its top nodes above its base nodes (t)."""
    return float(positions[slab_.top, 2].mean() - positions[slab_.interface, 2].mean())


def spectral_wavelengths(x: np.ndarray, w: np.ndarray, shortest: float, band: float = 1.5) -> tuple[float, float]:
    """``(peak, centroid)`` wavelengths of the profile ``w`` (n,) at ``x`` (n,): the peak of its periodogram
    ``|sum w e^(-i k x)|^2`` on a wavenumber grid 200 times finer than the FFT's (from ``2 pi / length`` up
    to ``2 pi / shortest``), and ``2 pi`` over the power-weighted mean wavenumber within a factor ``band``
    of the peak's.  Near onset the modes within about 10% of Allen's wavelength grow almost equally fast
    (its critical strain is flat there: 0.8% higher 9% away), so the profile is a packet of them and its
    peak jumps between the box's modes (half-waves of ``2 length / m``); the centroid is their mean."""
    length = x[-1] - x[0]
    k = np.linspace(2.0 * math.pi / length, 2.0 * math.pi / shortest, 200 * int(length / shortest) + 1)
    power = np.abs(np.exp(-1j * np.outer(k, x)) @ (w - w.mean())) ** 2
    peak = k[int(np.argmax(power))]
    near = (k > peak / band) & (k < peak * band)
    centroid = float((k[near] * power[near]).sum() / power[near].sum())
    return float(2.0 * math.pi / peak), 2.0 * math.pi / centroid


def dominant_wavelength(x: np.ndarray, w: np.ndarray, shortest: float) -> float:
    """The peak wavelength of :func:`spectral_wavelengths`."""
    return spectral_wavelengths(x, w, shortest)[0]


def crease_depth_ratio(w: np.ndarray) -> float:
    """How far the deepest trough reaches below the mean against how far the highest crest rises above it:
    about 1 for a sinusoidal wrinkle, well above 1 for creases (narrow deep folds between flat crests)."""
    return float(-w.min() / max(w.max(), 1e-300))


# -- one case -------------------------------------------------------------------------------------
@dataclass
class WrinklingCase:
    """The settings of one layer-on-substrate run (lengths in t, moduli in mu_s, time in t sqrt(rho / mu_s))."""

    ratio: float
    per_thickness: int = 4
    bulk_ratio: float = 20.0
    waves: float = 6.0
    depth_waves: float = 1.0
    relaxation_times: float = 40.0
    fast_until: float = 0.7
    fast_times: float = 5.0
    damping: float = 0.3
    courant: float = 0.3
    onset_rms: float = 0.02
    measure_rms: float = 0.1
    most_strain: float = 0.6
    imperfection: float = 1e-3
    imperfection_kind: str = "modes"
    seed: int = 0
    check_every: int = 50
    threads: int = 1

    def slab(self) -> Slab:
        """The case's slab, its length ``waves`` Allen wavelengths rounded to whole thicknesses (the same box
        at every resolution)."""
        wavelength = allen_wavelength(self.ratio)
        return slab(float(max(round(self.waves * wavelength), 1)), self.depth_waves * wavelength, self.per_thickness,
                    imperfection=self.imperfection, seed=self.seed, imperfection_kind=self.imperfection_kind)

    def time_step(self) -> float:
        """``courant h / c_p``, ``c_p = sqrt(K + 4/3 mu_c)`` the layer's pressure-wave speed."""
        return self.courant / self.per_thickness / math.sqrt((self.bulk_ratio + 4.0 / 3.0) * self.ratio)

    def growth_params(self, thickness: float) -> LayerGrowthParams:
        """A fast ramp to ``fast_until`` times Allen's onset growth in ``fast_times`` substrate shear-wave
        transits of a wavelength, then Allen's onset growth per ``relaxation_times`` transits."""
        strain = min(allen_onset_strain(self.ratio), 0.45)
        onset, transit = strain / (1.0 - strain), allen_wavelength(self.ratio)
        return LayerGrowthParams(fast_rate=self.fast_until * onset / (self.fast_times * transit),
                                 fast_until=self.fast_until * onset, rate=onset / (self.relaxation_times * transit),
                                 thickness=thickness)


@dataclass
class WrinklingResult:
    """What one case measured, beside the theory: wavelengths in t, strains compressive (> 0)."""

    case: WrinklingCase
    wavelength: float
    """The centroid wavelength of :func:`spectral_wavelengths` (t, reference x)."""
    peak_wavelength: float
    onset_strain: float
    theory_wavelength: float
    theory_onset_strain: float
    compressible_wavelength: float
    compressible_onset_strain: float
    thickness: float
    """The layer's current thickness at the measurement (t): ``1 + s`` for an incompressible layer."""
    crease_ratio: float
    steps: int
    n_tets: int
    seconds: float
    x: np.ndarray
    profile: np.ndarray
    positions: np.ndarray = field(repr=False)
    """(n_nodes, 3): every node at the measurement (the slab's volume order)."""
    history: np.ndarray = field(repr=False)
    """(n_checks, 2): growth s and the RMS height deviation (t) at every check."""

    @property
    def wavelength_error(self) -> float:
        return self.wavelength / self.theory_wavelength - 1.0

    @property
    def current_theory_wavelength(self) -> float:
        """Allen's wavelength for the layer's current thickness (the grown layer has thickened)."""
        return allen_wavelength(self.case.ratio, self.thickness)

    @property
    def current_wavelength_error(self) -> float:
        return self.wavelength / self.current_theory_wavelength - 1.0

    @property
    def onset_error(self) -> float:
        return self.onset_strain / self.theory_onset_strain - 1.0


def simulation(case: WrinklingCase, slab_: Slab) -> tuple[Simulation, LayerGrowth]:
    """The case's Simulation: `neo-hookean` (mu_g = ratio, mu_w = 1), the layer's growth, absolute
    damping, the slab's boundary, semi-implicit Euler, density 1."""
    from foldframe_plugins.damping import Damping, DampingParams
    from foldframe_plugins.neo_hookean import NeoHookean, NeoHookeanParams
    from foldframe_plugins.semi_implicit_euler import SemiImplicitEuler

    growth = LayerGrowth(case.growth_params(slab_.thickness))
    elastic = NeoHookean(NeoHookeanParams(mu_g=case.ratio, mu_w=1.0, bulk=case.bulk_ratio * case.ratio, eps=0.1))
    drag = Damping(DampingParams(mode="absolute", c=case.damping * 2.0 * math.pi / allen_wavelength(case.ratio)))
    dt = case.time_step()
    sim = Simulation(volume_scene(slab_.volume, name="layer-slab"), [elastic, growth, drag],
                     [SlabBoundary(SlabBoundaryParams())], SemiImplicitEuler(),
                     TimeSettings(t_end=1e9 * dt, dt=dt, snapshot_every=1e9 * dt), density=1.0, stability="off")
    return sim, growth


def run_case(case: WrinklingCase) -> WrinklingResult:
    """Grow the case's layer until the top surface's RMS deviation reaches ``measure_rms`` (or the layer's
    strain ``most_strain``); the onset and the wavelength as the module docstring says."""
    with use_threads(case.threads):
        return _run(case)


def _run(case: WrinklingCase) -> WrinklingResult:
    started = time.perf_counter()
    slab_ = case.slab()
    sim, growth = simulation(case, slab_)
    history, onset, profile = [], math.nan, None
    while True:
        for _ in range(case.check_every):
            sim.step()
        s = growth.growth(sim.state.t)
        w = height_deviation(sim.state.position, slab_)
        rms = float(np.sqrt(np.mean(w ** 2)))
        history.append((s, rms))
        if VERBOSE:
            print(f"step {sim.state.step} s {s:.5f} strain {s / (1 + s):.5f} rms {rms:.3e}", flush=True)
        if not np.isfinite(rms):
            raise FloatingPointError(f"layer wrinkling: the run blew up at s = {s:.4g} (ratio {case.ratio})")
        if math.isnan(onset) and rms >= case.onset_rms:
            onset = s / (1.0 + s)
        if rms >= case.measure_rms or s / (1.0 + s) >= case.most_strain:
            profile = w
            break
    theory = compressible_theory(case.ratio, case.bulk_ratio)
    peak, centroid = spectral_wavelengths(slab_.top_x, profile, 2.0)
    return WrinklingResult(case=case, wavelength=centroid, peak_wavelength=peak,
                           onset_strain=onset, theory_wavelength=allen_wavelength(case.ratio),
                           theory_onset_strain=allen_onset_strain(case.ratio), compressible_wavelength=theory[0],
                           compressible_onset_strain=theory[1], thickness=layer_thickness(sim.state.position, slab_),
                           crease_ratio=crease_depth_ratio(profile),
                           steps=sim.state.step, n_tets=slab_.volume.n_tets, seconds=time.perf_counter() - started,
                           x=slab_.top_x, profile=profile, positions=sim.state.position.copy(),
                           history=np.array(history))


# -- the study's cases ----------------------------------------------------------------------------
RATIOS = (3.0, 6.0, 10.0, 30.0)
"""The modulus ratios of the law's check (issue 20: at least four from 3 to 30)."""


def study_cases() -> list[WrinklingCase]:
    """The documented cases (docs/volume_wrinkling.md, mode-sum imperfection): ratio 3 at 4 and 6 cells per t
    with seeds 0-2 and a ramp twice as slow, ratio 6 at 4 and 6 per t with seeds 0-1, ratio 10 at 4 per t, ratio 30 at 3 per t
    in a box of 4 wavelengths (4 per t and 6 wavelengths is 1.6 h on a shared core) with its ramp fast to 85%
    of Allen's onset, at the standard slow rate and at twice it, and the equal moduli (the fast ramp to 40%:
    its crease comes near 35-40% strain; measured at RMS 0.3 t to show the developed crease)."""
    cases = [WrinklingCase(ratio=3.0, per_thickness=n, seed=seed) for seed in (0, 1, 2) for n in (4, 6)]
    cases += [WrinklingCase(ratio=3.0, relaxation_times=80.0)]
    cases += [WrinklingCase(ratio=6.0, per_thickness=n, seed=seed) for seed in (0, 1) for n in (4, 6)]
    cases += [WrinklingCase(ratio=10.0)]
    cases += [WrinklingCase(ratio=30.0, per_thickness=3, waves=4.0, fast_until=0.85, relaxation_times=rt)
              for rt in (40.0, 20.0)]
    return cases + [WrinklingCase(ratio=1.0, fast_until=0.4, measure_rms=0.3)]


def run_study(cases: list[WrinklingCase]) -> list[WrinklingResult]:
    """Each case in turn (one thread each: run several processes to use more cores)."""
    return [run_case(case) for case in cases]


def table_rows(results: list[WrinklingResult]) -> list[str]:
    """Markdown rows: ratio, cells per t, wavelength (centroid, peak), Allen's, error, with the current
    thickness and its error, onset strain, Allen's, error, steps, tets, seconds."""
    rows = []
    for r in results:
        rows.append(f"| {r.case.ratio:g} | {r.case.per_thickness} | {r.wavelength:.2f} ({r.peak_wavelength:.2f}) | "
                    f"{r.theory_wavelength:.2f} | {100 * r.wavelength_error:+.1f}% | {r.thickness:.3f} | "
                    f"{100 * r.current_wavelength_error:+.1f}% | {r.onset_strain:.4f} | {r.theory_onset_strain:.4f} | "
                    f"{100 * r.onset_error:+.1f}% | {r.steps:,} | {r.n_tets:,} | {r.seconds:.0f} |")
    return rows
