"""Strict configuration: one frozen dataclass per component, loaded from TOML.

A field declares its unit and admissible range with :func:`param`; :class:`StrictConfig`
checks types and ranges on construction, so a config built in code is as safe as one loaded
from a file. :func:`from_table` adds what a file needs: unknown keys are errors, nested
tables become nested configs, and every message names the file and the dotted key.
No code is ever executed from a config.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from navstack.errors import ConfigError

T = TypeVar("T", bound="StrictConfig")


def param(
    default: Any,
    *,
    unit: str = "",
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    choices: tuple[str, ...] | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with unit, bounds and a one-line description."""
    meta = {"unit": unit, "ge": ge, "gt": gt, "le": le, "lt": lt, "choices": choices, "doc": doc}
    if isinstance(default, (list, dict)):
        raise TypeError("use tuples for sequence defaults")
    return dataclasses.field(default=default, metadata=meta)


def _describe(meta: Mapping[str, Any], type_name: str) -> str:
    parts = [type_name]
    if meta.get("choices"):
        parts = ["one of " + ", ".join(repr(c) for c in meta["choices"])]
    for key, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
        if meta.get(key) is not None:
            parts.append(f"{sym} {meta[key]:g}")
    if meta.get("unit"):
        parts.append(f"in {meta['unit']}")
    return " ".join(parts)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


_BOUND_TESTS = {"ge": operator.ge, "gt": operator.gt, "le": operator.le, "lt": operator.lt}


def _within_bounds(value: float, meta: Mapping[str, Any]) -> bool:
    return all(test(value, meta[key]) for key, test in _BOUND_TESTS.items()
               if meta.get(key) is not None)


def _check_value(key: str, value: Any, hint: Any, meta: Mapping[str, Any]) -> Any:
    """Check one value against its type hint and bounds; return it normalised."""
    origin = typing.get_origin(hint)
    if hint is float:
        if not _is_number(value) or not math.isfinite(value):
            raise ConfigError(f"{key}: expected a finite number ({_describe(meta, 'number')}), "
                              f"got {value!r}")
        value = float(value)
        if not _within_bounds(value, meta):
            raise ConfigError(f"{key}: expected {_describe(meta, 'a number')}, got {value:g}")
        return value
    if hint is int:
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{key}: expected an integer ({_describe(meta, 'integer')}), "
                              f"got {value!r}")
        return int(_check_value(key, float(value), float, meta))
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        if meta.get("choices") and value not in meta["choices"]:
            raise ConfigError(f"{key}: expected {_describe(meta, 'a string')}, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            inner = [args[0]] * len(value)
        else:
            inner = list(args)
            if len(inner) != len(value):
                raise ConfigError(f"{key}: expected a list of {len(inner)} values, "
                                  f"got {len(value)}")
        return tuple(_check_value(f"{key}[{i}]", v, h, meta) for i, (v, h) in
                     enumerate(zip(value, inner, strict=True)))
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None:
            return None
        return _check_value(key, value, args[0], meta)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, hint):
            raise ConfigError(f"{key}: expected a [{key}] table")
        return value
    raise TypeError(f"unsupported config field type {hint!r} for {key}")


class StrictConfig:
    """Mixin for frozen config dataclasses: validates every field on construction."""

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = _check_value(f.name, getattr(self, f.name), hints[f.name], f.metadata)
            object.__setattr__(self, f.name, value)
        self.validate()

    def validate(self) -> None:
        """Cross-field checks; override and raise ConfigError naming the keys."""

    @classmethod
    def describe(cls) -> list[tuple[str, str, str]]:
        """(key, expected, description) for every field: for --help texts and docs."""
        hints = typing.get_type_hints(cls)
        return [(f.name, _describe(f.metadata, getattr(hints[f.name], "__name__", "value")),
                 f.metadata.get("doc", "")) for f in dataclasses.fields(cls)]  # type: ignore[arg-type]


def from_table(cls: type[T], table: Mapping[str, Any], source: str = "<config>",
               prefix: str = "") -> T:
    """Build ``cls`` from a TOML table; unknown keys and bad values name source and key."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    if not isinstance(table, Mapping):
        raise ConfigError(f"{source}: [{prefix.rstrip('.') or 'root'}] expected a table")
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ConfigError(f"{source}: unknown key '{prefix}{unknown[0]}'; expected one of "
                          + ", ".join(sorted(fields)))
    kwargs: dict[str, Any] = {}
    for name, value in table.items():
        hint = hints[name]
        if dataclasses.is_dataclass(hint) and isinstance(hint, type):
            kwargs[name] = from_table(hint, value, source, f"{prefix}{name}.")
        else:
            kwargs[name] = value
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise ConfigError(f"{source}: {prefix}{err}") from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file; any reason it cannot be read is a ConfigError naming it.
    A UTF-8 byte-order mark (as some Windows editors write) is skipped."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: expected a TOML file, got a directory") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: expected UTF-8 text, byte {err.start} is not") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from None


def load_toml(cls: type[T], path: str | Path, section: str | None = None) -> T:
    """Load ``cls`` from a TOML file (optionally from one ``[section]`` of it)."""
    data = read_toml(path)
    if section is not None:
        if section not in data:
            raise ConfigError(f"{path}: missing table [{section}]")
        data = data[section]
    return from_table(cls, data, str(path), f"{section}." if section else "")


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def to_toml(config: StrictConfig, table: str = "") -> str:
    """A config as TOML, each key commented with its unit and description; loads back equal."""
    scalars, tables = [], []
    for f in dataclasses.fields(config):  # type: ignore[arg-type]
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            tables.append(to_toml(value, f"{table}.{f.name}" if table else f.name))
            continue
        note = ", ".join(p for p in (f.metadata.get("unit") and f"in {f.metadata['unit']}",
                                     f.metadata.get("doc")) if p)
        scalars.append(f"{f.name} = {_toml_value(value)}" + (f"  # {note}" if note else ""))
    head = [f"[{table}]"] if table and scalars else []
    return "\n\n".join(p for p in ["\n".join(head + scalars), *tables] if p)
