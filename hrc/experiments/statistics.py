"""Descriptive statistics of experiment results.

Mean and sample standard deviation (``ddof = 1``, 0 for a single value) of a list of values,
as every experiment reports them beside the paper's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def mean_sd(values: Sequence[float]) -> dict[str, float | None]:
    """``{"mean", "sd"}`` of the values; both None when there are none."""
    if not len(values):
        return {"mean": None, "sd": None}
    sd = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
    return {"mean": float(np.mean(values)), "sd": sd}
