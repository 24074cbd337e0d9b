"""Fixtures shared by the core tests: small specs and scenes that run in seconds."""
from __future__ import annotations

import textwrap
from pathlib import Path

import numba
import pytest

# One thread, as a sweep worker runs: on a machine whose cores are busy a parallel kernel waits for
# its slowest thread (docs/architecture.md, "Fused passes"); the tests of the parallel kernels
# raise the count themselves.  Subprocesses started by tests inherit it.
numba.set_num_threads(1)

SMALL_SPEC = """
name = "{spec_name}"
seed = 0

[scene]
builtin = "fetal22"
params = {{ subdivisions = 3 }}
noise = 0.01

[time]
t_end = {t_end}
dt = 0.05
snapshot_every = {snapshot_every}

[integrator]
gamma = 0.5

[forces.elasticity]
Kc = 1.0
[forces.bending]
Kb = 5.0
[forces.logistic-growth]
m = {m}
[forces.damping]
mode = "relative"
c = 0.5

[constraints.skull]
mode = "static"
"""


@pytest.fixture
def write_spec(tmp_path: Path):
    """Write a spec file; ``write_spec(text)`` or ``write_spec(t_end=..., m=..., extra=...)``."""

    def write(text: str | None = None, name: str = "spec.toml", t_end: float = 4.0,
              snapshot_every: float = 1.0, extra: str = "", m: float = 0.002, spec_name: str = "small") -> Path:
        body = text if text is not None else SMALL_SPEC.format(t_end=t_end, snapshot_every=snapshot_every, m=m,
                                                               spec_name=spec_name)
        path = tmp_path / name
        path.write_text(textwrap.dedent(body) + textwrap.dedent(extra))
        return path

    return write
