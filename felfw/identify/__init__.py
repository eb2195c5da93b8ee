"""Closing the loop with measured data: the declared model's residual, the effect behind it, the
augmented model and the payload error before and after (felfw identify, docs/identify.md).

- :mod:`felfw.identify.declared`    the declared model (a payload model less or plus families), the runs' windows
- :mod:`felfw.identify.library`     the fixed library of candidate effects, one family each
- :mod:`felfw.identify.design`      the stacked regression, corrections by Gauss-Newton, the HAC fit
- :mod:`felfw.identify.selection`   ERR and its partial F, grouped cross-validation, F-tests, forward selection
- :mod:`felfw.identify.diagnostics` whiteness, cross-correlation and conditional means of a residual
- :mod:`felfw.identify.estimate`    a run's payload from a fitted model, with its standard deviation
- :mod:`felfw.identify.pipeline`    the whole identification of a data set and its JSON
- :mod:`felfw.identify.figures`     the report's figures (built, not written)
"""
