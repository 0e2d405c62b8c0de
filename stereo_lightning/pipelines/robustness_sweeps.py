"""The robustness sweeps: the config that names each degradation's levels, and what a
sweep's RMSE says (the level at which it doubles). Part of ``make robustness``
(pipelines.robustness)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

from stereo_lightning.errors import InputError
from stereo_lightning.studio.plain_yaml import read_plain_yaml


class RobustnessError(InputError):
    """Bad input: the message is the one line printed."""


@dataclass(frozen=True)
class Sweep:
    """One degradation swept over one parameter; ``none`` places the clean level on the axis."""

    kind: str
    parameter: str
    values: tuple[float, ...]
    none: float
    unit: str = ""
    fixed: tuple[tuple[str, object], ...] = ()
    name: str = ""  # when one degradation is swept twice (exposure's gain and its gamma)

    @property
    def label(self) -> str:
        """The sweep's name in folders, plots and the report (default: its degradation)."""
        return self.name or self.kind

    def step(self, value: float) -> dict:
        return {"kind": self.kind, **dict(self.fixed), self.parameter: value}


def load_sweeps(path: Path) -> list[Sweep]:
    """The sweeps config, every level checked as the degrade command checks its config."""
    from stereo_lightning.studio.degrade import PARAMETERS, DegradeError, _check_step

    try:
        raw = read_plain_yaml(path)
    except (OSError, yaml.YAMLError) as error:
        raise RobustnessError(f"{path}: unreadable sweeps config ({error})") from None
    if not isinstance(raw, dict) or set(raw) != {"sweeps"} or not isinstance(raw["sweeps"], dict):
        raise RobustnessError(f"{path}: expected one key, 'sweeps', mapping kinds to sweeps")
    sweeps = []
    for name, entry in raw["sweeps"].items():
        where = f"sweeps.{name}"
        if not isinstance(entry, dict):
            raise RobustnessError(f"{where}: expected a mapping")
        kind = entry.get("kind", name)  # a second sweep of one degradation names its kind
        if kind not in PARAMETERS:
            raise RobustnessError(f"{where}: unknown degradation (one of {', '.join(PARAMETERS)})")
        unknown = sorted(set(entry) - {"kind", "parameter", "values", "none", "unit", "fixed"})
        if unknown:
            raise RobustnessError(f"{where}.{unknown[0]}: unknown key")
        for key in ("parameter", "values", "none"):
            if key not in entry:
                raise RobustnessError(f"{where}.{key}: required")
        values, fixed = entry["values"], entry.get("fixed") or {}
        if not isinstance(values, list) or not values:
            raise RobustnessError(f"{where}.values: give a non-empty list of levels")
        if not isinstance(fixed, dict):
            raise RobustnessError(f"{where}.fixed: expected a mapping")
        if entry["parameter"] in fixed:
            raise RobustnessError(f"{where}.fixed: holds the swept parameter")
        sweep = Sweep(
            kind, str(entry["parameter"]), tuple(values), entry["none"],
            str(entry.get("unit", "")), tuple(fixed.items()), "" if name == kind else str(name),
        )  # fmt: skip
        for index, value in enumerate(values):
            try:
                _check_step(index, sweep.step(value))
            except DegradeError as error:
                raise RobustnessError(f"{where}.values: {error}") from None
        sweeps.append(sweep)
    if not sweeps:
        raise RobustnessError(f"{path}: no sweeps")
    return sweeps


def doubling_level(sweep: Sweep, rmse: list[float]) -> float | None:
    """The swept parameter's value at which RMSE first reaches twice the clean RMSE (level 0),
    interpolated linearly between the levels around the crossing; None if it never does."""
    axis = [sweep.none, *sweep.values]
    target = 2 * rmse[0]
    for k in range(1, len(rmse)):
        if rmse[k] >= target:
            low, high = rmse[k - 1], rmse[k]
            fraction = (target - low) / (high - low) if high > low else 1.0
            return float(axis[k - 1] + fraction * (axis[k] - axis[k - 1]))
    return None
