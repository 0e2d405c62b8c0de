"""Is a predicted σ to be trusted? Calibration of per-axis Gaussian uncertainties (numpy only).

For residuals r = predicted − true and predicted standard deviations σ (both (N, 3), metres):

- **coverage** at k σ: the share of per-axis errors with |r| ≤ k·σ; a calibrated Gaussian
  gives 0.683 at 1σ and 0.954 at 2σ.
- **NLL**: mean per-axis Gaussian negative log-likelihood (nats; lower is better).
- **reliability**: for nominal central intervals p = 0.1 … 0.9, the observed share inside
  ±z_p·σ (z_p the normal quantile); a calibrated model lies on the diagonal.
- **temperature**: one factor T on every σ fitted on a validation split; the NLL of T·σ is
  least at T² = mean((r/σ)²), in closed form (``nll``). A few gross errors set that mean, so
  for heavy-tailed errors ``coverage`` fits T to put 68.3 % of the per-axis errors inside
  1σ instead (the 68.3 % quantile of |r/σ|), and ``coverage-per-axis`` fits one such T per
  axis: a stereo estimate's depth σ and its lateral σ can be wrong by different factors (on
  the 12–50 m tracked hybrid, 0.60 against 0.13 and 0.17), and one T for all three then
  leaves the tails of the worst-scaled axis outside 2σ.
- **risk–coverage**: samples ordered by their predicted uncertainty (the norm of σ), the RMSE
  of the most confident fraction kept; ``flag`` says which samples exceed a threshold.
"""

from __future__ import annotations

import math

import numpy as np

NOMINAL = np.round(np.arange(0.1, 0.91, 0.1), 2)


def _normal_quantile(p: np.ndarray) -> np.ndarray:
    """z with P(|Z| ≤ z) = p for a standard normal Z (by bisection on erf: no scipy)."""
    low, high = np.zeros_like(p, dtype=float), np.full_like(p, 10.0, dtype=float)
    for _ in range(80):
        middle = (low + high) / 2
        inside = np.array([math.erf(m / math.sqrt(2)) for m in np.ravel(middle)]).reshape(
            middle.shape
        )
        low, high = np.where(inside < p, middle, low), np.where(inside < p, high, middle)
    return (low + high) / 2


def coverage(residual, sigma, k: float) -> float:
    return float(np.mean(np.abs(residual) <= k * sigma))


def nll(residual, sigma) -> float:
    sigma = np.asarray(sigma, dtype=float)
    standardised = np.asarray(residual) / sigma
    return float(np.mean(np.log(sigma) + 0.5 * standardised**2) + 0.5 * math.log(2 * math.pi))


TEMPERATURE_METHODS = ("nll", "coverage", "coverage-per-axis")
ONE_SIGMA = 0.6827  # P(|Z| ≤ 1) for a standard normal Z


def fit_temperature(residual, sigma, method: str = "nll") -> float | np.ndarray:
    """The factor T on σ: ``nll`` minimises the NLL of T·σ, sqrt(mean((r/σ)²)); ``coverage``
    puts 68.3 % of the per-axis errors inside T·σ; ``coverage-per-axis`` does so on each
    axis apart, a (3,) T."""
    standardised = np.abs(np.asarray(residual) / np.asarray(sigma))
    if method == "coverage":
        return float(np.quantile(standardised, ONE_SIGMA))
    if method == "coverage-per-axis":
        return np.quantile(standardised, ONE_SIGMA, axis=0)
    if method != "nll":
        raise ValueError(f"unknown temperature method {method!r}; one of {TEMPERATURE_METHODS}")
    return float(np.sqrt(np.mean(standardised**2)))


def reliability(residual, sigma) -> dict[str, list[float]]:
    z = _normal_quantile(NOMINAL)
    observed = [coverage(residual, sigma, float(k)) for k in z]
    return {"nominal": NOMINAL.tolist(), "observed": observed}


def risk_coverage(residual, sigma, fractions=None) -> dict[str, list[float]]:
    """RMSE (Euclidean, metres) of the samples kept when only the most confident fraction
    (smallest ‖σ‖) is kept, per fraction."""
    residual, sigma = np.asarray(residual, dtype=float), np.asarray(sigma, dtype=float)
    fractions = np.asarray(fractions if fractions is not None else np.linspace(0.1, 1.0, 10))
    order = np.argsort(np.linalg.norm(sigma, axis=1), kind="stable")
    squared = np.sum(residual[order] ** 2, axis=1)
    rmse = []
    for fraction in fractions:
        kept = max(1, round(float(fraction) * len(order)))
        rmse.append(float(np.sqrt(np.mean(squared[:kept]))))
    return {"fraction": [float(f) for f in fractions], "rmse_m": rmse}


def flag(sigma, threshold_m: float) -> np.ndarray:
    """Samples whose predicted uncertainty (‖σ‖, metres) exceeds the threshold."""
    return np.linalg.norm(np.asarray(sigma, dtype=float), axis=1) > threshold_m


def flagged_summary(residual, sigma, threshold_m: float) -> dict:
    """How many predictions ``flag`` marks at ``threshold_m`` and the RMSE of the kept ones."""
    flagged = flag(sigma, threshold_m)
    kept = np.asarray(residual, dtype=float)[~flagged]
    return {
        "threshold_m": float(threshold_m),
        "flagged_fraction": float(flagged.mean()),
        "kept_rmse_m": float(np.sqrt(np.mean(np.sum(kept**2, axis=1)))) if len(kept) else None,
    }


def temperature_value(temperature) -> float | list[float]:
    """A temperature as a report keeps it: one number, or one per axis."""
    found = np.asarray(temperature, dtype=float)
    return float(found) if found.ndim == 0 else [float(t) for t in found]


def temperature_text(temperature) -> str:
    """``0.41``, or ``0.60 / 0.13 / 0.17`` for x / y / z."""
    found = np.atleast_1d(np.asarray(temperature, dtype=float))
    return " / ".join(f"{t:.2f}" for t in found)


def calibration_metrics(
    residual, sigma, temperature: float | np.ndarray = 1.0, threshold_m: float | None = None
) -> dict:
    """Everything above for σ scaled by ``temperature`` (one factor, or one per axis) and the
    flags at ``threshold_m``."""
    scaled = np.asarray(sigma, dtype=float) * np.asarray(temperature, dtype=float)
    flags = {} if threshold_m is None else {"flags": flagged_summary(residual, scaled, threshold_m)}
    return {
        **flags,
        "temperature": temperature_value(temperature),
        "coverage_1sigma": coverage(residual, scaled, 1.0),
        "coverage_2sigma": coverage(residual, scaled, 2.0),
        "nll": nll(residual, scaled),
        "sigma_median_m": float(np.median(scaled)),
        "reliability": reliability(residual, scaled),
        "risk_coverage": risk_coverage(residual, scaled),
    }
