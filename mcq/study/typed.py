"""A dataclass built from one section of the ``study`` config: every field typed and range-checked.

The study section is plain YAML composed by Hydra; this turns a mapping into a frozen
dataclass whose fields carry their own rule (:func:`rule`), so each check sits next to the
field it guards and an error names the key, the value and what is allowed in one line.
Hydra's structured configs would check the types but not the ranges, and would report in
several lines. A float never passes as NaN or infinity: a range written as ``v >= 0`` is
true for neither, but ``not v < 0`` would let NaN through, so finiteness is checked first.
"""

from __future__ import annotations

import math
import typing
from dataclasses import MISSING, field, fields
from typing import Any, Literal

from mcq.settings import ConfigError

__all__ = ["rule", "build", "typed_value"]


def rule(allowed: str, ok=None, default: Any = MISSING):
    """A field whose value must satisfy ``ok(value)``; ``allowed`` says what passes."""
    return field(default=default, metadata={"allowed": allowed, "ok": ok})


def typed_value(key: str, value: Any, hint, allowed: str | None = None) -> Any:
    """``value`` checked against the type ``hint`` (int, float, bool, str, Literal, tuple[str, ...], X | None)."""
    if hint is Any:
        return value
    args = typing.get_args(hint)
    origin = typing.get_origin(hint)
    say = allowed or _describe(hint)
    if value is None:
        if type(None) in args:
            return None
        raise ConfigError(key, value, f"allowed: {say}")
    if origin is typing.Union or type(None) in args:
        hint = next(a for a in args if a is not type(None))
        return typed_value(key, value, hint, allowed)
    if origin is Literal:
        if value not in args:
            raise ConfigError(key, value, f"allowed: {', '.join(map(str, args))}")
        return value
    if origin is tuple:
        items = [value] if isinstance(value, str) else value
        if not isinstance(items, (list, tuple)):
            raise ConfigError(key, value, f"allowed: {say}")
        return tuple(typed_value(key, v, args[0], allowed) for v in items)
    if hint is bool:
        ok = isinstance(value, bool)
    elif hint is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif hint is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        value = float(value) if ok else value
    else:
        ok = isinstance(value, hint)
    if not ok:
        raise ConfigError(key, value, f"allowed: {say}")
    return value


def _describe(hint) -> str:
    return {bool: "true, false", int: "an integer", float: "a finite number", str: "a string"}.get(hint, str(hint))


def build(cls, raw: Any, prefix: str):
    """``cls`` from the mapping ``raw`` (the section at ``prefix``); raises :class:`ConfigError`."""
    raw = {} if raw is None else raw
    names = [f.name for f in fields(cls)]
    if not isinstance(raw, dict):
        raise ConfigError(prefix, raw, f"allowed: a mapping with keys {', '.join(names)}")
    for k in raw:
        if k not in names:
            raise ConfigError(f"{prefix}.{k}", raw[k], f"unknown key; allowed keys in '{prefix}': {', '.join(names)}")
    hints = typing.get_type_hints(cls)
    values = {}
    for f in fields(cls):
        key, allowed, ok = f"{prefix}.{f.name}", f.metadata.get("allowed"), f.metadata.get("ok")
        if f.name not in raw and f.default is MISSING:
            raise ConfigError(key, "missing", f"allowed: {allowed or _describe(hints[f.name])}")
        v = typed_value(key, raw.get(f.name, f.default), hints[f.name], allowed)
        if ok is not None and v is not None and not ok(v):
            raise ConfigError(key, v, f"allowed: {allowed}")
        values[f.name] = v
    return cls(**values)
