"""Environment configurations: a preset with a dict (or a JSON text) of fields merged over it."""

from __future__ import annotations

import json
from typing import Any, Mapping, Union

from . import _locotouch as _native

ConfigLike = Union[None, str, Mapping[str, Any]]


def _to_json(what: str, value: ConfigLike) -> str | None:
    """A dict, a JSON text or None as the JSON text the Rust side reads."""
    if value is None:
        return None
    if isinstance(value, str):
        return value
    if isinstance(value, Mapping):
        try:
            return json.dumps(value)
        except TypeError as e:  # a value JSON cannot hold (a NumPy array, a set, ...)
            raise _native.ConfigError(f"{what}: {e}") from None
    raise TypeError(f"{what}: expected a dict or a JSON string, got {type(value).__name__}")


def presets() -> dict[str, str]:
    """The environment presets by name, with what each is."""
    return dict(_native.preset_names())


def default_config(preset: str = "teacher") -> dict[str, Any]:
    """Every field of the preset's environment configuration, with its value (units in the
    names: `_m`, `_s`, `_rad`, `_n`; see `locotouch_env::EnvConfig` on docs.rs)."""
    return json.loads(_native.preset_config_json(preset))


def resolve_config(preset: str = "teacher", config: ConfigLike = None) -> dict[str, Any]:
    """The preset's configuration with `config` (a dict of fields, nested dicts merged key by
    key, or a JSON text) over it, checked by the Rust side: an unknown field or a wrong type
    raises `ConfigError` naming its path."""
    return json.loads(_native.resolve_config_json(preset, _to_json("config", config)))
