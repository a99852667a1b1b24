"""Checks a command line's Hydra overrides before Hydra runs anything.

Hydra reports a bad override (an unknown key, a missing group option) with several lines
and exit code 1, and in a multirun it only notices a bad value when that job starts, after
earlier jobs were logged. mcq instead composes the config for every value of every sweep up
front and turns any problem into one line naming the key, the value and what is allowed,
which the entry point prints with exit code 2.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from omegaconf import OmegaConf

from mcq.settings import ConfigError

__all__ = ["check_overrides", "compose_config"]


def compose_config(conf_dir: Path, config_name: str, overrides: list[str]) -> dict:
    """The resolved config dict for ``overrides`` (no sweeps), via Hydra's compose API."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3"):
        cfg = compose(config_name=config_name, overrides=overrides)
    return OmegaConf.to_container(cfg, resolve=True)


def _expand(overrides: list[str]) -> list[list[str]]:
    """One override list per value of each sweep, the other sweeps at their first value."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(overrides)
    plain: list[str] = []
    sweeps: list[tuple[int, list[str]]] = []
    for i, o in enumerate(parsed):
        if o.is_sweep_override():
            key = o.get_key_element()
            values = [f"{key}={v}" for v in o.sweep_string_iterator()]
            sweeps.append((i, values))
            plain.append(values[0])
        else:
            plain.append(overrides[i])
    combos = [plain]
    for i, values in sweeps:
        for v in values[1:]:
            c = list(plain)
            c[i] = v
            combos.append(c)
    return combos


def _one_line(exc: BaseException, override_list: list[str], defaults: dict) -> ConfigError:
    text = str(exc)
    m = re.search(r"Could not override '([^']+)'", text) or re.search(
        r"Could not append to config\. An item is already at '([^']+)'", text
    )
    if m:
        key = m.group(1)
        value = next((o.split("=", 1)[1] for o in override_list if o.lstrip("+~").split("=", 1)[0] == key), "?")
        parent, _, _ = key.rpartition(".")
        node = defaults
        for part in parent.split(".") if parent else []:
            node = node.get(part, {}) if isinstance(node, dict) else {}
        allowed = ", ".join(node) if isinstance(node, dict) else "none"
        where = f"'{parent}'" if parent else "the top level"
        return ConfigError(key, value, f"unknown config key; allowed keys in {where}: {allowed}")
    m = re.search(r"Could not find '([^/']+)/([^']+)'", text)
    if m:
        group, value = m.group(1), m.group(2)
        options = getattr(exc, "options", None) or re.findall(r"^\t(\S+)$", text, flags=re.M)
        return ConfigError(group, value, f"unknown {group}; allowed: {', '.join(options)}")
    first = " ".join(line.strip() for line in text.splitlines() if line.strip())
    return ConfigError("overrides", " ".join(override_list), first)


def check_overrides(conf_dir: Path, config_name: str, overrides: list[str], validate: Callable[[dict], object]) -> None:
    """Compose and validate every value a command line asks for; raise :class:`ConfigError`."""
    overrides = [o for o in overrides if not o.lstrip("+~").startswith("hydra.")]
    try:
        combos = _expand(overrides)
    except Exception as exc:  # the parser's own syntax errors
        raise _one_line(exc, overrides, {}) from None
    defaults = None
    for combo in combos:
        try:
            cfg = compose_config(conf_dir, config_name, combo)
        except Exception as exc:
            if defaults is None:
                defaults = compose_config(conf_dir, config_name, [])
            raise _one_line(exc, combo, defaults) from None
        validate(cfg)
