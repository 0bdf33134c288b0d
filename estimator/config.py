"""Typed configuration: frozen dataclasses with YAML loaded over their defaults.

Unknown keys are refused with a message naming the key (dotted path). The resolved configuration is a plain
dict (:func:`to_dict`) that is saved beside every dataset and every training run.

Values are checked for type and, by what their names say, for range: every integer is a count, size or seed
(>= 0), a ``*_probability`` lies in [0, 1], and a pair of numbers is a ``[low, high]`` range (low <= high).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path

import yaml

from .core.errors import InputError


def _coerce(tp, value, where: str):
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise InputError(f"config key '{where}': expected a mapping, got {value!r}")
        return from_dict(tp, value, where)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise InputError(f"config key '{where}': expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise InputError(f"config key '{where}': expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(args[0], value, where)
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise InputError(f"config key '{where}': {value!r} is not one of {list(typing.get_args(tp))}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"config key '{where}': expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"config key '{where}': expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise InputError(f"config key '{where}': expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise InputError(f"config key '{where}': expected a string, got {value!r}")
        return value
    return value


def from_dict(cls, data: dict, where: str = ""):
    """Build dataclass ``cls`` from ``data`` over its defaults; nested dataclasses merge recursively."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            path = f"{where}.{key}" if where else key
            raise InputError(f"unknown config key '{path}' (known here: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, f in fields.items():
        if name not in data:
            continue
        path = f"{where}.{name}" if where else name
        tp = hints[name]
        if dataclasses.is_dataclass(tp):
            if data[name] is not None and not isinstance(data[name], dict):
                keys = ", ".join(f.name for f in dataclasses.fields(tp))
                raise InputError(f"config key '{path}': expected a mapping of its keys ({keys}), got {data[name]!r}")
            base = to_dict(getattr(cls(), name)) if _has_defaults(cls) else {}
            kwargs[name] = from_dict(tp, {**base, **(data[name] or {})}, path)
        else:
            kwargs[name] = _check_range(name, _coerce(tp, data[name], path), path)
    return cls(**kwargs)


def _check_range(name: str, value, where: str):
    """The ranges that the names say (see the module docstring); ``value`` is already of the field's type."""
    if isinstance(value, int) and not isinstance(value, bool) and value < 0:
        raise InputError(f"config key '{where}': must be >= 0 (a count, size or seed), got {value}")
    if name.endswith("_probability") and isinstance(value, float) and not 0.0 <= value <= 1.0:
        raise InputError(f"config key '{where}': a probability must lie in [0, 1], got {value:g}")
    if isinstance(value, tuple) and value and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                  for v in value):
        for i, v in enumerate(value):
            if isinstance(v, int) and v < 0:
                raise InputError(f"config key '{where}[{i}]': must be >= 0 (a count), got {v}")
        if len(value) == 2 and value[0] > value[1]:
            raise InputError(f"config key '{where}': the range's low {value[0]:g} is above its high {value[1]:g}")
    return value


def _has_defaults(cls) -> bool:
    try:
        cls()
        return True
    except TypeError:
        return False


def merge(base: dict, override: dict) -> dict:
    out = dict(base)
    for k, v in (override or {}).items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def to_dict(cfg) -> dict:
    """Plain nested dict (tuples become lists) of a dataclass config, suitable for YAML."""

    def conv(v):
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        return v

    return conv(cfg)


def read_yaml(path: str | Path, _seen: tuple = ()) -> dict:
    """The mapping in ``path``; a top-level ``base: other.yaml`` (relative to this file) is read first and
    this file's keys are merged over it, so a variant recipe names only what it changes."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such configuration file")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise InputError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise InputError(f"{path}: the top level must be a mapping")
    if "base" in data:
        base = data.pop("base")
        if not isinstance(base, str):
            raise InputError(f"{path}: config key 'base': expected a file name, got {base!r}")
        seen = _seen + (path.resolve(),)
        base_path = (path.parent / base).resolve()
        if base_path in seen:
            raise InputError(f"{path}: config key 'base': {base} includes itself")
        data = merge(read_yaml(base_path, seen), data)
    return data


def load(cls, path: str | Path | None = None, preset: dict | None = None):
    """Defaults of ``cls``, then ``preset``, then the YAML file at ``path``."""
    data = merge(preset or {}, read_yaml(path) if path else {})
    return from_dict(cls, data)


def dump_yaml(data: dict) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
