"""``foldframe scene from-surface SURFACE --out DIR``: a scene folder from a user's surface file.

The folder holds the scene's files (``surface.gii``, ``mask.nii.gz``, ``regions.label.gii``:
:func:`~foldframe.io.scene_files.write_scene`), ``scene.toml`` (the ``[scene]`` that reads them
and ``[time] dt``: a spec extends it) and ``continuum.toml`` (the continuum preset,
hypotheses/continuum/base.toml, extending ``scene.toml``; with the medial wall not growing when
the scene has one), which ``foldframe run DIR/continuum.toml`` runs.  The time step is measured:
the continuum preset's stable step on this mesh (Lanczos, :func:`~foldframe.core.stability.measured_stable_dt`),
times :data:`DT_SAFETY`, rounded down to a step that divides the snapshot interval.
"""
from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported when the command runs: `foldframe --help` stays quick
    from foldframe.io.surface_scene import PreparedScene, SurfaceOptions

DT_SAFETY = 0.8
"""The step written is at most this fraction of the measured stable step."""
NICE_STEPS = (0.1, 0.05, 0.04, 0.025, 0.02, 0.0125, 0.01, 0.005, 0.004, 0.0025, 0.002, 0.001)
CONTINUUM = ("continuum", "base.toml")
NO_GROWTH = {"region": "medial_wall", "m": 0.0}
"""``[forces.regional-growth]`` of a scene with a medial wall: the wall does not grow."""


def add_arguments(scene: argparse.ArgumentParser) -> None:
    """The ``from-surface`` options, on the ``scene`` command's parser (``scene from-surface SURFACE``)."""
    scene.add_argument("surface", nargs="?", type=Path, help="with NAME = from-surface: the surface file")
    add = scene.add_argument_group("from-surface").add_argument
    add("--units", choices=("mm", "cm", "m"), help="the file's length unit")
    add("--voxel-size", type=float, help="mm per voxel: the file is in voxel coordinates")
    add("--affine", help="NIfTI image whose affine takes the file's voxel coordinates to mm")
    add("--edge-length", type=float, help="remesh to edges of this length, mm")
    add("--vertices", type=int, dest="n_vertices", metavar="N", help="remesh to about this many vertices")
    add("--skull-gap", type=float, help="build a skull this far outside the surface, mm")
    add("--core-depth", type=float, help="build an inner tissue this far inside the surface, mm")
    add("--mask-voxel-size", type=float, default=0.75, help="voxel edge of the built mask, mm (0.75)")
    add("--wall-gap", type=float, help="the built skull and inner tissue come this close to the medial wall, mm")
    add("--mask", type=Path, help="a NIfTI mask (nonzero = tissue the surface may not enter) instead")
    add("--medial-wall", help="label file of the medial wall (.label.gii, .annot, .label, .npy), or 'auto'")
    add("--medial-wall-label", help="the medial wall's label name in that file")
    add("--regions", type=Path, help="a region file on the surface's vertices, carried to the remeshed ones")
    add("--no-mask", action="store_true", help="build no mask (default: skull 2 mm outside, inner tissue 10 mm inside)")
    add("--no-dt", action="store_true", help="do not measure the stable time step")


def options_from_args(args: argparse.Namespace) -> "SurfaceOptions":
    from foldframe.io.surface_scene import SurfaceOptions

    keys = SurfaceOptions.model_fields
    return SurfaceOptions(**{k: getattr(args, k) for k in keys if getattr(args, k, None) is not None})


def run_from_surface(args: argparse.Namespace) -> int:
    """The command (``scene from-surface SURFACE``, or a built-in NAME given a SURFACE by mistake):
    prepare, write, measure dt, print what was done."""
    from foldframe.errors import FoldframeError
    from foldframe.io.surface_scene import prepare_surface_scene

    if args.name != "from-surface":
        raise FoldframeError(f"foldframe scene {args.name}: a built-in scene takes no surface file "
                             f"({args.surface}); for your own: foldframe scene from-surface SURFACE --out DIR")
    if args.surface is None:
        raise FoldframeError("foldframe scene from-surface: give the surface file (scene from-surface SURFACE --out DIR)")
    prepared = prepare_surface_scene(args.surface, options_from_args(args), mask_path=args.mask,
                                     regions_path=args.regions)
    for line in prepared.report:
        print(line)
    paths = write_scene_folder(prepared, args.out, measure_dt=not args.no_dt)
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    print(f"next: foldframe run {paths['continuum']}")
    return 0


