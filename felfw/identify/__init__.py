"""Closing the loop with measured data: the declared model's residual, the effect behind it, the
augmented model and the payload error before and after (felfw identify).

- :mod:`felfw.identify.declared`    the declared model (a payload model less or plus families) and the runs' samples
- :mod:`felfw.identify.library`     the fixed library of candidate effects, one family each
- :mod:`felfw.identify.design`      the stacked regression, corrections by Gauss-Newton, the HAC fit
"""
