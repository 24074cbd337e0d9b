"""`State`: every array that changes during a run, as plain contiguous numpy arrays."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from foldframe.core.scene import Scene
from foldframe.core.surface import Surface


@dataclass(eq=False)
class State:
    """The simulation state at model time ``t`` (after ``step`` steps).

    Arrays (shapes as in :data:`foldframe.core.variables.CORE_VARIABLES`):
    position, velocity, acceleration, force : (n_vertices, 3) float64; in a volumetric scene
        (``scene.volume``) (n_nodes, 3), the surface's vertices first (:attr:`surface_position`)
    mass : (n_vertices,) float64 (volumetric: (n_nodes,), density times each node's volume share)
    rest_edge_length, rest_hinge_length : (n_edges,) float64, mm
    rest_face_area, growth, growth_rate : (n_faces,) float64
    extra : arrays that plugins provide (declared in ``Plugin.provides``), by name
    density : surface density rho (mass per mm^2) used for the lumped masses
    restricted : (n_vertices,) bool, set by constraints for vertices whose move they changed this step
    """

    surface: Surface
    scene: Scene
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    force: np.ndarray
    mass: np.ndarray
    rest_edge_length: np.ndarray
    rest_hinge_length: np.ndarray
    rest_face_area: np.ndarray
    growth: np.ndarray
    growth_rate: np.ndarray
    restricted: np.ndarray
    density: float = 1.0
    t: float = 0.0
    step: int = 0
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    @classmethod
    def initial(cls, scene: Scene, density: float = 1.0, positions: np.ndarray | None = None) -> "State":
        """State at t = 0: at rest, rest lengths equal to current lengths, S = 1, m = 0.

        ``positions`` (n_vertices, 3) mm overrides the scene surface's vertices (e.g. a
        locally deformed start); rest lengths are taken from the positions used.  In a volumetric
        scene the state holds every node (``positions`` (n_nodes, 3), default the volume's nodes)
        and a node's mass is ``density`` times its share of the volume (a quarter of each of its
        tets'); the surface's rest arrays are of its part, the first ``n_vertices`` nodes.
        """
        surface, volume = scene.surface, scene.volume
        default = surface.vertices if volume is None else volume.nodes
        x = np.array(default if positions is None else positions, dtype=np.float64, order="C")
        if x.shape != default.shape:
            raise ValueError(f"initial positions have shape {x.shape}, the scene needs {default.shape}")
        n = len(x)
        e, h = surface.edges, surface.hinges
        area = surface.face_areas(x[:surface.n_vertices])
        mass = surface.lumped_masses(area, density) if volume is None else density * volume.nodal_volumes(x)
        return cls(
            surface=surface,
            scene=scene,
            position=x,
            velocity=np.zeros((n, 3)),
            acceleration=np.zeros((n, 3)),
            force=np.zeros((n, 3)),
            mass=mass,
            rest_edge_length=np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1),
            rest_hinge_length=np.linalg.norm(x[h[:, 0]] - x[h[:, 1]], axis=1),
            rest_face_area=area,
            growth=np.ones(surface.n_faces),
            growth_rate=np.zeros(surface.n_faces),
            restricted=np.zeros(n, dtype=bool),
            density=density,
        )

    @property
    def n_surface(self) -> int:
        """The number of surface vertices: the first rows of the per-node arrays."""
        return self.surface.n_vertices

    @property
    def surface_position(self) -> np.ndarray:
        """The surface's vertex positions, ``position[:n_surface]`` (a view), (n_vertices, 3) mm."""
        return self.position[:self.surface.n_vertices]

    def get(self, name: str) -> np.ndarray:
        """A state array by its declared name (core or plugin-provided)."""
        if name in self.extra:
            return self.extra[name]
        return getattr(self, name)

    def arrays(self) -> dict[str, np.ndarray]:
        """All named arrays (core and plugin-provided), for checkpoints."""
        from foldframe.core.variables import CORE_VARIABLES

        out = {name: getattr(self, name) for name in CORE_VARIABLES}
        out.update(self.extra)
        return out
