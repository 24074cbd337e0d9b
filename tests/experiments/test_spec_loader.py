"""Specs: validated when they load, every mistake reported in one line with file, line and key."""
import pytest

from foldframe.errors import SpecError
from foldframe.experiments.spec_loader import spec_from_file


def test_a_valid_spec_loads_with_plugin_defaults_untouched(write_spec):
    spec = spec_from_file(write_spec())
    assert list(spec.forces) == ["elasticity", "bending", "logistic-growth", "damping"]
    assert spec.forces["elasticity"] == {"Kc": 1.0}
    assert spec.time.dt == 0.05 and spec.integrator.gamma == 0.5


def test_extends_merges_only_what_differs(write_spec):
    write_spec(name="base.toml")
    child = write_spec("""
        extends = "base.toml"
        name = "child"
        [forces.logistic-growth]
        m = 0.004
        [constraints.skull]
        mode = "none"
        """, name="child.toml")
    spec = spec_from_file(child)
    assert spec.name == "child"
    assert spec.forces["logistic-growth"] == {"m": 0.004}
    assert spec.forces["elasticity"] == {"Kc": 1.0}          # inherited
    assert spec.constraints["skull"] == {"mode": "none"}


@pytest.mark.parametrize("extra, expected", [
    ("[forces.elastisity]\nKc = 1\n", r"forces\.elastisity: unknown force plugin 'elastisity'; known: .*elasticity"),
    ("[forces.bending]\nKbb = 1\n", r"forces\.bending\.Kbb: unknown parameter of 'bending'; allowed: Kb"),
    ("[forces.damping]\nc = 'lots'\n", r"forces\.damping\.c: .*number"),
    ("[constraints.skull]\nmode = 'rubber'\n", r"constraints\.skull\.mode: .*static"),
    ("[time]\ndt = -0.05\n", r"time\.dt: .*greater than 0"),
    ("[scene]\nbuiltin = 'fetal22'\nsurface_file = 'x.gii'\n", r"scene\.surface_file: unknown key"),
    ("[[claims]]\nmeasure = 'gi'\nleft = 'a'\nright = 'b'\nop = '=>'\n", r"claims\.0\.op"),
])
def test_bad_specs_give_one_line_with_location(write_spec, extra, expected):
    base = write_spec().read_text()
    # later tables override: put the bad part where TOML allows it (replace the section)
    path = write_spec(_override(base, extra))
    with pytest.raises(SpecError, match=expected) as info:
        spec_from_file(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}:")
    line = message.split(":")[1]
    assert line.isdigit(), f"no line number in {message!r}"


def _override(base: str, extra: str) -> str:
    """Replace (or add) the TOML table that ``extra`` starts with."""
    header = extra.splitlines()[0]
    lines = base.splitlines()
    if header in lines:
        start = lines.index(header)
        end = start + 1
        while end < len(lines) and not lines[end].startswith("["):
            end += 1
        lines[start:end] = extra.splitlines()
        return "\n".join(lines) + "\n"
    return base + "\n" + extra


def test_missing_and_broken_files(tmp_path, write_spec):
    with pytest.raises(SpecError, match="spec file not found"):
        spec_from_file(tmp_path / "nope.toml")
    with pytest.raises(SpecError, match="not valid TOML"):
        spec_from_file(write_spec("name = \n"))
    with pytest.raises(SpecError, match="extends = 'missing.toml': file not found"):
        spec_from_file(write_spec('extends = "missing.toml"\n'))


def test_snapshot_interval_must_be_whole_steps(write_spec):
    path = write_spec(_override(write_spec().read_text(), "[time]\ndt = 0.05\nsnapshot_every = 0.125\n"))
    with pytest.raises(SpecError, match="whole number of steps"):
        spec_from_file(path)


def test_a_child_switching_integrator_does_not_inherit_the_base_integrators_parameters(write_spec):
    write_spec(name="base.toml")  # gamma = 0.5 for the explicit Newmark
    child = write_spec("""
        extends = "base.toml"
        [integrator]
        name = "implicit-newmark"
        """, name="child.toml")
    spec = spec_from_file(child)
    assert spec.integrator.name == "implicit-newmark"
    assert spec.integrator.params["beta"] == 0.25  # the implicit scheme's own default, not base's 0


def test_a_sweep_is_validated_run_by_run_when_the_spec_loads(write_spec):
    """A run's mistake names the file and the line of its sweep entry (a quoted dotted key)."""
    path = write_spec(t_end=2.0, extra='[sweep.grid]\n"constraints.skull.mode" = ["static", "rubber"]\n')
    with pytest.raises(SpecError) as info:
        spec_from_file(path)
    message = str(info.value)
    line = next(i for i, text in enumerate(path.read_text().splitlines(), 1) if '"constraints.skull.mode"' in text)
    assert "\n" not in message
    assert message.startswith(f"{path}:{line}: sweep run 'skull_mode=rubber': constraints.skull.mode: "), message
    assert "(got 'rubber')" in message
