"""Make tests/data/previous_main_50_steps.npz: the previous main's final states, frozen.

Run once, at commit f519a1f ("GI bars: whether a run failed is found once"), the main before the
element terms became the forces' only implementation (issue 19), with one numba thread::

    python tests/data/make_previous_main_reference.py

It runs 50 steps of three models on the default scene (fetal22, 10,242 vertices), each fused
(the default) and unfused (``Simulation(..., fuse=False)``): the paper model
(hypotheses/base.toml), the continuum model (hypotheses/continuum/base.toml) and the paper
model with the axon-tension force added (radial fibres from every 10th vertex).  It stores, per
model, the fused run's final positions (mm) and velocities (mm/time) in float64, and the
unfused run's differences from them in float32 (they are below 1e-12 mm, so float32 keeps them
to 1e-19): ``{model}_position``, ``{model}_velocity``, ``{model}_unfused_minus_fused_position``,
``{model}_unfused_minus_fused_velocity``.  tests/plugins/test_previous_main.py runs the same
models with :func:`final_state` and compares.
"""
from __future__ import annotations

from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = Path(__file__).with_name("previous_main_50_steps.npz")
STEPS = 50
MODELS = ("paper", "continuum", "axon")
AXON_TENSION = {"tension": 0.05, "rule": "radial", "every": 10}
"""The axon-tension force added to the paper model in the ``"axon"`` run."""


def simulation(model: str, fuse: bool):
    """The ``model``'s simulation on the default scene (fused unless ``fuse`` is False)."""
    from foldframe.experiments.experiment import build_simulation
    from foldframe.experiments.spec import read_spec_dict
    from foldframe.experiments.spec_loader import spec_from_dict

    path = ROOT / "hypotheses" / ("continuum/base.toml" if model == "continuum" else "base.toml")
    data = read_spec_dict(path)
    if model == "axon":
        data["forces"]["axon-tension"] = dict(AXON_TENSION)
    return build_simulation(spec_from_dict(data, str(path), base_dir=path.parent), fuse=fuse)


def final_state(model: str, fuse: bool, steps: int = STEPS) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n_vertices, 3) mm and velocities (n_vertices, 3) mm/time after ``steps`` steps."""
    sim = simulation(model, fuse)
    for _ in range(steps):
        sim.step()
    return sim.state.position.copy(), sim.state.velocity.copy()


def main() -> None:
    numba.set_num_threads(1)
    arrays = {}
    for model in MODELS:
        fused, unfused = final_state(model, True), final_state(model, False)
        for name, a, b in zip(("position", "velocity"), fused, unfused):
            arrays[f"{model}_{name}"] = a
            arrays[f"{model}_unfused_minus_fused_{name}"] = (b - a).astype(np.float32)
            print(f"{model} {name}: max |unfused - fused| = {np.abs(b - a).max():.3g}, max |value| = "
                  f"{np.abs(a).max():.3g}")
    np.savez_compressed(REFERENCE, **arrays)
    print(f"{REFERENCE}: {REFERENCE.stat().st_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
