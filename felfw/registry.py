"""Plugin discovery through entry points (group ``felfw.plugins``).

Only the types a config names are imported: importing every installed plugin breaks real
deployments (pluggy's lesson). ``FELFW_PLUGINS_EXTRA`` is not a thing: tests register
classes directly with ``register_type``.
"""

from __future__ import annotations

from importlib.metadata import entry_points

from felfw.errors import ConfigError
from felfw.plugin import Plugin

GROUP = "felfw.plugins"
_local: dict[str, type[Plugin]] = {}
_loaded: dict[str, type[Plugin]] = {}


def register_type(name: str, cls: type[Plugin]) -> None:
    """Make a class available under a type name without an entry point (tests, notebooks)."""
    _local[name] = cls


def available_types() -> list[str]:
    return sorted({ep.name for ep in entry_points(group=GROUP)} | set(_local))


def load_type(name: str, where: str = "") -> type[Plugin]:
    """The plugin class for a type name; a clear error lists the available types."""
    if name in _local:
        return _local[name]
    if name in _loaded:
        return _loaded[name]
    matches = [ep for ep in entry_points(group=GROUP) if ep.name == name]
    prefix = f"{where}: " if where else ""
    if not matches:
        raise ConfigError(f"{prefix}unknown plugin type {name!r}; available types: {', '.join(available_types())}")
    try:
        cls = matches[0].load()
    except Exception as exc:  # a broken plugin module must not take the CLI down with a traceback
        raise ConfigError(f"{prefix}plugin type {name!r} failed to import: {type(exc).__name__}: {exc}") from None
    if not (isinstance(cls, type) and issubclass(cls, Plugin)):
        raise ConfigError(f"{prefix}plugin type {name!r} ({matches[0].value}) is not a felfw Plugin class")
    _loaded[name] = cls
    return cls
