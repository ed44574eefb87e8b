"""Configuration dataclasses: load from TOML, override from the command line.

Every tunable of hpr is a field of a (possibly nested) dataclass with a documented
default. :func:`load_config` builds one from an optional TOML file, then applies
``key=value`` overrides such as ``"refine.epochs=50"`` (dotted keys reach nested
dataclasses). Unknown keys and values of the wrong type are errors, never ignored.

Every number has a range, checked by :func:`check_ranges` whenever a config is
loaded: finite, and ``[0, inf)`` unless the class's ``RANGES`` (a ``ClassVar``
mapping field names to intervals such as ``"(0, 1)"``, ``"[1, inf)"`` or ``"any"``)
says otherwise. An error names the key, the range and the value, and the TOML file
when the value came from one.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
import typing
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TypeVar

from hpr.errors import HprError

C = TypeVar("C")


def _field_types(cls) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _coerce(value: Any, typ: Any, key: str) -> Any:
    """Convert a TOML or command-line value to the field's declared type."""
    origin = typing.get_origin(typ)
    args = typing.get_args(typ)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            if type(None) in args:
                return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key)
            except HprError:
                continue
        raise HprError(f"config key '{key}': cannot use {value!r} as {typ}")
    if origin is typing.Literal:
        if value not in args:
            raise HprError(f"config key '{key}': {value!r} is not one of {list(args)}")
        return value
    if origin in (tuple, list):
        if isinstance(value, str):
            value = [v for v in value.replace(",", " ").split() if v]
        if not isinstance(value, (list, tuple)):
            raise HprError(f"config key '{key}': {value!r} is not a list")
        inner = args[0] if args else Any
        items = [_coerce(v, inner, key) for v in value]
        return tuple(items) if origin is tuple else items
    if typ is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "1", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("false", "0", "no", "off"):
            return False
        raise HprError(f"config key '{key}': {value!r} is not a boolean")
    if typ is int:
        if isinstance(value, bool):
            raise HprError(f"config key '{key}': {value!r} is not an integer")
        try:
            as_float = float(value)
        except (TypeError, ValueError, OverflowError):
            raise HprError(f"config key '{key}': {value!r} is not an integer") from None
        if not math.isfinite(as_float) or as_float != int(as_float):
            raise HprError(f"config key '{key}': {value!r} is not an integer")
        return int(as_float)
    if typ is float:
        if isinstance(value, bool):
            raise HprError(f"config key '{key}': {value!r} is not a number")
        try:
            as_float = float(value)
        except (TypeError, ValueError, OverflowError):
            raise HprError(f"config key '{key}': {value!r} is not a number") from None
        if not math.isfinite(as_float):
            raise HprError(f"config key '{key}': {value!r} is not a finite number")
        return as_float
    if typ is str:
        if not isinstance(value, str):
            raise HprError(f"config key '{key}': {value!r} is not a string")
        return value
    if typ is Any:
        return value
    return value


def from_dict(cls: type[C], data: dict[str, Any], prefix: str = "") -> C:
    """Build dataclass ``cls`` from a (nested) dict, checking keys and types."""
    types = _field_types(cls)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        full = f"{prefix}{key}"
        if key not in types:
            raise HprError(f"unknown config key {full!r} (known: {', '.join(sorted(types))})")
        typ = types[key]
        if dataclasses.is_dataclass(typ):
            if not isinstance(value, dict):
                raise HprError(f"config key '{full}' must be a table")
            kwargs[key] = from_dict(typ, value, prefix=f"{full}.")
        else:
            kwargs[key] = _coerce(value, typ, full)
    return cls(**kwargs)


def to_dict(cfg: Any) -> dict[str, Any]:
    """A plain nested dict of a config dataclass (for JSON summaries).

    Tuples become lists, as JSON reads them back, so a saved config equals the one saved.
    """
    return dataclasses.asdict(cfg, dict_factory=lambda items: {k: _as_list(v) for k, v in items})


def _as_list(value: Any) -> Any:
    return [_as_list(v) for v in value] if isinstance(value, (tuple, list)) else value


def apply_overrides(cfg: C, overrides: Iterable[str]) -> C:
    """Return a copy of ``cfg`` with ``key=value`` overrides applied.

    ``key`` may be dotted to reach nested dataclasses: ``"force.width=64"``.
    """
    for item in overrides:
        if "=" not in item:
            raise HprError(f"override '{item}' is not of the form key=value")
        key, raw = item.split("=", 1)
        cfg = _set(cfg, key.strip().split("."), raw.strip(), key.strip())
    return cfg


