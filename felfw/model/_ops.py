"""One formula, two number types: the model's functions take Python floats (the simulator's hot
path, where `math` on floats is ~10x faster than numpy on scalars) or numpy arrays (offline tools).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

_SCALAR = SimpleNamespace(sin=math.sin, cos=math.cos, sqrt=math.sqrt, acos=math.acos, clip=lambda x, a, b: min(max(x, a), b))
_ARRAY = SimpleNamespace(sin=np.sin, cos=np.cos, sqrt=np.sqrt, acos=np.arccos, clip=np.clip)


def ops(*xs):
    """The math namespace that fits the arguments: numpy if any is an array, math for floats."""
    for x in xs:
        if isinstance(x, np.ndarray):
            return _ARRAY
    return _SCALAR
