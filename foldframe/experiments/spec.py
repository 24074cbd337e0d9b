"""Experiment specs: TOML files validated by pydantic.

A spec names the scene, the model time, the integrator, the force and
constraint plugins with their parameters, a seed, and (for hypotheses) a sweep
and claims.  ``extends = "base.toml"`` merges the spec over a base spec, so a
hypothesis file lists only what differs.  Plugin parameters are validated
against each plugin's own parameter model when the spec loads, and so is every
run of its sweep (each as the spec that extends this one with the run's values
would be); every error is one line naming the file, the line where it can be
found, and the key (:class:`Origin`).
"""
from __future__ import annotations

import copy
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, field_validator, model_validator

from foldframe.errors import PluginError, SpecError


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PushSpec(_Strict):
    """Initial geometry change (hypothesis 4): push a region inwards along the vertex normals."""

    region: str = Field(description="name of a scene region")
    depth: float = Field(2.0, description="largest inward displacement, mm (0: no push)", ge=0)
    smooth: float = Field(3.0, description="width of the smooth fall-off at the region border, mm", ge=0)


class SceneSpec(_Strict):
    """The initial surface and environment: a built-in scene or the user's own files."""

    builtin: str | None = Field("fetal22", description="name of a built-in scene (None when files are given)")
    params: dict[str, Any] = Field(default_factory=dict, description="parameters of the built-in scene")
    surface: str | None = Field(None, description="surface file (GIFTI, FreeSurfer, PLY, OBJ, STL, OFF)")
    mask: str | None = Field(None, description="NIfTI voxel mask of constraint tissues (nonzero = constraint)")
    regions: str | None = Field(None, description="region file (GIFTI label, FreeSurfer annot/label, .npy)")
    noise: float = Field(0.01, description="seeded random displacement along the normals at t = 0, mm", ge=0)
    push: PushSpec | None = None

    @model_validator(mode="after")
    def _one_source(self) -> "SceneSpec":
        if self.surface is not None:
            self.builtin = None
        if self.builtin is None and self.surface is None:
            raise ValueError("give either builtin = NAME or surface = FILE")
        return self


class TimeSpec(_Strict):
    """Model time: one paper iteration is one time unit (docs/model.md)."""

    t_end: float = Field(200.0, description="end of the run, time units", ge=0)
    dt: float = Field(0.05, description="time step, time units", gt=0)
    snapshot_every: float = Field(10.0, description="model time between snapshots", gt=0)
    check_every: int = Field(20, description="steps between blow-up checks", ge=1)

    @model_validator(mode="after")
    def _whole_steps(self) -> "TimeSpec":
        ratio = self.snapshot_every / self.dt
        if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
            raise ValueError(f"snapshot_every = {self.snapshot_every} is not a whole number of steps of dt = {self.dt}")
        return self


