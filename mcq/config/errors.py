"""Hydra's and OmegaConf's config errors as one line: the key, the value and what is allowed.

Both libraries raise structured exceptions: OmegaConf's carry ``full_key`` and the
``object_type`` (a schema dataclass) of the node, Hydra wraps them in a
``ConfigCompositionException`` whose ``__cause__`` is the OmegaConf error, and a missing
group option is a ``MissingConfigException`` with its ``options``. The allowed values are read
from the schema (an Enum's members, a field's range, a dataclass's fields), never from the
English text of a message, and a misspelled key or option gets the nearest valid one.
"""

from __future__ import annotations

import difflib
from dataclasses import fields, is_dataclass
from enum import Enum
from typing import Any, get_origin, get_type_hints

from mcq.core.settings import ConfigError

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


class JobFailure(SystemExit):
    """A job's bad input or store fault: the command's exit code and its one line, said once.

    Raised out of the job instead of printed there: a sweep's workers meet the same fault at
    once (a store that fails), and the launcher hands the first to the command, which says it.
    """

    def __init__(self, code: int, line: str = ""):
        super().__init__(code)
        self.line = line


__all__ = ["from_omegaconf", "from_hydra", "nearest", "unknown_key"]


def nearest(word: str, options) -> str:
    """``; did you mean 'alpha'?`` for the closest option, or nothing."""
    match = difflib.get_close_matches(str(word), [str(o) for o in options], n=1, cutoff=0.6)
    return f"; did you mean {match[0]}?" if match else ""


def _schema_keys(cls) -> list[str]:
    return [f.name for f in fields(cls)] if is_dataclass(cls) else []


def _lookup(plain: dict, full_key: str, default: Any = "?") -> Any:
    node: Any = plain
    for part in str(full_key).split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


def _field_rule(cls, name: str) -> str:
    """What a schema field allows, from its type and its range rule."""
    if not is_dataclass(cls):
        return "a value of the right type"
    hint = get_type_hints(cls).get(name)
    args = [a for a in getattr(hint, "__args__", ()) if a is not type(None)]
    if len(args) == 1 and type(None) in getattr(hint, "__args__", ()):
        hint = args[0]  # Optional[X]: null is allowed too, and says nothing about X
    if isinstance(hint, type) and issubclass(hint, Enum):
        return ", ".join(m.value for m in hint)
    rule = next((f.metadata.get("range") for f in fields(cls) if f.name == name), None)
    if hint is bool:
        return "true, false"
    kinds = {int: "an integer", float: "a number", str: "a string", dict: "a mapping", list: "a list"}
    what = kinds.get(get_origin(hint) or hint, f"a value of type {hint}")
    if rule is None:
        return what
    described = rule.describe(name, hint is int)
    return described if described.startswith(what) else f"{what}, {described}"


def from_omegaconf(exc, plain: dict | None = None, value: Any = None, prefix: str = "") -> ConfigError:
    """An OmegaConf error raised on the schema as :class:`ConfigError` (keys of a section checked on
    its own, :func:`mcq.config.schema.section_from`, get the section's ``prefix``)."""
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, MissingMandatoryValue

    key = str(getattr(exc, "full_key", None) or getattr(exc, "key", None) or "config")
    full_key, cls = prefix + key, getattr(exc, "object_type", None)
    leaf = full_key.rpartition(".")[2]
    if value is None:
        value = _lookup(plain or {}, key, getattr(exc, "value", None))
    if isinstance(exc, (ConfigKeyError, ConfigAttributeError)):
        parent = getattr(exc, "parent_node", None)  # a plain mapping (no schema) has only its own keys
        return unknown_key(cls, full_key, value, present=list(parent.keys()) if hasattr(parent, "keys") else [])
    if isinstance(exc, MissingMandatoryValue):
        return ConfigError(full_key, "missing", "a required key without a default; give it")
    allowed = _field_rule(cls, leaf)
    return ConfigError(full_key, value, f"allowed: {allowed}{nearest(value, allowed.split(', ')) if cls else ''}")


def _dotted(cls, prefix: str = "") -> list[str]:
    out = []
    for f in fields(cls):
        sub = f.default_factory if callable(f.default_factory) and is_dataclass(f.default_factory) else None
        out += _dotted(sub, f"{prefix}{f.name}.") if sub else [f"{prefix}{f.name}"]
    return out


def unknown_key(cls, full_key: str, value: Any, present: list[str] | None = None) -> ConfigError:
    """An unknown key, answered with the keys of its section (or every dotted key of a small config);
    ``present``: the keys a section without a schema holds, said instead."""
    leaf = full_key.rpartition(".")[2]
    if getattr(cls, "_flat_keys", False):
        keys = _dotted(cls)
        return ConfigError(full_key, value, f"unknown key; allowed: {', '.join(keys)}{nearest(full_key, keys)}")
    allowed = _schema_keys(cls) or [str(k) for k in present or []]
    parent = full_key.rpartition(".")[0]
    where = f"'{parent}'" if parent else "the top level"
    return ConfigError(
        full_key, value, f"unknown config key; allowed keys in {where}: {', '.join(allowed)}{nearest(leaf, allowed)}"
    )


def _given(overrides: list[str]) -> dict[str, Any]:
    """Each override's key and value as Hydra parses it (``"10"`` stays a string)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    out: dict[str, Any] = {}
    for text in overrides:
        try:
            (o,) = OverridesParser.create().parse_overrides([text])
            value = text.split("=", 1)[-1] if o.is_sweep_override() else o.value()
        except Exception:  # noqa: BLE001 -- a hint only; the parser reports syntax itself
            value = text.split("=", 1)[-1]
        out[text.split("=", 1)[0].lstrip("+~")] = value
    return out


def from_hydra(exc: BaseException, overrides: list[str], groups: dict[str, list[str]]) -> ConfigError:
    """A Hydra compose error for ``overrides`` as :class:`ConfigError`.

    ``groups`` maps each top-level config group to its options, for the hints.
    """
    from hydra.errors import ConfigCompositionException, MissingConfigException
    from omegaconf.errors import OmegaConfBaseException

    given = _given(overrides)
    if isinstance(exc, MissingConfigException):
        group, _, option = str(getattr(exc, "missing_cfg_file", "") or "").rpartition("/")
        options = list(getattr(exc, "options", None) or groups.get(group, []))
        if group:
            return ConfigError(
                group, option, f"unknown {group}; allowed: {', '.join(options)}{nearest(option, options)}"
            )
    cause = exc.__cause__ if isinstance(exc, ConfigCompositionException) else exc
    if isinstance(cause, OmegaConfBaseException):
        full_key = str(getattr(cause, "full_key", "") or "")
        # The override that reached the bad node: agnet.alpha=0.2 fails at 'agnet'.
        key = next((k for k in given if k == full_key or k.startswith(full_key + ".")), full_key)
        err = from_omegaconf(cause, value=given.get(key))
        return ConfigError(key, given.get(key, err.value), err.allowed)
    text = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    return ConfigError("overrides", " ".join(overrides), text)
