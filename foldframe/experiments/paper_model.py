"""The paper's model, defined once: ``hypotheses/base.toml``.

The hypothesis files extend it, and the studies (``foldframe bench`` and its siblings) read
their force and constraint sets from it, so a change to the paper model's parameters reaches
both.  The wheel ships the ``hypotheses/`` folder inside the package (``foldframe/hypotheses``);
an editable install reads the checkout's own.
"""
from __future__ import annotations

import copy
import functools
import tomllib
from pathlib import Path
from typing import Any

from foldframe.errors import SpecError

BASE_SPEC = "base.toml"


def hypotheses_dir() -> Path:
    """The folder of the shipped hypothesis specs (the installed copy, else the checkout's)."""
    package = Path(__file__).resolve().parents[1]
    for candidate in (package / "hypotheses", package.parent / "hypotheses"):
        if (candidate / BASE_SPEC).is_file():
            return candidate
    raise SpecError(f"the paper model's spec {BASE_SPEC} is missing: looked in {package / 'hypotheses'} and "
                    f"{package.parent / 'hypotheses'}; reinstall foldframe")


@functools.cache
def _paper_model() -> dict[str, Any]:
    path = hypotheses_dir() / BASE_SPEC
    with path.open("rb") as fh:
        return tomllib.load(fh)


def paper_model() -> dict[str, Any]:
    """``hypotheses/base.toml`` as data (a copy: change it freely)."""
    return copy.deepcopy(_paper_model())


def paper_forces() -> dict[str, dict[str, Any]]:
    """The paper model's ``[forces]``: plugin name -> parameters, in spec order."""
    return paper_model()["forces"]


def paper_constraints() -> dict[str, dict[str, Any]]:
    """The paper model's ``[constraints]``: plugin name -> parameters, in spec order."""
    return paper_model()["constraints"]