class IntegratorSpec(BaseModel):
    """The integrator: a registered one by ``name``; every other key is one of its parameters.

    ``beta`` and ``gamma`` are declared here (the Newmark family's parameters, sweepable as
    ``integrator.beta`` / ``integrator.gamma``); an integrator without such a parameter
    (``quasi-static``) ignores them, so a spec may switch integrators over a base spec that
    sets them.  Any other key must be a parameter of the named integrator's ``Params``;
    after validation every parameter, defaults included, is in :attr:`params`.
    """

    model_config = ConfigDict(extra="allow")

    name: str = Field("newmark", description="a registered integrator ('newmark', 'implicit-newmark', "
                      "'quasi-static', ...; `foldframe plugins` lists them)")
    beta: float | None = Field(None, description="Newmark beta (0 = explicit; 'newmark' default 0, "
                               "'implicit-newmark' default 0.25)", ge=0, le=0.5)
    gamma: float | None = Field(None, description="Newmark gamma (0 = the paper's corner, 0.5 = central "
                                "difference / average acceleration)", ge=0, le=1)
    stability: Literal["error", "measured", "off"] = Field(
        "error", description="start-of-run stability check of the explicit family: 'error' refuses a dt above "
        "Gershgorin's (safe) bound, 'measured' only above the measured (Lanczos) bound, 'off' does not check")

    @property
    def params(self) -> dict[str, Any]:
        """The integrator's validated parameters (defaults filled in), for its ``Params`` model."""
        out = {k: v for k, v in (("beta", self.beta), ("gamma", self.gamma)) if v is not None}
        out.update(self.__pydantic_extra__ or {})
        return out

    @model_validator(mode="after")
    def _integrator_params(self) -> "IntegratorSpec":
        from pydantic_core import PydanticCustomError

        from foldframe.core.registry import discover

        def fail(loc: str, kind: str, message: str, value: Any) -> ValidationError:
            return ValidationError.from_exception_data(
                "IntegratorSpec", [{"type": PydanticCustomError(kind, message), "loc": (loc,), "input": value}])

        try:
            info = discover().integrator(self.name)
        except PluginError as exc:
            raise fail("name", "unknown_integrator", str(exc).replace("{", "(").replace("}", ")"),
                       self.name) from None
        model = info.cls.Params
        given = dict(self.__pydantic_extra__ or {})
        for key in ("beta", "gamma"):
            value = getattr(self, key)
            if value is not None and key in model.model_fields:
                given[key] = value
        unknown = [key for key in given if key not in model.model_fields]
        if unknown:
            allowed = ", ".join(model.model_fields) or "none"
            raise fail(unknown[0], "unknown_parameter",
                       f"unknown parameter of integrator '{self.name}'; allowed: {allowed}", given[unknown[0]])
        validated = model(**given).model_dump()
        for key in ("beta", "gamma"):
            object.__setattr__(self, key, validated.pop(key, None))
        self.__pydantic_extra__ = validated
        return self


class Claim(_Strict):
    """A hypothesis' claim: ``measure`` of run ``left`` compared with that of run ``right``."""

    measure: str
    left: str | dict[str, Any]
    op: Literal[">", "<", ">=", "<=", "!="] = ">"
    right: str | dict[str, Any]
    at: float | Literal["end"] = "end"
    region: str | None = Field(None, description="map claims: a scene region")
    where: Literal["all", "inside", "outside"] = Field("all", description="map claims: where to compare")
    smooth: float = Field(5.0, description="map claims: Gaussian smoothing of the maps, mm (0: none)", ge=0)
    description: str = ""


class HealthSpec(_Strict):
    """When a run counts as blown up (:class:`foldframe.core.health.HealthLimits`); checked every
    ``time.check_every`` steps and at every snapshot."""

    max_step_fraction: float = Field(0.25, description="a vertex may move at most this fraction of the mean "
                                     "edge length per step", gt=0)
    max_stretch: float = Field(3.0, description="largest edge length over rest length", gt=1)
    min_stretch: float = Field(1.0 / 3.0, description="smallest edge length over rest length", gt=0, lt=1)


class SweepSpec(_Strict):
    """A grid over dotted parameter paths and/or a list of named variants."""

    grid: dict[str, list[Any]] = Field(default_factory=dict)
    variants: dict[str, dict[str, Any]] = Field(default_factory=dict)
    seeds: list[int] = Field(default_factory=list)


class Spec(_Strict):
    """One experiment (or, with a sweep, a family of them)."""

    name: str = "experiment"
    description: str = ""
    extends: str | None = None
    seed: int = 0
    density: float = Field(1.0, description="surface density rho, mass per mm^2", gt=0)
    scene: SceneSpec = Field(default_factory=SceneSpec)
    time: TimeSpec = Field(default_factory=TimeSpec)
    integrator: IntegratorSpec = Field(default_factory=IntegratorSpec)
    health: HealthSpec = Field(default_factory=HealthSpec)
    forces: dict[str, dict[str, Any]] = Field(default_factory=dict)
    constraints: dict[str, dict[str, Any]] = Field(default_factory=dict)
    sweep: SweepSpec | None = None
    claims: list[Claim] = Field(default_factory=list)
    #: the file (or label) the spec was loaded from, named by the errors of its sweep's runs
    _source: str | None = PrivateAttr(None)

    @field_validator("forces", "constraints", mode="before")
    @classmethod
    def _tables(cls, value: Any) -> Any:
        if isinstance(value, dict):
            for key, params in value.items():
                if params is None:
                    value[key] = {}
                elif not isinstance(params, dict):
                    raise ValueError(f"'{key}' must be a table of parameters, got {params!r}")
        return value


