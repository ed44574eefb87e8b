from dataclasses import dataclass, field

import pytest

from hpr.config import apply_overrides, load_config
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
