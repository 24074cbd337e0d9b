"""RegionName: a plugin parameter the spec loader checks against the scene's regions."""
from foldframe.core.param_types import region_values
from foldframe.plugin import Params, RegionName, param


class Ball(Params):
    region: RegionName = param(..., "", "region the ball is centred in")
    radius: float = param(1.0, "mm", "radius")


class Selection(Params):
    region: RegionName | None = param(None, "", "one region")
    others: list[RegionName] = param([], "", "more regions")
    by_label: dict[str, RegionName] = param({}, "", "regions by a label")
    ball: Ball | None = param(None, "", "a nested selector")
    note: str = param("left", "", "a string that is not a region")


def test_every_region_name_is_found_with_its_location_and_plain_strings_are_not():
    params = Selection(region="central", others=["left", "right"], by_label={"a": "left"}, ball={"region": "right"})
    assert region_values(params) == [(("region",), "central"), (("others", 0), "left"), (("others", 1), "right"),
                                     (("by_label", "a"), "left"), (("ball", "region"), "right")]
    assert region_values(Selection()) == []
    assert isinstance(params.region, str)  # inside the plugin, a plain string


def test_the_json_schema_marks_region_names():
    schema = Selection.model_json_schema()
    assert {"type": "string", "format": "scene-region"} in schema["properties"]["region"]["anyOf"]
    assert schema["properties"]["note"] == {"default": "left", "description": "a string that is not a region",
                                            "title": "Note", "type": "string", "units": ""}