# ---------------------------------------------------------------------------------------------
def deep_merge(base: dict, override: dict) -> dict:
    """``override`` merged over ``base`` (tables merge key by key; other values replace)."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def read_spec_dict(path: Path, _seen: tuple[Path, ...] = ()) -> dict:
    """The spec's TOML as a dict with ``extends`` resolved (relative to the file)."""
    path = Path(path)
    if not path.exists():
        raise SpecError(f"{path}: spec file not found")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    base_name = data.get("extends")
    if base_name:
        base_path = (path.parent / base_name).resolve()
        if base_path in _seen:
            raise SpecError(f"{path}: extends = {base_name!r} makes a cycle")
        if not base_path.exists():
            raise SpecError(Origin(path).error(["extends"], "file not found", key=f"extends = {base_name!r}"))
        base = read_spec_dict(base_path, (*_seen, base_path))
        base.pop("extends", None)
        drop_other_integrators_params(base, data)
        data = deep_merge(base, {k: v for k, v in data.items() if k != "extends"})
        _resolve_paths(data, path.parent, base_path.parent, base)
    return data


def drop_other_integrators_params(base: dict, child: dict) -> None:
    """A child naming another integrator does not inherit the base integrator's parameters
    (only ``stability``): ``beta = 0`` of the explicit Newmark is no parameter of an implicit one.
    ``base`` is changed in place; the same rule holds for a sweep's runs over their spec."""
    base_integrator = base.get("integrator", {})
    new_name = child.get("integrator", {}).get("name")
    if new_name is not None and new_name != base_integrator.get("name", "newmark"):
        base["integrator"] = {k: v for k, v in base_integrator.items() if k == "stability"}


def _resolve_paths(data: dict, here: Path, base_dir: Path, base: dict) -> None:
    """Scene files inherited from a base spec stay relative to the base spec's folder."""
    scene = data.get("scene", {})
    for key in ("surface", "mask", "regions"):
        if key in scene and scene[key] == base.get("scene", {}).get(key) and scene[key] is not None:
            scene[key] = str((base_dir / scene[key]).resolve())


def find_line(path: Path, loc: list[str | int]) -> int | str:
    """Best-effort line number of a dotted key in a TOML file ("?" when not found)."""
    try:
        lines = Path(path).read_text().splitlines()
    except OSError:
        return "?"
    keys = [str(k) for k in loc if not (isinstance(k, int) or str(k).isdigit())]
    if not keys:
        return "?"
    header_re = re.compile(r"^\s*\[+\s*([^\]]+?)\s*\]+")
    current: list[str] = []
    best: int | str = "?"
    for number, line in enumerate(lines, start=1):
        m = header_re.match(line)
        if m:
            current = [p.strip().strip('"') for p in m.group(1).split(".")]
            if current == keys and best == "?":
                best = number
            continue
        m = _KEY_RE.match(line)
        name = next((g for g in m.groups() if g is not None), None) if m else None
        if name is not None and current + [name] == keys:
            return number
        if (name is not None and len(current) < len(keys) and current == keys[: len(current)]
                and name == keys[len(current)] and best == "?"):
            best = number
    return best


#: a TOML key at the start of a line: bare, or quoted (``"integrator.tol" = [...]`` in ``[sweep.grid]``)
_KEY_RE = re.compile(r"""^\s*(?:"([^"]*)"|'([^']*)'|([A-Za-z0-9_\-]+))\s*=""")


