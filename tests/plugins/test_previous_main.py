"""The forces, written once as element terms, are the previous main's forces: the paper model, the
continuum model and axon-tension, fused and unfused, end 50 steps where the previous main (f519a1f,
where each fused force also had a kernel of its own) ended them, to 1e-12 mm and mm/time."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parents[1] / "data"


def reference_script():
    spec = importlib.util.spec_from_file_location("make_previous_main_reference",
                                                  DATA / "make_previous_main_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


REFERENCE = reference_script()


@pytest.fixture(scope="module")
def previous_main():
    with np.load(REFERENCE.REFERENCE) as stored:
        return dict(stored)


@pytest.mark.parametrize("fuse", [True, False], ids=["fused", "unfused"])
@pytest.mark.parametrize("model", REFERENCE.MODELS)
def test_fifty_steps_end_where_the_previous_main_ended_them(previous_main, model, fuse):
    position, velocity = REFERENCE.final_state(model, fuse)
    for name, now in (("position", position), ("velocity", velocity)):
        then = previous_main[f"{model}_{name}"]
        if not fuse:
            then = then + previous_main[f"{model}_unfused_minus_fused_{name}"].astype(np.float64)
        assert np.abs(now - then).max() <= 1e-12, f"{model} {name}: {np.abs(now - then).max():.3g}"