def _set(obj: Any, path: list[str], raw: str, full: str) -> Any:
    types = _field_types(type(obj))
    head = path[0]
    if head not in types:
        raise HprError(f"unknown config key {full!r} (known: {', '.join(sorted(types))})")
    if len(path) == 1:
        if dataclasses.is_dataclass(types[head]):
            raise HprError(f"config key '{full}' is a table; set one of its fields")
        return dataclasses.replace(obj, **{head: _coerce(raw, types[head], full)})
    child = getattr(obj, head)
    if not dataclasses.is_dataclass(child):
        raise HprError(f"config key '{full}': '{head}' has no fields")
    return dataclasses.replace(obj, **{head: _set(child, path[1:], raw, full)})


def load_config(
    cls: type[C],
    toml_path: str | Path | None = None,
    overrides: Iterable[str] = (),
    *,
    base: C | None = None,
    flags: Iterable[str] = (),
) -> C:
    """Defaults of ``cls`` (or ``base``), then the TOML file (if given), then the
    overrides, then the flags.

    This is every command's precedence rule: preset (``base``), ``--config`` file,
    ``--set key=value``, then the command's own options (``--epochs``, ``--seed``, ...),
    so that an option typed on the command line always wins.

    Parameters
    ----------
    cls : dataclass type
    toml_path : str or Path, optional
        A TOML file whose tables mirror the dataclass fields.
    overrides : iterable of str
        ``key=value`` strings (``--set``).
    base : cls instance, optional
        Start from this instead of ``cls()`` (a preset, for instance).
    flags : iterable of str
        ``key=value`` strings that explicit command-line options stand for, applied
        last.
    """
    cfg = base if base is not None else cls()
    if toml_path is not None:
        path = Path(toml_path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise HprError(f"config file {path} does not exist") from None
        except IsADirectoryError:
            raise HprError(f"config file {path} is a folder, not a TOML file") from None
        except UnicodeDecodeError:
            raise HprError(f"config file {path} is not UTF-8 text") from None
        except OSError as exc:
            raise HprError(f"config file {path} cannot be read ({exc.strerror or exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise HprError(f"config file {path} is not valid TOML: {exc}") from None
        try:
            cfg = from_dict(cls, _deep_merge(to_dict(cfg), data))
            check_ranges(cfg)
        except HprError as exc:
            raise HprError(f"config file {path}: {exc}") from None
    cfg = apply_overrides(cfg, [*overrides, *flags])
    check_ranges(cfg)
    return cfg


#: The range of a number field that its class's ``RANGES`` does not name.
DEFAULT_RANGE = "[0, inf)"

_INTERVAL = re.compile(r"^\s*([\[(])\s*([^,\s]+)\s*,\s*([^\s\])]+)\s*([\])])\s*$")


def field_range(cls: type, name: str) -> str:
    """The documented range of number field ``name`` of config class ``cls``."""
    return getattr(cls, "RANGES", {}).get(name, DEFAULT_RANGE)


def in_range(value: float, interval: str) -> bool:
    """Whether finite ``value`` lies in ``interval`` ("[0, inf)", "(0, 1]", "any")."""
    if interval == "any":
        return True
    match = _INTERVAL.match(interval)
    if match is None:
        raise ValueError(f"malformed range {interval!r}")
    lo_bracket, lo, hi, hi_bracket = match.groups()
    lo_v, hi_v = float(lo), float(hi)
    above = value >= lo_v if lo_bracket == "[" else value > lo_v
    below = value <= hi_v if hi_bracket == "]" else value < hi_v
    return above and below


def check_ranges(cfg: Any, prefix: str = "") -> None:
    """Raise :class:`HprError` if a number of ``cfg`` (nested) is non-finite or out of range.

    Numbers are int and float fields, optional ones (None passes) and tuples of
    numbers; booleans are not numbers. All problems are named in one line.
    """
    problems = _range_problems(cfg, prefix)
    if problems:
        raise HprError("; ".join(problems))


def _range_problems(cfg: Any, prefix: str) -> list[str]:
    problems = []
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            problems += _range_problems(value, f"{key}.")
            continue
        values = value if isinstance(value, (tuple, list)) else (value,)
        numbers = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
        interval = field_range(type(cfg), f.name)
        for v in numbers:
            if not math.isfinite(v):
                problems.append(f"config key '{key}' must be a finite number, not {v}")
            elif not in_range(v, interval):
                problems.append(f"config key '{key}' must be in {interval}, not {v}")
    return problems


def _deep_merge(base: dict, update: dict) -> dict:
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out
