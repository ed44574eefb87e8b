"""A small YAML reader: the subset DexYCB's meta and calibration files use.

PyYAML is not a dependency of hpr, and these files use only block mappings and
sequences, flow lists of numbers, plain and quoted scalars and comments, so this
parser covers that subset and refuses anything else, naming the file and line.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from hpr.errors import HprError

_INT = re.compile(r"^[-+]?\d+$")
_FLOAT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def parse_yaml_subset(text: str, where: str) -> Any:
    """Parse the part of YAML that DexYCB's files use (PyYAML is not a dependency).

    Supported: block mappings and block sequences nested by indentation (a sequence
    may sit at its key's indentation, as PyYAML writes it), flow sequences ``[a, b]``
    (nested, and wrapped over several lines), comments, ``---``, and scalars: integers,
    floats, ``true``/``false``, ``null``/``~``, single- or double-quoted and plain
    strings. Anything else (anchors, tags, flow mappings, block scalars, multi-line
    plain strings) is refused.

    Parameters
    ----------
    text : str
    where : str
        The file, for error messages.

    Raises
    ------
    HprError
        One line naming ``where`` and the line number.
    """
    lines = _logical_lines(text, where)
    if not lines:
        return None
    value, end = _parse_block(lines, 0, lines[0][1], where)
    if end != len(lines):
        raise HprError(f"{where}: line {lines[end][0]}: unexpected indentation or content (YAML subset)")
    return value


def _strip_comment(line: str) -> str:
    """The line without a trailing ``# comment`` (a ``#`` inside quotes is kept)."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1] in " \t"):
            return line[:i]
    return line


def _bracket_depth(text: str) -> int:
    depth, quote = 0, None
    for ch in text:
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
    return depth


def _logical_lines(text: str, where: str) -> list[tuple[int, int, str]]:
    """(line number, indentation, content) per non-empty line; a flow sequence wrapped
    over several lines is joined into one."""
    out: list[tuple[int, int, str]] = []
    pending: list[Any] | None = None
    for number, raw in enumerate(text.splitlines(), start=1):
        if "\t" in raw[: len(raw) - len(raw.lstrip())]:
            raise HprError(f"{where}: line {number}: tab in indentation (YAML forbids it)")
        line = _strip_comment(raw).rstrip()
        if pending is not None:
            pending[2] += " " + line.strip()
            if _bracket_depth(pending[2]) <= 0:
                out.append(tuple(pending))
                pending = None
            continue
        if not line.strip() or line.strip() in ("---", "..."):
            continue
        entry = [number, len(line) - len(line.lstrip()), line.strip()]
        if _bracket_depth(entry[2]) > 0:
            pending = entry
        else:
            out.append(tuple(entry))
    if pending is not None:
        raise HprError(f"{where}: line {pending[0]}: unclosed '['")
    return out


def _parse_block(lines, i: int, indent: int, where: str) -> tuple[Any, int]:
    if lines[i][2] == "-" or lines[i][2].startswith("- "):
        return _parse_sequence(lines, i, indent, where)
    return _parse_mapping(lines, i, indent, where)


def _parse_sequence(lines, i: int, indent: int, where: str) -> tuple[list, int]:
    items = []
    while i < len(lines) and lines[i][1] == indent and (lines[i][2] == "-" or lines[i][2].startswith("- ")):
        number, _, content = lines[i]
        rest = content[1:].strip()
        i += 1
        if rest:
            if _split_key(rest) is not None:
                raise HprError(f"{where}: line {number}: mappings inside sequences are not supported (YAML subset)")
            items.append(_parse_scalar(rest, number, where))
        elif i < len(lines) and lines[i][1] > indent:
            value, i = _parse_block(lines, i, lines[i][1], where)
            items.append(value)
        else:
            items.append(None)
    return items, i


def _split_key(content: str) -> tuple[str, str] | None:
    """``key: value`` -> (key, value), or None if the content is not a mapping entry."""
    if content[:1] in "'\"":
        close = content.find(content[0], 1)
        if close > 0 and content[close + 1 : close + 2] == ":" and content[close + 2 : close + 3] in ("", " "):
            return content[1:close], content[close + 2 :].strip()
        return None
    if content.startswith("["):
        return None
    match = re.match(r"^([^:\s][^:]*?)\s*:(\s+|$)(.*)$", content)
    return (match.group(1), match.group(3).strip()) if match else None


def _parse_mapping(lines, i: int, indent: int, where: str) -> tuple[dict, int]:
    out: dict[str, Any] = {}
    while i < len(lines) and lines[i][1] == indent:
        number, _, content = lines[i]
        split = _split_key(content)
        if split is None:
            raise HprError(f"{where}: line {number}: expected 'key: value' (YAML subset)")
        key, rest = split
        if key in out:
            raise HprError(f"{where}: line {number}: duplicate key {key!r}")
        i += 1
        if rest:
            out[key] = _parse_scalar(rest, number, where)
        elif i < len(lines) and (lines[i][1] > indent or (lines[i][1] == indent and lines[i][2].startswith("-"))):
            out[key], i = _parse_block(lines, i, lines[i][1], where)
        else:
            out[key] = None
    return out, i


def _split_flow(body: str, number: int, where: str) -> list[str]:
    parts, depth, quote, start = [], 0, None, 0
    for k, ch in enumerate(body):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(body[start:k])
            start = k + 1
    parts.append(body[start:])
    parts = [p.strip() for p in parts]
    if parts and parts[-1] == "":
        parts.pop()  # a trailing comma
    if any(p == "" for p in parts):
        raise HprError(f"{where}: line {number}: empty item in a flow sequence")
    return parts


def _parse_scalar(text: str, number: int, where: str) -> Any:
    if text.startswith("["):
        if not text.endswith("]"):
            raise HprError(f"{where}: line {number}: text after a flow sequence")
        body = text[1:-1].strip()
        return [_parse_scalar(p, number, where) for p in _split_flow(body, number, where)] if body else []
    if text[0] in "{&*!|>%@`":
        raise HprError(f"{where}: line {number}: {text[:20]!r} uses YAML beyond the subset hpr reads")
    if text[0] == "'":
        if len(text) < 2 or not text.endswith("'"):
            raise HprError(f"{where}: line {number}: unterminated quoted string")
        return text[1:-1].replace("''", "'")
    if text[0] == '"':
        if len(text) < 2 or not text.endswith('"'):
            raise HprError(f"{where}: line {number}: unterminated quoted string")
        import json

        try:
            return json.loads(text)
        except ValueError:
            raise HprError(f"{where}: line {number}: unsupported escape in a double-quoted string") from None
    low = text.lower()
    if low in ("null", "~"):
        return None
    if low in ("true", "false"):
        return low == "true"
    if _INT.match(text):
        return int(text)
    if _FLOAT.match(text):
        return float(text)
    if low in (".nan", ".inf", "-.inf", "+.inf"):
        return float(low.replace(".", ""))
    return text


def read_yaml(path: Path, what: str) -> Any:
    """Read a YAML file of the supported subset; :class:`HprError` naming ``what`` and the file."""
    if not path.is_file():
        raise HprError(f"{what} {path} is missing")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise HprError(f"{what} {path} cannot be read ({exc})") from None
    return parse_yaml_subset(text, f"{what} {path}")
