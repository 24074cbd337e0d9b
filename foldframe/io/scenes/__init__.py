"""Built-in scenes: initial geometries that ship with foldframe, built from formulas.

``builtin_scene("fetal22")`` is the default scene: a synthetic brain at about 22
gestational weeks (see :mod:`foldframe.io.scenes.fetal22`); ``builtin_scene("fetal22-volume")``
is the same brain with its inside tetrahedralized, for the volumetric model
(:mod:`foldframe.io.scenes.fetal22_volume`); ``builtin_scene("anatomical22")`` is a 22-week-sized
left hemisphere made from a real brain, read from a small embedded file
(:mod:`foldframe.io.scenes.anatomical22`).
"""
from __future__ import annotations

import inspect
from typing import Callable

import numpy as np

from foldframe.errors import FoldframeError
from foldframe.core.scene import Scene
from foldframe.io.scenes.anatomical22 import REGION_NAMES as ANATOMICAL22_REGIONS
from foldframe.io.scenes.anatomical22 import build_anatomical22
from foldframe.io.scenes.fetal22 import build_fetal22, build_regions
from foldframe.io.scenes.fetal22_volume import build_fetal22_volume

BUILTIN_SCENES: dict[str, Callable[..., Scene]] = {
    "fetal22": build_fetal22,
    "fetal22-volume": build_fetal22_volume,
    "anatomical22": build_anatomical22,
}
#: each built-in scene's region names (the same at every parameter), without building the scene
_REGION_NAMES: dict[str, Callable[[], list[str]]] = {
    "fetal22": lambda: list(build_regions(np.empty((0, 3)))),
    "fetal22-volume": lambda: list(build_regions(np.empty((0, 3)))),
    "anatomical22": lambda: list(ANATOMICAL22_REGIONS),
}


def builtin_scene(name: str, **params) -> Scene:
    """Build the built-in scene ``name`` with its keyword parameters.

    Raises a one-line :class:`FoldframeError` for an unknown name (listing the known
    ones) or a parameter the scene's builder does not take.
    """
    try:
        builder = BUILTIN_SCENES[name]
    except KeyError:
        raise FoldframeError(f"unknown scene '{name}'; known scenes: {', '.join(BUILTIN_SCENES)}") from None
    signature = inspect.signature(builder)
    try:
        signature.bind(**params)
    except TypeError as exc:
        raise FoldframeError(f"scene '{name}': {exc}; it takes {', '.join(signature.parameters)}") from None
    return builder(**params)


def builtin_region_names(name: str) -> list[str]:
    """The names of the regions of built-in scene ``name`` (cheap: the scene is not built)."""
    if name not in BUILTIN_SCENES:
        raise FoldframeError(f"unknown scene '{name}'; known scenes: {', '.join(BUILTIN_SCENES)}")
    return _REGION_NAMES[name]()
