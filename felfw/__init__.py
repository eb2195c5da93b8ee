"""felfw: plugin-based firmware framework for tractor front-end loaders, on Zenoh."""

__version__ = "0.1.0"
