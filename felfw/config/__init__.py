"""Layered, validated machine configuration."""

from felfw.config.loader import deploy_dir, load_config, load_layers, provenance
from felfw.config.schema import MachineConfig, PluginSpec

__all__ = ["MachineConfig", "PluginSpec", "deploy_dir", "load_config", "load_layers", "provenance"]
