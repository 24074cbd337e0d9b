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

# The longest tests, first: pytest-xdist hands each worker a contiguous share of the collected order
# and a free worker steals from the end of the other's, so a long test collected late can start when
# everything else is done and leave one core idle for its whole length.  Measured in a fresh clone
# (docs/test_suite.md); a name that no longer matches only loses its place at the front.
LONGEST_FIRST = (
    "tests/plugins/test_shell_buckling.py::test_sphere_on_a_foundation_buckles_at_the_classical_wavelength_and_strain[5]",
    "tests/io/test_run_store_faults.py::test_kill_9_at_random_moments",
    "tests/studies/test_layer_wrinkling.py::test_wrinkles_of_two_modulus_ratios_follow_allens_law",
    "tests/experiments/test_worker_guard.py::test_kill_9_of_a_sweep",
    "tests/plugins/test_braingrowth_preset.py::test_1000_steps_on_35000_tets",
    "tests/plugins/test_shell_buckling.py::test_sphere_on_a_foundation_buckles_at_the_classical_wavelength_and_strain[4]",
    "tests/studies/test_volume_yardstick.py::test_the_result_does_not_depend_on_the_files_orientation",
    "tests/io/test_run_store_faults.py::test_sigterm_or_ctrl_c_stops_between_snapshots",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    def rank(item: pytest.Item) -> int:
        return next((i for i, prefix in enumerate(LONGEST_FIRST) if item.nodeid.startswith(prefix)),
                    len(LONGEST_FIRST))

    items.sort(key=rank)  # stable: every other test keeps its place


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
