"""Experiments: specs (TOML + pydantic), sweeps, claims, one run, hypotheses, opening results.

The names a user needs are re-exported by :mod:`foldframe` (``foldframe.open_runs``, ...).
"""
from __future__ import annotations


def __getattr__(name: str) -> object:
    # placeholder until load_spec / run land here: results are opened on first use, so that
    # importing foldframe.experiments.spec does not import xarray
    if name in ("open_run", "open_runs"):
        from foldframe.experiments import results

        return getattr(results, name)
    raise AttributeError(f"module 'foldframe.experiments' has no attribute {name!r}")
