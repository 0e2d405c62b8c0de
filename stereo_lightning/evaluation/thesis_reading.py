"""Which error the thesis's "RMSE" is: the readings its own figures allow (docs/thesis.md §6).

A figure called RMSE on a three-column target can be the Euclidean RMSE (the root of the mean
squared distance), the pooled RMSE (the root of the mean over samples *and* axes: Keras's
RootMeanSquaredError, numpy or scikit-learn's mean_squared_error under a square root) or the
mean of the three per-axis RMSEs (scikit-learn's RMSE scorer). Each ties the RMSE r to the
summed per-axis mean squared error S = MSE_x + MSE_y + MSE_z:

- Euclidean: S = r²;
- pooled: S = 3r²;
- axis mean: 3r² ≤ S ≤ 9r² (equal axes at the low end, all error on one axis at the high).

An R² that is scikit-learn's uniform average, mean over axes of 1 − MSE_a / Var_a, bounds S
from the other side: Σ MSE_a / Var_a = 3(1 − R²) allows S from 3(1 − R²)·min Var to
3(1 − R²)·max Var, narrower where the text says which axis erred most. A reading whose S
lies outside that range cannot have produced both of the thesis's figures.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

AXES = ("x", "y", "z")
READINGS = ("euclidean", "pooled", "axis_mean")


def reading_range_m2(rmse_m: float, reading: str) -> tuple[float, float]:
    """The summed per-axis MSE (m²) an RMSE of ``rmse_m`` means under ``reading``."""
    square = rmse_m**2
    ranges = {"euclidean": (square, square), "pooled": (3 * square, 3 * square),
              "axis_mean": (3 * square, 9 * square)}  # fmt: skip
    if reading not in ranges:
        raise ValueError(f"unknown reading {reading!r}; one of {READINGS}")
    return ranges[reading]


def r2_range_m2(
    r2: float, variances_m2: Sequence[float], largest_axis: str | None = None
) -> tuple[float, float]:
    """The summed per-axis MSE (m²) a uniform-average R² of ``r2`` allows on targets of these
    per-axis variances; ``largest_axis``: the axis whose MSE is the largest of the three (a
    linear programme over the three MSEs)."""
    from scipy.optimize import linprog

    variances = np.asarray(variances_m2, dtype=float)
    budget = 3.0 * (1.0 - r2)  # Σ MSE_a / Var_a
    bounds_ub = None
    if largest_axis is not None:
        k = AXES.index(largest_axis)
        rows = []
        for other in range(3):
            if other != k:
                row = np.zeros(3)
                row[other], row[k] = 1.0, -1.0  # MSE_other − MSE_k ≤ 0
                rows.append(row)
        bounds_ub = (np.array(rows), np.zeros(len(rows)))
    found = []
    for sign in (1.0, -1.0):  # minimise S, then maximise it
        result = linprog(
            sign * np.ones(3), A_ub=None if bounds_ub is None else bounds_ub[0],
            b_ub=None if bounds_ub is None else bounds_ub[1], A_eq=(1.0 / variances)[None],
            b_eq=[budget], bounds=[(0, None)] * 3, method="highs",
        )  # fmt: skip
        if not result.success:
            raise ValueError(f"no per-axis errors give R² {r2} on variances {variances}")
        found.append(float(np.sum(result.x)))
    return found[0], found[1]


def consistent(rmse_m: float, reading: str, allowed_m2: tuple[float, float]) -> bool:
    """Whether ``reading`` of the RMSE leaves a summed MSE inside what the R² allows."""
    low, high = reading_range_m2(rmse_m, reading)
    return low <= allowed_m2[1] and high >= allowed_m2[0]