def write_scene_folder(prepared: "PreparedScene", out: str | Path, measure_dt: bool = True) -> dict[str, Path]:
    """The scene's files, ``scene.toml`` and ``continuum.toml`` in ``out``; the paths by kind."""
    from foldframe.io.scene_files import write_scene

    out = Path(out)
    paths = write_scene(prepared.scene, out)
    scene_table: dict[str, Any] = {"surface": paths["surface"].name, "noise": 0.01, "noise_length": 2.0}
    for key in ("mask", "regions"):
        if key in paths:
            scene_table[key] = paths[key].name
    continuum = continuum_spec(prepared.scene.regions)
    time_table: dict[str, Any] = {}
    note = "not measured (--no-dt): the continuum preset's own"
    if measure_dt:
        bound = measured_dt(prepared, continuum, scene_table, out)
        preset_dt = continuum["time"]["dt"]
        time_table["dt"] = min(preset_dt, nice_step(DT_SAFETY * bound, continuum["time"]["snapshot_every"]))
        note = (f"the continuum preset's measured stable step on this mesh is {bound:.4g}: the preset's "
                f"{preset_dt:g}, or {DT_SAFETY:g} of that bound rounded down when smaller")
        print(f"time step: {time_table['dt']:g} ({note})")
    scene_toml = out / "scene.toml"
    made = "".join(f"#   {line}\n" for line in prepared.report)
    scene_toml.write_text(f"# made by foldframe scene from-surface {prepared.source}:\n{made}"
                          f"# a spec extends it: extends = \"{scene_toml}\"\n"
                          f"name = {json.dumps(prepared.scene.name)}\n\n"
                          + to_toml({"scene": scene_table, "time": time_table}, {"time": f"dt: {note}"}))
    continuum_toml = out / "continuum.toml"
    continuum.pop("scene", None)
    continuum["time"].pop("dt", None)
    continuum_toml.write_text("# the continuum preset (hypotheses/continuum/base.toml) on this scene\n"
                              "extends = \"scene.toml\"\n" + to_toml(continuum))
    return {**paths, "scene": scene_toml, "continuum": continuum_toml}


def continuum_spec(regions: dict) -> dict:
    """The continuum preset as a dict, with the medial wall's zero growth when ``regions`` has one."""
    from foldframe.experiments.paper_model import hypotheses_dir
    from foldframe.experiments.spec import read_spec_dict

    data = read_spec_dict(hypotheses_dir().joinpath(*CONTINUUM))
    data["name"] = "continuum-own-surface"
    data["description"] = "The continuum preset on a scene made by foldframe scene from-surface"
    if NO_GROWTH["region"] in regions:
        data["forces"]["regional-growth"] = dict(NO_GROWTH)
    return data


def measured_dt(prepared: "PreparedScene", continuum: dict, scene_table: dict, out: Path) -> float:
    """The continuum preset's measured stable step (Lanczos) on the prepared scene, time units."""
    from foldframe.core.stability import with_measured_bound
    from foldframe.experiments.experiment import build_simulation
    from foldframe.experiments.spec_loader import plan_from_dict

    data = copy.deepcopy(continuum)
    data["scene"] = scene_table
    data["integrator"]["stability"] = "off"
    plan = plan_from_dict(data, "continuum preset on the new scene", base_dir=out)
    sim = build_simulation(plan.spec, plan.registry, out, scene=prepared.scene)
    return float(with_measured_bound(sim.check_stability(), sim).measured_dt_max)


def nice_step(dt_max: float, snapshot_every: float) -> float:
    """The largest of :data:`NICE_STEPS` at most ``dt_max`` that divides ``snapshot_every``."""
    for step in NICE_STEPS:
        ratio = snapshot_every / step
        if step <= dt_max and abs(ratio - round(ratio)) < 1e-9:
            return step
    return NICE_STEPS[-1]


def to_toml(data: dict, comments: dict[str, str] | None = None) -> str:
    """A spec dict (tables of tables of scalars and lists) as TOML text; top-level scalars first."""
    comments = comments or {}
    lines = [f"{k} = {_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for key, table in data.items():
        if isinstance(table, dict):
            lines += _table([key], table, comments)
    return "\n".join(lines) + "\n"


def _table(path: list[str], table: dict, comments: dict[str, str]) -> list[str]:
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
    has_tables = any(isinstance(v, dict) for v in table.values())
    lines = [] if has_tables and not scalars else ["", f"[{'.'.join(_key(p) for p in path)}]"]
    if path[0] in comments and len(path) == 1:
        lines.append(f"# {comments[path[0]]}")
    lines += [f"{_key(k)} = {_value(v)}" for k, v in scalars.items()]
    for key, sub in table.items():
        if isinstance(sub, dict):
            lines += _table([*path, key], sub, comments)
    return lines


def _key(key: str) -> str:
    return key if key.replace("-", "").replace("_", "").isalnum() else json.dumps(key)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value) if value == value and abs(value) != float("inf") else ("nan" if value != value else
                                                                                   ("inf" if value > 0 else "-inf"))
    return json.dumps(value) if isinstance(value, str) else str(value)
