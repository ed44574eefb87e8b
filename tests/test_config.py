from dataclasses import dataclass, field
from typing import ClassVar

import pytest

from hpr.config import apply_overrides, check_ranges, load_config
from hpr.errors import HprError


@dataclass
class Inner:
    width: int = 64
    rate: float = 1e-3
    names: tuple[str, ...] = ("a", "b")


@dataclass
class Outer:
    epochs: int = 300
    mode: str = "si"
    torque: bool = False
    limit: float | None = None
    inner: Inner = field(default_factory=Inner)


def test_defaults_then_toml_then_overrides(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text('epochs = 10\n[inner]\nwidth = 32\nnames = ["x"]\n')
    cfg = load_config(Outer, toml, ["inner.rate=0.5", "torque=true", "limit=2.5"])
    assert cfg.epochs == 10 and cfg.inner.width == 32 and cfg.inner.names == ("x",)
    assert cfg.inner.rate == 0.5 and cfg.torque is True and cfg.limit == 2.5
    assert cfg.mode == "si"


def test_optional_none_and_types():
    cfg = apply_overrides(Outer(limit=1.0), ["limit=none", "epochs=12"])
    assert cfg.limit is None and cfg.epochs == 12 and isinstance(cfg.epochs, int)


@pytest.mark.parametrize(
    "override, words",
    [
        ("nope=1", "unknown config key 'nope'"),
        ("inner.depth=3", "unknown config key 'inner.depth'"),
        ("epochs=1.5", "not an integer"),
        ("torque=maybe", "not a boolean"),
        ("inner=3", "is a table"),
        ("epochs", "key=value"),
    ],
)
def test_bad_overrides_are_one_line_errors(override, words):
    with pytest.raises(HprError, match=words):
        apply_overrides(Outer(), [override])


def test_bad_toml(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("epochs = = 3")
    with pytest.raises(HprError, match="not valid TOML"):
        load_config(Outer, bad)
    with pytest.raises(HprError, match="does not exist"):
        load_config(Outer, tmp_path / "missing.toml")
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[inner]\ncolour = 'red'\n")
    with pytest.raises(HprError, match="inner.colour"):
        load_config(Outer, unknown)


@dataclass
class Ranged:
    """A config with a documented range beside the default one."""

    RANGES: ClassVar[dict[str, str]] = {"share": "(0, 1]", "offset": "any"}
    rate: float = 1e-3
    share: float = 0.5
    offset: float = -2.0
    steps: int = 3
    sizes: tuple[float, ...] = (1.0, 2.0)
    cap: float | None = None


@pytest.mark.parametrize(
    "override, words",
    [
        ("rate=-1", r"'rate' must be in \[0, inf\), not -1.0"),
        ("share=0", r"'share' must be in \(0, 1\], not 0.0"),
        ("share=1.5", r"'share' must be in \(0, 1\]"),
        ("steps=-2", r"'steps' must be in \[0, inf\)"),
        ("sizes=1,-3", r"'sizes' must be in \[0, inf\), not -3.0"),
        ("cap=-0.5", r"'cap' must be in \[0, inf\)"),
        ("rate=nan", "not a finite number"),
        ("rate=inf", "not a finite number"),
        ("rate=1e999", "not a finite number"),
        ("steps=nan", "not an integer"),
        ("steps=inf", "not an integer"),
        ("steps=1e400", "not an integer"),
    ],
)
def test_numbers_out_of_range_or_not_finite_are_one_line_errors(override, words):
    with pytest.raises(HprError, match=words) as info:
        load_config(Ranged, None, [override])
    assert "\n" not in str(info.value)


def test_ranges_accept_their_bounds_and_signed_fields():
    cfg = load_config(Ranged, None, ["share=1", "offset=-40", "rate=0", "cap=none"])
    assert cfg.share == 1.0 and cfg.offset == -40.0 and cfg.rate == 0.0 and cfg.cap is None


def test_a_range_error_from_a_toml_file_names_the_file(tmp_path):
    toml = tmp_path / "mine.toml"
    toml.write_text("rate = -0.1\n")
    with pytest.raises(HprError, match=r"config file .*mine.toml: config key 'rate' must be in \[0, inf\)"):
        load_config(Ranged, toml)
    toml.write_text("steps = 'three'\n")
    with pytest.raises(HprError, match=r"mine.toml: config key 'steps'"):
        load_config(Ranged, toml)


def test_check_ranges_lists_every_problem_of_a_config_built_in_python():
    with pytest.raises(HprError, match=r"'rate'.*; config key 'share'"):
        check_ranges(Ranged(rate=-1.0, share=2.0))


def test_every_shipped_config_and_preset_passes_its_own_ranges():
    from hpr.bench.make import BenchConfig
    from hpr.config import field_range, in_range
    from hpr.demo import DemoConfig
    from hpr.hand.generator.config import BuiltinHandConfig
    from hpr.hand.poses import PoseCorpusConfig
    from hpr.pipeline.runner import RunConfig
    from hpr.refine.config import PRESETS, preset_config

    for cls in (RunConfig, DemoConfig, BenchConfig, BuiltinHandConfig, PoseCorpusConfig):
        check_ranges(cls())
    for name in PRESETS:
        check_ranges(preset_config(name))
    # A RANGES key that names no field would be a silently ignored range.
    import dataclasses
    import typing

    seen = set()

    def walk(cls):
        if cls in seen:
            return
        seen.add(cls)
        names = {f.name for f in dataclasses.fields(cls)}
        assert set(getattr(cls, "RANGES", {})) <= names, cls
        for key in getattr(cls, "RANGES", {}):
            in_range(0.0, field_range(cls, key))  # parses
        for typ in typing.get_type_hints(cls).values():
            if dataclasses.is_dataclass(typ):
                walk(typ)

    for cls in (RunConfig, DemoConfig, BenchConfig, BuiltinHandConfig, PoseCorpusConfig):
        walk(cls)


@pytest.mark.parametrize(
    "toml, words",
    [
        ("sizes = 5\n", "is not a list"),  # a scalar where a tuple belongs (was a TypeError)
        ("sizes = {a = 1}\n", "is not a list"),  # a table was taken as its keys
        ('"a\\nb" = 1\n', r"unknown config key 'a\\nb'"),  # the key echoed on one line
    ],
)
def test_fuzzer_found_toml_cases_are_one_line_errors(tmp_path, toml, words):
    path = tmp_path / "c.toml"
    path.write_text(toml)
    with pytest.raises(HprError, match=words) as info:
        load_config(Ranged, path)
    assert "\n" not in str(info.value)


def test_run_config_bounds_workers_threads_and_seed():
    from hpr.pipeline.runner import RunConfig

    for bad in ("workers=1e300", "torch_threads=100000000000", "seed=99999999999999999999", "seed=-1"):
        with pytest.raises(HprError, match="must be in"):
            load_config(RunConfig, None, [bad])


def test_flags_apply_after_the_file_and_the_overrides(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text("epochs = 10\n")
    cfg = load_config(Outer, toml, ["epochs=20", "mode=x"], flags=["epochs=30"])
    assert cfg.epochs == 30 and cfg.mode == "x"
    assert load_config(Outer, toml, ["epochs=20"]).epochs == 20
