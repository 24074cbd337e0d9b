"""Parameter types whose values the core checks against the scene when a spec loads.

A plugin declares a parameter with one of these instead of a bare ``str``::

    class Params(Params):
        region: RegionName | None = param(None, "", "scene region that grows faster")

and a spec naming a region the scene does not have is refused when it loads
(``file:line: forces.NAME.region: ...``, listing the scene's regions), before any run.
Inside the plugin the value is a plain ``str``; the region's per-vertex mask is
``state.scene.regions[name]``, ``(n_vertices,) bool``.

:func:`region_values` finds every such value in a validated parameter model (nested
models, lists and dicts included).
"""
from __future__ import annotations

import types
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel


class SceneRegionMarker:
    """Marks a ``str`` as the name of a region of the scene; in the JSON Schema its
    ``format`` is ``"scene-region"``."""

    def __get_pydantic_json_schema__(self, core_schema: Any, handler: Any) -> dict:
        schema = handler(core_schema)
        schema["format"] = "scene-region"
        return schema

    def __repr__(self) -> str:
        return "SceneRegion"


SCENE_REGION = SceneRegionMarker()

#: the name of a region of the scene (a key of ``state.scene.regions``)
RegionName = Annotated[str, SCENE_REGION]


def region_values(model: BaseModel) -> list[tuple[tuple[str | int, ...], str]]:
    """Every :data:`RegionName` value set in ``model``: ``(location, name)`` pairs, the location
    a tuple of field names and list indices (``("sphere", "region")``, ``("regions", 1)``)."""
    out: list[tuple[tuple[str | int, ...], str]] = []
    _walk_model(model, (), out)
    return out


def _walk_model(model: BaseModel, loc: tuple, out: list) -> None:
    for name, info in type(model).model_fields.items():
        annotation = info.annotation
        if any(m is SCENE_REGION for m in info.metadata):  # ``region: RegionName``: pydantic strips Annotated
            annotation = RegionName
        _walk(annotation, getattr(model, name), (*loc, name), out)


def _walk(annotation: Any, value: Any, loc: tuple, out: list) -> None:
    if value is None:
        return
    if isinstance(value, BaseModel):
        _walk_model(value, loc, out)
        return
    arms = _arms(annotation)
    if isinstance(value, str):
        if any(_is_region(arm) for arm in arms):
            out.append((loc, value))
        return
    if isinstance(value, dict):
        inner = [get_args(arm)[1] for arm in arms if get_origin(arm) is dict and len(get_args(arm)) == 2]
        for key, item in value.items():
            for arm in inner:
                _walk(arm, item, (*loc, key), out)
    elif isinstance(value, (list, tuple)):
        inner = [a for arm in arms if get_origin(arm) in (list, tuple, set, frozenset)
                 for a in get_args(arm) if a is not Ellipsis]
        for index, item in enumerate(value):
            for arm in inner:
                _walk(arm, item, (*loc, index), out)


def _arms(annotation: Any) -> list[Any]:
    """The alternatives of a union (``X | None`` -> [X, NoneType]), else ``[annotation]``."""
    if get_origin(annotation) in (Union, types.UnionType):
        return [arm for a in get_args(annotation) for arm in _arms(a)]
    return [annotation]


def _is_region(annotation: Any) -> bool:
    return get_origin(annotation) is Annotated and any(m is SCENE_REGION for m in annotation.__metadata__)
