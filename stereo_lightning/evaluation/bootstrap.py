"""Intervals for the headline figures: percentile bootstrap over test samples (numpy only).

An RMSE set by a few failures moves with the test draw (SGBM + ICP's did by 1.6× between two
draws of the same rules), so a figure or a ratio between two models means little without its
spread. Each interval resamples the samples with replacement (independently for the two sides
of a ratio unless they are the same samples, then pairwise) and takes the central ``level``
of the statistic's bootstrap distribution.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

LEVEL = 0.90
DRAWS = 2000


def rmse(distances: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(distances))))


def median(distances: np.ndarray) -> float:
    return float(np.median(distances))


STATISTICS: dict[str, Callable[[np.ndarray], float]] = {"rmse": rmse, "median": median}


def _bounds(values: np.ndarray, level: float) -> tuple[float, float]:
    tail = (1 - level) / 2 * 100
    # Interpolating between two infinite draws gives nan; those bounds are infinite.
    method = "linear" if np.isfinite(values).all() else "higher"
    low, high = np.percentile(values, [tail, 100 - tail], method=method)
    return float(low), float(high)


def interval(
    distances: np.ndarray, statistic: str = "rmse", draws: int = DRAWS, seed: int = 0,
    level: float = LEVEL,
) -> tuple[float, float]:  # fmt: skip
    """The ``level`` bootstrap interval of one statistic of per-sample error distances."""
    distances = np.asarray(distances, dtype=float)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(distances), size=(draws, len(distances)))
    function = STATISTICS[statistic]
    return _bounds(np.array([function(distances[p]) for p in picks]), level)


def ratio_interval(
    numerator: np.ndarray, denominator: np.ndarray, statistic: str = "rmse",
    paired: bool = False, draws: int = DRAWS, seed: int = 0, level: float = LEVEL,
) -> tuple[float, float]:  # fmt: skip
    """The interval of statistic(numerator) / statistic(denominator). ``paired``: the two
    arrays are the same samples in the same order (two models on one test split)."""
    a, b = np.asarray(numerator, dtype=float), np.asarray(denominator, dtype=float)
    if paired and len(a) != len(b):
        raise ValueError(f"paired samples must match: {len(a)} against {len(b)}")
    rng = np.random.default_rng(seed)
    function = STATISTICS[statistic]
    ratios = np.empty(draws)
    for k in range(draws):
        pick_a = rng.integers(0, len(a), len(a))
        pick_b = pick_a if paired else rng.integers(0, len(b), len(b))
        ratios[k] = function(a[pick_a]) / function(b[pick_b])
    return _bounds(ratios, level)


def power_law(sizes, rmses) -> tuple[float, float]:
    """(exponent b, prefactor a) of the least-squares line through (log n, log RMSE)."""
    slope, intercept = np.polyfit(np.log(np.asarray(sizes, float)), np.log(rmses), 1)
    return float(slope), float(np.exp(intercept))


def reach(prefactor: float, exponent: float, target: float) -> float:
    """The n at which prefactor·n^exponent falls to ``target``; inf where it never does or
    only beyond what a float holds (a nearly flat draw of the bootstrap)."""
    if exponent >= 0:
        return np.inf
    log_n = math.log(target / prefactor) / exponent
    return math.exp(log_n) if log_n < 700 else np.inf


def curve_interval(
    sizes, distances: list[np.ndarray], target_m: float, draws: int = DRAWS, seed: int = 0,
    level: float = LEVEL,
) -> dict:  # fmt: skip
    """The ``level`` intervals of a learning curve's exponent and of the training-set size at
    which it reaches ``target_m``. ``distances``: each size's per-pair errors on the same test
    pairs in the same order, resampled together (a test draw moves every point at once)."""
    return seeded_curve_interval(sizes, [[d] for d in distances], target_m, draws, seed, level)


def seeded_curve_interval(
    sizes, distances: list[list[np.ndarray]], target_m: float, draws: int = DRAWS, seed: int = 0,
    level: float = LEVEL,
) -> dict:  # fmt: skip
    """``curve_interval`` where a size may have several fits (seeds): ``distances[i]`` holds
    one array per seed of size i, every array over the same test pairs in the same order.
    Each draw resamples the test pairs (together for every size) and, at each size, one of
    its seeds: the interval covers both the test draw and the training seed."""
    per_size = [[np.asarray(d, dtype=float) for d in seeds] for seeds in distances]
    count = len(per_size[0][0])
    if any(len(d) != count for seeds in per_size for d in seeds):
        raise ValueError("every curve point needs the same test pairs")
    rng = np.random.default_rng(seed)
    exponents, reaches = np.empty(draws), np.empty(draws)
    for k in range(draws):
        pick = rng.integers(0, count, count)
        # A size with one fit draws no seed, so a curve without seeds resamples as before.
        chosen = [seeds[rng.integers(0, len(seeds))] if len(seeds) > 1 else seeds[0]
                  for seeds in per_size]  # fmt: skip
        b, a = power_law(sizes, [rmse(d[pick]) for d in chosen])
        exponents[k] = b
        reaches[k] = reach(a, b, target_m)
    low, high = _bounds(exponents, level)
    reach_low, reach_high = _bounds(reaches, level)
    return {"exponent": (low, high), "size_at_target": (reach_low, reach_high)}
