"""The BrainGrowth preset, run by foldframe's plugins, moves every node as the test reference step does
(tests/plugins/volume_reference.py: VOLUME.md's equations in plain numpy, written separately)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from volume_meshes import ball_mesh  # noqa: E402
from volume_reference import BRAINGROWTH, ReferenceModel  # noqa: E402

from foldframe.core.simulation import Simulation, TimeSettings  # noqa: E402
from foldframe.core.volume import Volume  # noqa: E402
from foldframe.io.volume_scenes import volume_scene  # noqa: E402
from foldframe_plugins.contact import Contact, ContactParams  # noqa: E402
from foldframe_plugins.cortical_growth import CorticalGrowth, CorticalGrowthParams  # noqa: E402
from foldframe_plugins.damping import Damping, DampingParams  # noqa: E402
from foldframe_plugins.midplane import Midplane, MidplaneParams  # noqa: E402
from foldframe_plugins.neo_hookean import NeoHookean, NeoHookeanParams  # noqa: E402
from foldframe_plugins.semi_implicit_euler import SemiImplicitEuler  # noqa: E402


def braingrowth_forces(p: dict) -> list:
    """VOLUME.md's BrainGrowth column as foldframe plugins."""
    a, h_c, h_s = p["a"], p["h_c"], p["h_s"]
    return [
        NeoHookean(NeoHookeanParams(mu_g=p["mu_g"], mu_w=p["mu_w"], bulk=p["K"], eps=p["eps"])),
        CorticalGrowth(CorticalGrowthParams(rate=p["g"], thickness=p["H0"], thickness_rate=p["H1"])),
        Contact(ContactParams(stiffness=p["k_c"] * a * a / h_c, spacing=a, distance=h_c / a, skin=(h_s - h_c) / a,
                              side="outer", exclude="own")),
        Midplane(MidplaneParams(plane=p["y_m"], axis="y", spacing=a, stiffness=a * a * p["K"] / h_c)),
        Damping(DampingParams(mode="absolute", c=p["gamma"] / p["rho"])),
    ]


def braingrowth_run(nodes, tets, faces, n_steps: int, p: dict = BRAINGROWTH) -> np.ndarray:
    volume = Volume.from_arrays(nodes, tets, source="ball")  # the boundary from the tets, oriented outward
    scene = volume_scene(volume, name="ball")
    sim = Simulation(scene, braingrowth_forces(p), [], SemiImplicitEuler(),
                     TimeSettings(t_end=n_steps * p["dt"], dt=p["dt"], snapshot_every=n_steps * p["dt"]),
                     density=p["rho"])
    for _ in range(n_steps):
        sim.step()
    return volume.in_file_order(sim.state.position)


@pytest.fixture(scope="module")
def small():
    return ball_mesh(8)  # 3,072 tets, 386 surface nodes, a dent reaching into the no-growth zone


def test_300_steps_move_every_node_as_the_reference_does(small):
    x = braingrowth_run(*small, 300)
    x_ref = ReferenceModel(*small, BRAINGROWTH).run(300)  # about 7 s: the plain numpy step is slow
    moved = np.abs(x_ref - small[0]).max()
    assert moved > 1e-4  # the growth has moved the nodes by far more than the tolerance
    assert np.abs(x - x_ref).max() < 1e-12  # measured: 9e-16 after 1,000 steps


@pytest.mark.slow
def test_1000_steps_on_35000_tets_equal_the_hand_written_numba_step():
    """The issue's check: 1,000 steps of dt = 2.236e-5 on a ~35,000-tet brain, within 1e-9 of another
    implementation of the same equations (the bench's yardstick, itself checked against the reference
    in tests/studies/test_volume_yardstick.py).  About 20 s."""
    from foldframe.studies.volume_yardstick import VolumeYardstick

    big = ball_mesh(18)  # 34,992 tets, 1,946 surface nodes
    x = braingrowth_run(*big, 1000)
    x_ref = VolumeYardstick(*big, BRAINGROWTH).run(1000)
    assert np.abs(x_ref - big[0]).max() > 1e-3
    assert np.abs(x - x_ref).max() < 1e-9  # measured: 2.2e-15
