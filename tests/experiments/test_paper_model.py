"""The paper model is defined once, in hypotheses/base.toml, and the studies read it from there."""
import tomllib
from pathlib import Path

from foldframe.experiments.paper_model import hypotheses_dir, paper_constraints, paper_forces
from foldframe.studies.simulations import build_paper_simulation

BASE = Path(__file__).parents[2] / "hypotheses" / "base.toml"


def test_the_studies_model_is_base_toml():
    base = tomllib.loads(BASE.read_text())
    assert paper_forces() == base["forces"] and paper_constraints() == base["constraints"]
    assert (hypotheses_dir() / "base.toml").read_text() == BASE.read_text()


def test_the_bench_builds_base_toml_forces_with_their_parameters():
    sim = build_paper_simulation(3, paper_constraints())
    base = tomllib.loads(BASE.read_text())
    assert [f.name for f in sim.forces] == list(base["forces"])
    assert [c.name for c in sim.constraints] == list(base["constraints"])
    for force in sim.forces:
        for key, value in base["forces"][force.name].items():
            assert getattr(force.params, key) == value, (force.name, key)
