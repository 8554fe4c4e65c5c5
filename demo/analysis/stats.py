"""Rates with their uncertainty: k of n with a 95 % Wilson score interval, and spreads.

At the episode counts a suite affords, a rate's point estimate says little on its own: 19 of
20 has a 95 % interval of about 76-99 %. Every rate the CLI, the JSON and the README report
carries its interval, computed here.

Wilson's score interval (Wilson 1927) for k successes in n trials, with z = 1.96 for 95 %:

    centre = (p + z^2 / 2n) / (1 + z^2 / n)
    half   = z sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n)

with p = k / n. Unlike the normal approximation it stays inside [0, 1] and is not empty at
k = 0 or k = n (0 of 50: 0-7.1 %), which are the counts a good monitor produces.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypedDict

import numpy as np

Z_95 = 1.959963984540054  # the standard normal's 97.5 % quantile


@dataclass(frozen=True)
class Rate:
    """``k`` of ``n`` with its 95 % Wilson interval [``low``, ``high``] (fractions)."""

    k: int
    n: int
    low: float
    high: float

    @property
    def value(self) -> float:
        return self.k / self.n

    def to_json(self) -> dict:
        return {"k": self.k, "n": self.n, "rate": self.value, "ci95": [self.low, self.high]}

    @classmethod
    def from_json(cls, data: dict) -> Rate:
        """The rate of a :meth:`to_json` object."""
        return cls(data["k"], data["n"], *data["ci95"])

    def text(self) -> str:
        """``12/13 92% [67-99]``: the count, the rate and its interval in percent."""
        return (
            f"{self.k}/{self.n} {100 * self.value:.0f}% "
            f"[{100 * self.low:.0f}-{100 * self.high:.0f}]"
        )


def rate_json(rate: Rate | None) -> dict | None:
    """:meth:`Rate.to_json`, or None for no rate (nothing counted)."""
    return None if rate is None else rate.to_json()


def wilson(k: int, n: int, z: float = Z_95) -> Rate | None:
    """The rate ``k / n`` with its Wilson score interval; None when there are no trials."""
    if n == 0:
        return None
    if not 0 <= k <= n:
        raise ValueError(f"wilson: k={k} must lie in 0..n={n}")
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denom
    # the exact ends: rounding must not put 0/n's bound above 0 or n/n's below 1
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return Rate(k, n, low, high)


class Spread(TypedDict):
    """A sample's size, median, quartiles and range (in the values' unit, e.g. s)."""

    n: int
    median: float
    q25: float
    q75: float
    min: float
    max: float


def spread(values: Sequence[float]) -> Spread | None:
    """Median, quartiles (linear interpolation) and range of delays (s) or other values;
    None when there are none."""
    if not values:
        return None
    median, q25, q75 = np.quantile(values, (0.5, 0.25, 0.75)).tolist()
    return Spread(
        n=len(values),
        median=median,
        q25=q25,
        q75=q75,
        min=float(min(values)),
        max=float(max(values)),
    )