@dataclass(frozen=True)
class Origin:
    """Where a spec's keys were written: every spec error is made here, as one line
    ``file:line: dotted.key: message`` (``file: ...`` when the line is not found).

    file : the spec file, or a label for a spec given as a dict (None: no ``file:line:`` part)
    run : for one run of a sweep, its name (``file:line: sweep run 'NAME': dotted.key: ...``)
    entries : for one run of a sweep, dotted path -> TOML location of the sweep entry that set it
        (``"integrator.tol" -> ("sweep", "grid", "integrator.tol")``): an error at that path, inside
        it or at a table holding it gives the entry's line, not that of the spec's own table
    """

    file: str | Path | None
    run: str | None = None
    entries: dict[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """The file, else the sweep run, for messages made elsewhere (claims)."""
        if self.file is not None:
            return str(self.file)
        return f"sweep run '{self.run}'" if self.run else "<dict>"

    def line(self, loc: list[str | int] | tuple) -> int | str:
        """The line of ``loc`` (a dotted key as a list) in the file, "?" when not found."""
        if self.file is None:
            return "?"
        dotted = ".".join(str(p) for p in loc)
        for path, entry in self.entries.items():
            if dotted and (dotted == path or dotted.startswith(path + ".") or path.startswith(dotted + ".")):
                return find_line(Path(self.file), list(entry))
        return find_line(Path(self.file), list(loc))

    def error(self, loc: list[str | int] | tuple, message: str, key: str | None = None) -> str:
        """One error line about ``loc``; ``key`` is written instead of the dotted ``loc`` when given."""
        line = self.line(loc)
        where = "" if self.file is None else f"{self.file}: " if line == "?" else f"{self.file}:{line}: "
        run = f"sweep run '{self.run}': " if self.run else ""
        return f"{where}{run}{'.'.join(str(p) for p in loc) if key is None else key}: {message}"


def _origin(source: "str | Path | Origin") -> Origin:
    return source if isinstance(source, Origin) else Origin(source)


def _format_validation_error(origin: Origin, exc: ValidationError, prefix: list[str] | None = None) -> str:
    err = exc.errors()[0]
    loc = [*(prefix or []), *[str(p) for p in err["loc"]]]
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        msg = "unknown key"
    more = f" (and {len(exc.errors()) - 1} more)" if len(exc.errors()) > 1 else ""
    value = f" (got {err['input']!r})" if err["type"] not in ("extra_forbidden", "missing") else ""
    return origin.error(loc, f"{msg}{value}{more}")


def load_spec(path: str | Path, registry=None) -> Spec:
    """Read, merge, validate a spec file: every plugin's parameters, and every run of its sweep."""
    path = Path(path)
    return _validated(read_spec_dict(path), Origin(path), registry)


def _validated(data: dict, origin: Origin, registry=None) -> Spec:
    """``data`` as a Spec, checked through and through; every mistake is one SpecError line."""
    try:
        spec = Spec.model_validate(data)
    except ValidationError as exc:
        raise SpecError(_format_validation_error(origin, exc)) from None
    validate_plugins(spec, origin, registry)
    if origin.file is not None:
        spec._source = str(origin.file)
    if spec.sweep is not None:  # every run, validated before anything runs
        from foldframe.experiments.sweep_grid import expand_sweep

        expand_sweep(spec, registry)
    return spec


def reported_measures(spec: Spec, registry) -> list[str]:
    """Names of the scalar series the spec's plugins report at snapshots."""
    names: list[str] = []
    for section, lookup in (("forces", registry.force), ("constraints", registry.constraint)):
        for name in getattr(spec, section):
            names.extend(lookup(name).cls.reports)
    return names


def validate_plugins(spec: Spec, path: "Path | str | Origin", registry=None) -> None:
    """Check every plugin name and its parameters against the plugin's own model."""
    from foldframe.core.registry import discover

    origin = _origin(path)
    registry = registry or discover()
    for section, lookup in (("forces", registry.force), ("constraints", registry.constraint)):
        for name, params in getattr(spec, section).items():
            try:
                info = lookup(name)
            except PluginError as exc:
                raise SpecError(origin.error([section, name], str(exc))) from None
            try:
                info.cls.Params(**params)
            except ValidationError as exc:
                err = exc.errors()[0]
                loc = [section, name, *[str(p) for p in err["loc"]]]
                if err["type"] == "extra_forbidden":
                    allowed = ", ".join(info.cls.Params.model_fields)
                    msg = f"unknown parameter of '{name}'; allowed: {allowed}"
                else:
                    msg = f"{err['msg']} (got {err['input']!r})"
                raise SpecError(origin.error(loc, msg)) from None
    from foldframe.experiments.claims import validate_claims

    validate_claims(spec.claims, reported_measures(spec, registry), origin.label)


def spec_from_dict(data: dict, source: "str | Origin" = "<dict>", registry=None) -> Spec:
    """Validate a spec given as a dict (for the Python API and sweeps); ``source`` names it in errors."""
    return _validated(data, _origin(source), registry)
