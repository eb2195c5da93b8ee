"""Checks on the plugins section that need the plugin classes: type, params, rate, fallback."""

from __future__ import annotations

from pydantic import ValidationError

from felfw.config.loader import Provenance, blame, format_validation_error
from felfw.config.schema import MachineConfig
from felfw.errors import ConfigError
from felfw.registry import load_type


def rate_divider(base_hz: float, rate_hz: float) -> int | None:
    """base/rate if it is a whole number, else None."""
    ratio = base_hz / rate_hz
    n = round(ratio)
    return n if n >= 1 and abs(ratio - n) < 1e-9 * max(1.0, ratio) else None


def divisors(base_hz: float) -> list[str]:
    out = []
    for n in range(1, 1001):
        r = base_hz / n
        if r < 1:
            break
        if abs(r - round(r)) < 1e-9:
            out.append(f"{round(r)}")
    return out[:8]


def validate_params(cfg: MachineConfig, name: str, params: dict, prov: Provenance):
    spec = cfg.plugins[name]
    cls = load_type(spec.type, f"{blame(prov, ('plugins', name, 'type'))}: plugins.{name}.type")
    try:
        return cls.Params.model_validate(params)
    except ValidationError as exc:
        raise ConfigError(
            format_validation_error(exc, params, prov, cls.Params, prefix=("plugins", name, "params"))
        ) from None


def check_plugin_specs(cfg: MachineConfig, prov: Provenance) -> None:
    base = cfg.scheduler.rate_hz
    for name, spec in cfg.plugins.items():
        validate_params(cfg, name, spec.params, prov)
        if spec.rate_hz is not None and rate_divider(base, spec.rate_hz) is None:
            src = blame(prov, ("plugins", name, "rate_hz"))
            raise ConfigError(
                f"{src}: plugins.{name}.rate_hz = {spec.rate_hz:g}: must divide scheduler.rate_hz = {base:g} "
                f"(e.g. {', '.join(divisors(base))})"
            )
        if spec.fallback is not None:
            src = blame(prov, ("plugins", name, "fallback"))
            if spec.fallback not in cfg.plugins:
                raise ConfigError(f"{src}: plugins.{name}.fallback = {spec.fallback!r}: no plugin of that name")
            if spec.fallback == name:
                raise ConfigError(f"{src}: plugins.{name}.fallback: a plugin cannot be its own fallback")
