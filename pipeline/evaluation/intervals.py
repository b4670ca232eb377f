"""Confidence intervals of success rates: the Wilson score interval, the one the drive metrics, its table
and the report give beside every share of loops closed.

Wilson's interval stays inside [0, 1] and keeps a width at 0 / n and n / n, where the normal
approximation collapses to a point (a camera that closes 10 of 10 loops is not certainly perfect).
"""

from __future__ import annotations

import math

Z95 = 1.96  # the standard normal quantile of a two-sided 95 % interval


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of `successes` out of `n` trials; (nan, nan) for no trials."""
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return math.nan, math.nan
    rate = successes / n
    spread = z * z / n
    centre = (rate + spread / 2) / (1 + spread)
    half = z * math.sqrt(rate * (1 - rate) / n + spread / (4 * n)) / (1 + spread)
    return max(0.0, centre - half), min(1.0, centre + half)
