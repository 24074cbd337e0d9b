"""The JSON Schema of spec files, with the parameters of every plugin of a registry.

``foldframe schema`` prints :func:`spec_json_schema` of the installed plugins: ``forces``
and ``constraints`` are objects whose properties are the plugins' names, each the
plugin's ``Params`` schema (every parameter with its ``description``, ``units``, default
and bounds; a scene region name has ``"format": "scene-region"``), and ``integrator``
is one of the integrators' schemas (its ``name``, ``stability`` and parameters).
"""
from __future__ import annotations

from typing import Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, create_model

from foldframe.experiments.spec import IntegratorSpec, Spec


def spec_json_schema(registry) -> dict[str, Any]:
    """The JSON Schema (a dict) of a spec file whose plugins are ``registry``'s."""
    forces = _plugin_tables("Forces", "force plugins, in the order they act", registry.forces)
    constraints = _plugin_tables("Constraints", "constraint plugins, in the order they act",
                                 registry.constraints)
    integrators = tuple(_integrator_model(info) for info in registry.integrators.values())
    integrator_type = integrators[0] if len(integrators) == 1 else Union[integrators]  # noqa: UP007
    model = create_model(
        "Spec", __base__=Spec,
        forces=(forces, Field(default_factory=dict, description=forces.__doc__)),
        constraints=(constraints, Field(default_factory=dict, description=constraints.__doc__)),
        integrator=(integrator_type, Field(default_factory=dict, description=IntegratorSpec.__doc__.split("\n")[0])),
    )
    schema = model.model_json_schema(by_alias=True)
    for table in ("Forces", "Constraints"):  # a plugin's table has no default: leaving it out leaves the plugin out
        for prop in schema["$defs"][table].get("properties", {}).values():
            prop.pop("default", None)
    schema["title"] = "foldframe spec"
    schema["description"] = Spec.__doc__
    return schema


def _plugin_tables(title: str, description: str, infos: dict) -> type[BaseModel]:
    fields = {f"plugin_{i}": (info.cls.Params, Field(None, alias=name, description=_first_line(info.cls)))
              for i, (name, info) in enumerate(infos.items())}
    model = create_model(title, __config__=ConfigDict(extra="forbid"), **fields)
    model.__doc__ = description
    return model


def _integrator_model(info) -> type[BaseModel]:
    """``[integrator]`` for one integrator: ``name``, ``stability``, ``beta`` / ``gamma`` (ignored
    when it has no such parameter) and its parameters."""
    cls = info.cls
    base = IntegratorSpec.model_fields
    fields: dict[str, Any] = {"name": (Literal[cls.name], Field(cls.name if cls.name == "newmark" else ...,
                                                                   description=_first_line(cls)))}
    for key in ("beta", "gamma"):
        if key not in cls.Params.model_fields:
            fields[key] = (base[key].annotation, Field(None, description=f"ignored: '{cls.name}' has no {key}"))
    fields["stability"] = (base["stability"].annotation, base["stability"])
    return create_model(f"Integrator_{cls.name.replace('-', '_')}", __base__=cls.Params, **fields)


def _first_line(cls: type) -> str:
    return (cls.__doc__ or "").strip().split("\n")[0]
