"""Confidence intervals of findings over seeds (the figures of every study's record).

A finding is the mean over seeds with its 95 % percentile-bootstrap confidence interval
(rliable's `get_interval_estimates`); two rows are told apart only where their intervals do
not overlap.
"""

from __future__ import annotations

import math

import numpy as np

REPS = 2000
"""Bootstrap resamples per interval."""


def interval(values, reps: int = REPS, seed: int = 0) -> dict:
    """Mean over seeds of `values` (one number per seed; NaN dropped) with its 95 % bootstrap
    CI: `{"mean", "low", "high", "n", "method"}`. Uses rliable's `get_interval_estimates`
    (aggregate: mean, one task); where rliable cannot be imported (its `arch` dependency fails
    to import under pandas 3) the same percentile bootstrap over seeds in NumPy, and `method`
    says which."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    if x.size == 0:
        return {"mean": math.nan, "low": math.nan, "high": math.nan, "n": 0, "method": "none"}
    try:
        from rliable import library as rly

        scores, cis = rly.get_interval_estimates({"x": x[:, None]}, lambda s: np.array([np.mean(s)]), reps=reps)
        low, high, method = float(cis["x"][0, 0]), float(cis["x"][1, 0]), "rliable percentile bootstrap"
    except Exception:  # noqa: BLE001  (ImportError, or arch's TypeError at import under pandas 3)
        rng = np.random.default_rng(seed)
        means = x[rng.integers(0, x.size, (reps, x.size))].mean(1)
        low, high, method = float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5)), "numpy percentile bootstrap"
    return {"mean": float(x.mean()), "low": low, "high": high, "n": int(x.size), "method": method}
