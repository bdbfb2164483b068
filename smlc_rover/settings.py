"""Typed configuration: nested dataclasses built from TOML-like mappings and `key=value` overrides.

Every error names the dotted key at fault, so a user never sees a traceback for a
typo in a config file or on the command line. Pure: no files are read here.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")
GAIN_MAX = 1.0e6
"""The largest gain, learning rate or cap any controller accepts (a guard, not a tuning)."""


class ConfigError(ValueError):
    """A configuration value or key is invalid; the message names the dotted key."""


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """Check and convert one value to the annotated type `tp`, naming `key` on failure."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{key}: invalid value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            choices = ", ".join(repr(a) for a in args)
            raise ConfigError(f"{key}: {value!r} is not one of {choices}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}: expected a table, got {value!r}")
        return from_mapping(tp, value, key)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        if math.isnan(value):
            raise ConfigError(f"{key}: NaN is not a valid value")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"{key}: unsupported type {_type_name(tp)}")


def from_mapping(cls: type[T], data: Mapping[str, Any], prefix: str = "") -> T:
    """Build dataclass `cls` from `data`; missing keys keep their defaults, unknown keys fail.

    A key that `cls.MOVED` lists (old name -> new dotted key) fails saying where it went.
    """
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}." if prefix else ""
        moved: Mapping[str, str] = getattr(cls, "MOVED", {})
        for name in unknown:
            if name in moved:
                raise ConfigError(f"{where}{name}: moved to {moved[name]}; set it there")
        known = ", ".join(sorted(names))
        raise ConfigError(f"unknown key {where}{unknown[0]} (known here: {known})")
    defaults = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {
        name: _coerce(
            _over_default(defaults[name], value), hints[name], f"{prefix}.{name}" if prefix else name
        )
        for name, value in data.items()
    }
    allowed: frozenset[str] = getattr(cls, "INFINITE_ALLOWED", frozenset())
    for name, value in kwargs.items():
        if isinstance(value, float) and math.isinf(value) and name not in allowed:
            raise ConfigError(
                f"{prefix + '.' if prefix else ''}{name}: must be finite, got "
                f"{value} (an infinite timeout, limit or gain switches a guard off)"
            )
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{prefix}.{exc}" if prefix else str(exc)) from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{prefix or cls.__name__}: {exc}") from exc


def _over_default(field: dataclasses.Field, value: Any) -> Any:
    """A partial table laid over the field's default table, so unnamed keys keep those defaults.

    (A nested dataclass field's default may differ from its class's own defaults.)
    """
    if not isinstance(value, Mapping):
        return value
    if field.default_factory is not dataclasses.MISSING:
        default = field.default_factory()
    elif field.default is not dataclasses.MISSING:
        default = field.default
    else:
        return value
    if not dataclasses.is_dataclass(default):
        return value
    return deep_merge(to_mapping(default), value)


def deep_merge(base: dict[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    """Recursive merge of mappings: values of `top` win."""
    out = dict(base)
    for key, value in top.items():
        out[key] = (
            deep_merge(out[key], value)
            if isinstance(value, Mapping) and isinstance(out.get(key), dict)
            else value
        )
    return out


def to_mapping(obj: Any) -> Any:
    """Plain dicts, lists and scalars from a (nested) dataclass, for printing and round trips."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_mapping(v) for v in obj]
    return obj


def _flat(data: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """(dotted key, value) of every leaf of a nested mapping, in order."""
    rows: list[tuple[str, Any]] = []
    for key, value in data.items():
        if isinstance(value, Mapping):
            rows += _flat(value, f"{prefix}{key}.")
        else:
            rows.append((f"{prefix}{key}", value))
    return rows


def key_table(obj: Any) -> str:
    """Every key of a config object, dotted, with its value as TOML would write it (unset
    optional keys: "unset"), as a Markdown table: the docs' reference, kept current by a test."""
    rows = ["| key | default |", "|---|---|"]
    for key, value in _flat(to_mapping(obj)):
        shown = "unset" if value is None else f"`{json.dumps(value)}`"
        rows.append(f"| `{key}` | {shown} |")
    return "\n".join(rows) + "\n"


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split `a.b.c=value` into its key path and a TOML-typed value (bare words are strings)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"override {text!r}: expected key=value with a dotted key")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def merge_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Return a copy of nested `data` with each `key=value` override applied."""
    merged = _deep_copy(data)
    for text in overrides:
        path, value = parse_override(text)
        node = merged
        for i, part in enumerate(path[:-1]):
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(f"{'.'.join(path[: i + 1])} is a value, not a table")
            node = child
        node[path[-1]] = value
    return merged


def updated(obj: T, top: Mapping[str, Any] | None = None, overrides: Sequence[str] = ()) -> T:
    """A (nested) config dataclass with the mapping `top` merged in, then `key=value`
    overrides, built and validated anew as `from_mapping` does."""
    data = deep_merge(to_mapping(obj), top or {})
    return from_mapping(type(obj), merge_overrides(data, list(overrides)))


def _deep_copy(data: Mapping[str, Any]) -> dict[str, Any]:
    return {k: _deep_copy(v) if isinstance(v, Mapping) else v for k, v in data.items()}


def read_config_text(path: Any) -> str:
    """A config file's text; ConfigError naming the file if unreadable or not UTF-8."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"config file {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"config file {path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start})"
        ) from None


def load_toml_text(text: str, source: str) -> dict[str, Any]:
    """Parse TOML text, naming `source` in the error."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc


def require(condition: bool, key: str, message: str) -> None:
    """Raise a ConfigError naming `key` unless `condition` holds (for __post_init__ checks)."""
    if not condition:
        raise ConfigError(f"{key}: {message}")


def require_in(value: float, key: str, low: float, high: float, unit: str = "") -> None:
    """Raise a ConfigError naming `key` unless `value` is finite and within [low, high].

    The documented physical range of every timeout, limit, gain and count (docs/hardening.md).
    """
    unit = f" {unit}" if unit else ""
    require(
        math.isfinite(value) and low <= value <= high,
        key,
        f"must be finite and in {low:g}..{high:g}{unit}, got {value:g}",
    )
