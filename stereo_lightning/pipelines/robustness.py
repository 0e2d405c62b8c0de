"""`make robustness`: how each model's error grows as the images degrade.

    python -m stereo_lightning.pipelines.robustness --data datasets/CLEAN [--ckpts A.ckpt B.ckpt]
        [--labels a b] [--split test] [--limit N] [--sweeps configs/robustness/sweeps.yaml]
        [--out reports/robustness/CLEAN] [--work datasets/robustness/CLEAN] [--workers 2]

For every degradation of the sweeps config and every level of it, the split is degraded from
the clean renders (``stereo_lightning.studio.degrade --split``), every checkpoint predicts it
(the training CLI's ``predict`` with the run's own config) and SGBM + ICP runs on it; the clean
split is level 0. The report (``report.md``, ``report.json`` and one PNG per degradation: RMSE
against level, one line per model) gives each model's RMSE, median and p95 at every level and
the level at which its RMSE first reaches twice its clean value (interpolated linearly between
the two levels around the crossing).

Every step is a public command run as a child process (``stereo_lightning.pipelines.steps``),
and a step whose output exists is skipped: a degraded level is complete when its card exists
(the degrade command writes it last), a prediction when its file exists. Rerunning after a
kill continues.
A level's folder is named by a hash of what it depends on (the clean set, split, limit, step
and the degradation code) and a prediction's by its checkpoint's path, size and time, so a
changed sweep, a fixed degradation or a retrained checkpoint is never served from a stale copy.
A degradation the clean set cannot take (haze without the depth pass) is listed as skipped.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import yaml

from stereo_lightning.classical import LABEL as CLASSICAL_LABEL
from stereo_lightning.classical.bias import AxisBias, corrected_table, fit_bias_from
from stereo_lightning.console import program
from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.atomic import write_table
from stereo_lightning.dataset.manifest import OPTIONAL_DEFAULTS
from stereo_lightning.errors import InputError, exit_on_input_error
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.formatting import cm
from stereo_lightning.pipelines.scoring import samples_by_family, scores
from stereo_lightning.pipelines.steps import (
    PY,
    REPO,
    check_run_checkpoints,
    classical_command,
    predict_command,
    predictions_current,
    reported,
    run_class_path,
    run_step,
)
from stereo_lightning.studio.plain_yaml import read_plain_yaml
from stereo_lightning.studio.rig_error import MANIFEST_COLUMNS as RIG_ERROR_COLUMNS

PROGRAM = "robustness"
DEFAULT_SWEEPS = REPO / "configs" / "robustness" / "sweeps.yaml"
SGBM_LABEL = CLASSICAL_LABEL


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


@dataclass
class Settings:
    data: Path
    split: str
    limit: int | None
    models: dict[str, Path]  # label → checkpoint
    out: Path
    work: Path
    workers: int
    rendered: tuple[Path, ...] = ()  # the same poses rendered again under other conditions
    hybrid_from: tuple[str, ...] = ()  # labels whose estimates start SGBM + ICP (the hybrid)
    hybrid_trust_sigma_m: float | None = None  # classical --trust-sigma-m for the hybrids
    # ICP's bias fitted on a clean validation split (classical.bias): each hybrid gets a row
    # with it taken off, to see whether a clean fit holds under each shift.
    hybrid_bias: AxisBias | None = None

    def log(self, name: str) -> Path:
        return self.out / "logs" / f"{name}.log"


def check_inputs(s: Settings) -> dict:
    """The clean set's card and whether it has a depth pass; one line for anything wrong."""
    card = Dataset(s.data).card_or_raise(
        RobustnessError, f"--data {s.data}: no dataset card (dataset.json)"
    )
    table = Dataset(s.data).manifest(["sample_id", "split", "left_depth_path"])
    if s.split not in set(table["split"].to_pylist()):
        raise RobustnessError(f"--split {s.split}: not in {s.data}")
    check_run_checkpoints(list(s.models.values()))
    if s.workers < 1:
        raise RobustnessError(f"--workers: must be >= 1, got {s.workers}")
    return {"card": card, "has_depth": table["left_depth_path"].null_count == 0}


def checkpoint_label(checkpoint: Path) -> str:
    return checkpoint.parent.parent.parent.name  # the run's name: runs/<name>/<version>/…


# -- steps ---------------------------------------------------------------------------------------
def level_key(s: Settings, card: dict, step: dict) -> str:
    """What a degraded copy depends on — the clean set, the split and limit, the step and the
    degradation code — hashed, so that a changed sweep or a fixed degradation makes a new copy
    instead of reusing a stale one."""
    from stereo_lightning.studio.degrade import code_version

    identity = {"clean": [card["name"], card["seed"]], "split": s.split, "limit": s.limit,
                "step": step, "code": code_version()}  # fmt: skip
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:8]


def checkpoint_key(checkpoint: Path) -> str:
    """A checkpoint's path, size and time: another file under the same label predicts anew."""
    stat = checkpoint.stat()
    identity = f"{checkpoint.resolve()}|{stat.st_size}|{stat.st_mtime_ns}"
    return hashlib.sha256(identity.encode()).hexdigest()[:8]


def degraded_level(s: Settings, card: dict, sweep: Sweep, index: int) -> Path:
    """The split degraded at one level of one sweep (index 1…); made once."""
    step = sweep.step(sweep.values[index - 1])
    out = s.work / f"{sweep.label}-{index}-{level_key(s, card, step)}"
    if (out / "dataset.json").exists():
        return out
    if out.exists():  # a killed degrade: its partial copy is ours to redo
        shutil.rmtree(out)
    config = s.out / "configs" / f"{sweep.label}-{index}.yaml"
    config.parent.mkdir(parents=True, exist_ok=True)
    name = f"{card['name']}-{sweep.label}-{index}"
    config.write_text(yaml.safe_dump({"name": name, "degradations": [step]}))
    args = [PY, "-m", "stereo_lightning.studio.degrade", "--data", str(s.data)]
    args += ["--config", str(config), "--out", str(out), "--split", s.split]
    args += ["--workers", str(s.workers)]
    args += [] if s.limit is None else ["--limit", str(s.limit)]
    run_step(f"degrade {sweep.label} level {index}", args, s.log(f"degrade-{out.name}"), PROGRAM)
    return out


def model_predictions(
    s: Settings, label: str, checkpoint: Path, data: Path, told_true_rig: bool = False
) -> Path:
    """One checkpoint's predictions on one set; ``told_true_rig``: triangulated through each
    pair's true rig (the key-point model's ``rig: true``)."""
    suffix = "-true-rig" if told_true_rig else ""
    name = f"{safe(label)}-{checkpoint_key(checkpoint)}{suffix}"
    predictions = s.out / "predictions" / data.name / f"{name}.parquet"
    if predictions_current(predictions, checkpoint):
        return predictions
    root_dir = s.out / "predict" / data.name / f"{safe(label)}{suffix}"
    # Overwrite: a file that is here is of an older key-point geometry.
    args = predict_command(checkpoint, data, s.split, predictions, root_dir, overwrite=True)
    args += ["--data.init_args.rig", "true"] if told_true_rig else []
    told = " (true rig)" if told_true_rig else ""
    run_step(f"predict {label}{told} on {data.name}", args,
             s.log(f"predict-{data.name}{suffix}"), PROGRAM)  # fmt: skip
    return predictions


def can_be_told_the_rig(checkpoint: Path) -> bool:
    """Whether the checkpoint's DataModule takes each pair's true rig (the key-point one):
    the thesis's CNNs see |L − R| and have no rig to be told."""
    return run_class_path(checkpoint, "data").endswith("KeypointPairDataModule")


def classical_predictions(
    s: Settings, data: Path, sequences: bool, rig="nominal", start: tuple[str, Path] | None = None
) -> Path:
    """SGBM + ICP on one set; with ``start`` (a label and its prediction file on the same
    set), the hybrid started from that model's estimates (``classical --start-from``)."""
    told = rig != "nominal"
    suffix = "-true-rig" if told else ""
    stem = "sgbm-icp" if start is None else f"hybrid-{safe(start[0])}-{file_key(start[1])}"
    trust = None if start is None else s.hybrid_trust_sigma_m
    stem += "" if trust is None else f"-trust{trust:g}"
    predictions = s.out / "predictions" / data.name / f"{stem}{suffix}.parquet"
    if predictions.exists():
        return predictions
    # The degraded copies hold the limited split already.
    limit = s.limit if data == s.data or data in s.rendered else None
    start_from = None if start is None else start[1]
    args = classical_command(data, predictions, split=s.split, last_frames=sequences, rig=rig,
                             limit=limit, start_from=start_from, trust_sigma_m=trust)  # fmt: skip
    name = SGBM_LABEL if start is None else hybrid_label(start[0])
    label = f"{name}{' (true rig)' if told else ''} on {data.name}"
    run_step(label, args, s.log(f"classical-{data.name}-{stem}{suffix}"), PROGRAM)
    return predictions


def hybrid_label(learned: str) -> str:
    return f"{SGBM_LABEL} from {learned}"


def debiased_label(learned: str) -> str:
    return f"{hybrid_label(learned)}, bias off"


def hybrid_labels(s: Settings, learned: str) -> list[str]:
    """The rows one learned model's hybrid gives: itself, and with ICP's bias off."""
    return [hybrid_label(learned), *([debiased_label(learned)] if s.hybrid_bias else [])]


def debiased_predictions(s: Settings, predictions: Path) -> Path:
    """A hybrid's file with the clean validation fit of ICP's bias taken off its ICP rows; its
    name keys both the fit and the hybrid's file, so a new one of either is corrected anew."""
    identity = s.hybrid_bias.to_json() + file_key(predictions)
    key = hashlib.sha256(identity.encode()).hexdigest()[:8]
    out = predictions.with_name(f"{predictions.stem}-bias-{key}.parquet")
    if not out.exists():
        import pyarrow.parquet as pq

        write_table(corrected_table(pq.read_table(predictions), s.hybrid_bias), out)
    return out


def hybrid_predictions(s: Settings, data: Path, sequences: bool, learned: str, start: Path,
                       rig="nominal") -> dict[str, Path]:  # fmt: skip
    """The hybrid from one learned model's file on one set, and its bias-off twin."""
    found = classical_predictions(s, data, sequences, rig=rig, start=(learned, start))
    rows = {hybrid_label(learned): found}
    if s.hybrid_bias is not None:
        rows[debiased_label(learned)] = debiased_predictions(s, found)
    return rows


def file_key(path: Path) -> str:
    """A prediction file's name, size and time: a new start file runs the hybrid anew."""
    stat = path.stat()
    identity = f"{path.name}|{stat.st_size}|{stat.st_mtime_ns}"
    return hashlib.sha256(identity.encode()).hexdigest()[:8]


def safe(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in label)


def level_samples(data: Path) -> set[int]:
    return set(Dataset(data).manifest(["sample_id"])["sample_id"].to_pylist())


def check_rendered_set(s: Settings, card: dict, data: Path) -> dict:
    """A re-render must be of the same poses (the clean set's seed) and hold the split."""
    found = Dataset(data).card_or_raise(RobustnessError, f"--rendered-data {data}: no dataset card")
    if found.get("seed") != card.get("seed"):
        raise RobustnessError(
            f"--rendered-data {data}: seed {found.get('seed')} is not the clean set's "
            f"{card.get('seed')}, so its poses are others"
        )
    if found.get("name") == card.get("name"):
        raise RobustnessError(f"--rendered-data {data}: that is the clean set itself")
    table = Dataset(data).manifest(["split"])
    if s.split not in set(table["split"].to_pylist()):
        raise RobustnessError(f"--rendered-data {data}: no {s.split} split")
    return found


def rendered_section(s: Settings, data: Path, clean: dict[str, Path]) -> dict:
    """Every model and SGBM + ICP on a re-render of the same poses (another engine, a drifted
    rig, varied ground or light), against the same samples of the clean split; on a drifted
    rig SGBM + ICP is also told each pair's true rig."""
    import numpy as np
    import pyarrow.parquet as pq

    dataset = Dataset(data)
    card = dataset.card()
    drifted = bool(card.get("calibration_error", {}).get("enabled"))
    models = {m: model_predictions(s, m, c, data) for m, c in s.models.items()}
    nominal = classical_predictions(s, data, False)
    hybrids = {}
    for m in s.hybrid_from:
        hybrids.update(hybrid_predictions(s, data, False, m, models[m]))
    samples = set(pq.read_table(nominal, columns=["sample_id"])["sample_id"].to_pylist())
    rows = {}
    for label, path in [*models.items(), (SGBM_LABEL, nominal), *hybrids.items()]:
        rows[label] = {"clean": scores(clean[label], s.split, samples),
                       "rendered": scores(path, s.split, samples)}  # fmt: skip
    section = {"data": str(data), "name": card["name"], "engine": card.get("engine"),
               "degradations": card.get("degradations", []), "limitations":
               card.get("limitations", []), "samples": len(samples)}  # fmt: skip
    by_family = samples_by_family(data, samples)
    if len(by_family) > 1:  # a set that mixes receivers: each model's error per family
        groups = sorted(by_family.items())
        section["per_family"] = {
            label: {name: scores(path, s.split, ids)["rmse_m"] for name, ids in groups}
            for label, path in [*models.items(), (SGBM_LABEL, nominal), *hybrids.items()]
        }
        section["family_counts"] = {name: len(ids) for name, ids in sorted(by_family.items())}
    if drifted:
        told = classical_predictions(s, data, False, rig="true")
        rows[SGBM_LABEL]["told_true_rig"] = scores(told, s.split, samples)
        told_models = {m: model_predictions(s, m, c, data, told_true_rig=True)
                       for m, c in s.models.items() if can_be_told_the_rig(c)}  # fmt: skip
        for m, path in told_models.items():
            rows[m]["told_true_rig"] = scores(path, s.split, samples)
        for m in s.hybrid_from:  # both halves told, where the learned one can be
            start = told_models.get(m, models[m])
            for label, told in hybrid_predictions(s, data, False, m, start, "true").items():
                rows[label]["told_true_rig"] = scores(told, s.split, samples)
        errors = dataset.manifest(["sample_id", *RIG_ERROR_COLUMNS]).to_pydict()
        section["largest_rig_error"] = {  # the farthest any pair is from a perfect rig
            c: float(np.max(np.abs(np.asarray(errors[c]) - OPTIONAL_DEFAULTS[c])))
            for c in RIG_ERROR_COLUMNS
        }
    section["rows"] = {m: {k: {q: v[q] for q in ("count", "rmse_m", "median_m", "p95_m")}
                           for k, v in r.items()} for m, r in rows.items()}  # fmt: skip
    return section


# -- what the numbers say ------------------------------------------------------------------------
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


def plot_sweep(sweep: Sweep, results: dict[str, list[float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stereo_lightning.evaluation.plots import save_figure

    levels = list(range(len(sweep.values) + 1))
    figure, axes = plt.subplots(figsize=(6, 4.2))
    for k, (label, rmse) in enumerate(results.items()):
        colour = f"C{k}"
        axes.plot(levels, rmse, "o-", color=colour, label=label)
        axes.plot([0], [rmse[0]], "s", color=colour, markersize=9, markerfacecolor="none")
        axes.axhline(2 * rmse[0], color=colour, linestyle=":", linewidth=0.8)
    unit = f" ({sweep.unit})" if sweep.unit else ""
    axes.set_xticks(levels, [f"none\n({sweep.none:g})", *[f"{v:g}" for v in sweep.values]])
    axes.set_xlabel(f"{sweep.label}: {sweep.parameter}{unit}")
    axes.set_ylabel("RMSE (m)")
    axes.set_yscale("log")
    axes.set_title("square: clean; dotted: twice the clean RMSE", fontsize=9)
    axes.legend(fontsize=8)
    axes.grid(True, which="both", alpha=0.3)
    figure.tight_layout()
    save_figure(figure, path)


def contact_sheet(clean: Path, levels: dict[str, list[Path]], path: Path) -> None:
    """One frame (the first sample's left image) clean and at every level of every sweep: a
    row per degradation, a column per level."""
    import cv2
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stereo_lightning.evaluation.plots import save_figure

    sample = min(level_samples(next(iter(levels.values()))[0]))  # in every degraded copy
    table = Dataset(clean).manifest(["sample_id", "left_path"]).to_pydict()
    relative = table["left_path"][table["sample_id"].index(sample)]

    def image(folder: Path):
        # Each copy's image checked against its own frame record as it is read.
        raw = np.frombuffer(Dataset(folder).image_bytes(relative), dtype=np.uint8)
        picture = cv2.imdecode(raw, cv2.IMREAD_COLOR)
        return None if picture is None else picture[..., ::-1]

    columns = 1 + max(len(row) for row in levels.values())
    figure, axes = plt.subplots(
        len(levels), columns, figsize=(1.9 * columns, 1.2 * len(levels)), squeeze=False
    )
    for r, (kind, row) in enumerate(levels.items()):
        for c, folder in enumerate([clean, *row]):
            axis = axes[r][c]
            picture = image(folder)
            if picture is not None:
                axis.imshow(picture)
            axis.set_xticks([])
            axis.set_yticks([])
            if c == 0:
                axis.set_ylabel(kind, fontsize=7)
            if r == 0:
                axis.set_title("clean" if c == 0 else f"level {c}", fontsize=7)
        for c in range(1 + len(row), columns):
            axes[r][c].axis("off")
    figure.tight_layout(pad=0.3)
    save_figure(figure, path)


def write_report(s: Settings, result: dict) -> None:
    s.out.mkdir(parents=True, exist_ok=True)
    (s.out / "report.json").write_text(json.dumps(result, indent=2) + "\n")
    labels = result["models"]
    lines = [
        f"# Robustness of {', '.join(labels)} on {s.data.name} ({s.split})",
        "",
        f"`{result['command']}`. Each degradation is applied alone to the clean {s.split} "
        f"split ({result['samples']} samples), at each level of the sweep; level 0 is the "
        "clean split. RMSE in cm (median / p95 beside it).",
        "",
        "![one frame at every level](contact_sheet.png)",
        "",
        "## Where the RMSE doubles",
        "",
        "| degradation | parameter | " + " | ".join(labels) + " |",
        "|---|---|" + "---|" * len(labels),
    ]
    for kind, sweep in result["sweeps"].items():
        unit = f" ({sweep['unit']})" if sweep["unit"] else ""
        doubles = [sweep["doubles_at"][m] for m in labels]
        cells = ["beyond the sweep" if d is None else f"{d:.3g}" for d in doubles]
        lines.append(f"| {kind} | {sweep['parameter']}{unit} | " + " | ".join(cells) + " |")
    for kind, reason in result["skipped"].items():
        lines.append(f"| {kind} | skipped: {reason} |" + " |" * len(labels))
    for kind, sweep in result["sweeps"].items():
        unit = f" ({sweep['unit']})" if sweep["unit"] else ""
        lines += [
            "",
            f"## {kind}",
            "",
            f"![{kind}]({kind}.png)",
            "",
            f"| level | {sweep['parameter']}{unit} | " + " | ".join(labels) + " |",
            "|---|---|" + "---|" * len(labels),
        ]
        for level, value in enumerate([sweep["none"], *sweep["values"]]):
            cells = []
            for m in labels:
                row = sweep["metrics"][m][level]
                cells.append(f"{cm(row['rmse_m'])} ({cm(row['median_m'])} / {cm(row['p95_m'])})")
            shown = f"none ({value:g})" if level == 0 else f"{value:g}"
            lines.append(f"| {level} | {shown} | " + " | ".join(cells) + " |")
    for section in result.get("rendered", []):
        lines += rendered_lines(section)
    (s.out / "report.md").write_text("\n".join(lines) + "\n")


def rendered_lines(section: dict) -> list[str]:
    told = "largest_rig_error" in section
    what = ", ".join(section["degradations"]) or "none"
    lines = [
        "",
        f"## Re-rendered: {section['name']}",
        "",
        f"The same poses rendered again (`{section['data']}`, {section['engine']}; its "
        f"conditions: {what}; {section['samples']} pairs). RMSE in cm (median / p95).",
    ]
    if told:
        largest = section["largest_rig_error"]
        lines += [
            "",
            f"The right camera drifted per pair by up to {largest['right_yaw_error_deg']:.2g}° "
            f"yaw, {largest['right_pitch_error_deg']:.2g}° pitch, "
            f"{largest['right_roll_error_deg']:.2g}° roll and "
            f"{100 * largest['baseline_scale']:.2g} % baseline. Every model assumes the "
            "nominal rig; SGBM + ICP, the key-point model and each hybrid are also told "
            "each pair's true rig (the thesis's CNNs have no rig to be told).",
        ]
    header = "| model | clean | re-rendered |" + (" told the true rig |" if told else "")
    lines += ["", header, "|---|---|---|" + ("---|" if told else "")]
    keys = ("clean", "rendered", "told_true_rig") if told else ("clean", "rendered")
    for label, row in section["rows"].items():
        shown = [f"{cm(row[k]['rmse_m'])} ({cm(row[k]['median_m'])} / {cm(row[k]['p95_m'])})"
                 if k in row else "—" for k in keys]  # fmt: skip
        lines.append(f"| {label} | " + " | ".join(shown) + " |")
    if "per_family" in section:
        counts = section["family_counts"]
        names = list(counts)
        pairs = ", ".join(f"{n} {c}" for n, c in counts.items())
        lines += ["", f"RMSE in cm per receiver family (pairs: {pairs}):", ""]
        lines += ["| model | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        for label, row in section["per_family"].items():
            lines.append(f"| {label} | " + " | ".join(cm(row[n]) for n in names) + " |")
    return lines


# -- the whole job -------------------------------------------------------------------------------
def robustness(s: Settings, sweeps: list[Sweep], command: str) -> dict:
    inputs = check_inputs(s)
    card = inputs["card"]
    for data in s.rendered:
        check_rendered_set(s, card, data)
    sequences = card.get("kind") == "sequence" or card.get("frames_per_sequence", 1) > 1
    labels = [*s.models, SGBM_LABEL, *[h for m in s.hybrid_from for h in hybrid_labels(s, m)]]

    def predictions_for(data: Path) -> dict[str, Path]:
        found = {m: model_predictions(s, m, c, data) for m, c in s.models.items()}
        found[SGBM_LABEL] = classical_predictions(s, data, sequences)
        for m in s.hybrid_from:
            found.update(hybrid_predictions(s, data, sequences, m, found[m]))
        return found

    clean = predictions_for(s.data)
    first_level = None
    sheet_rows: dict[str, list[Path]] = {}
    result = {"command": command, "data": str(s.data), "split": s.split, "limit": s.limit,
              "models": labels, "sweeps": {}, "skipped": {}}  # fmt: skip
    for sweep in sweeps:
        if sweep.kind == "haze" and not inputs["has_depth"]:
            result["skipped"]["haze"] = "the clean set has no depth pass (render.depth: true)"
            continue
        indices = range(1, len(sweep.values) + 1)
        levels = [degraded_level(s, card, sweep, i) for i in indices]
        first_level = first_level or levels[0]
        sheet_rows[sweep.label] = levels
        samples = level_samples(levels[0])  # the clean level is scored on the same samples
        per_level = [clean, *[predictions_for(level) for level in levels]]
        metrics = {m: [scores(p[m], s.split, samples) for p in per_level] for m in labels}
        rmse = {m: [row["rmse_m"] for row in metrics[m]] for m in labels}
        result["sweeps"][sweep.label] = {
            "parameter": sweep.parameter,
            "unit": sweep.unit,
            "none": sweep.none,
            "values": list(sweep.values),
            "fixed": dict(sweep.fixed),
            "rmse_m": rmse,
            "metrics": {
                m: [{k: row[k] for k in ("count", "rmse_m", "median_m", "p95_m")} for row in rows]
                for m, rows in metrics.items()
            },
            "doubles_at": {m: doubling_level(sweep, rmse[m]) for m in labels},
        }
        plot_sweep(sweep, rmse, s.out / f"{sweep.label}.png")
    if s.rendered:
        result["rendered"] = [rendered_section(s, data, clean) for data in s.rendered]
    result["samples"] = len(level_samples(first_level)) if first_level else 0
    if sheet_rows:
        contact_sheet(s.data, sheet_rows, s.out / "contact_sheet.png")
    write_report(s, result)
    return result


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.pipelines.robustness"),
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--data", type=Path, required=True, help="the clean dataset")
    p.add_argument("--ckpts", type=Path, nargs="*", default=[], help="checkpoints to sweep")
    p.add_argument("--labels", nargs="*", help="one name per checkpoint (default: run names)")
    p.add_argument("--split", default="test")
    p.add_argument("--limit", type=int, help="only the first N samples of the split")
    p.add_argument("--sweeps", type=Path, default=DEFAULT_SWEEPS)
    p.add_argument("--out", type=Path, help="report folder (default reports/robustness/<data>)")
    p.add_argument("--work", type=Path, help="degraded copies (default datasets/robustness/<data>)")
    p.add_argument("--workers", type=int, default=2, help="degrade processes")
    p.add_argument(
        "--rendered-data",
        type=Path,
        nargs="*",
        default=[],
        help="the same poses rendered again (another engine, a drifted rig: camera.right_error, "
        "varied ground or light): every model and SGBM + ICP are scored on each; on a drifted "
        "rig SGBM + ICP is also told the true one",
    )
    p.add_argument(
        "--hybrid-from",
        nargs="*",
        default=[],
        help="labels of --ckpts whose estimates also start SGBM + ICP (the hybrid, "
        "classical --start-from), scored as one more row at every level",
    )
    p.add_argument(
        "--hybrid-trust-sigma-m",
        type=float,
        help="the hybrids trust a vouched-for estimate only within this σ length (metres; "
        "classical --trust-sigma-m)",
    )
    p.add_argument(
        "--hybrid-bias-from",
        type=Path,
        help="a clean hybrid's predictions with validation rows (make keypoints's): ICP's "
        "bias fitted there (classical.bias) is taken off each hybrid, one more row each",
    )
    return p


def bias_from_file(path: Path) -> AxisBias:
    from stereo_lightning.evaluation.predictions import read_predictions_table

    try:
        return fit_bias_from(read_predictions_table(path))
    except InputError as error:
        raise RobustnessError(f"--hybrid-bias-from: {error}") from None


def settings_from(args) -> Settings:
    labels = args.labels or [checkpoint_label(c) for c in args.ckpts]
    if len(labels) != len(args.ckpts):
        raise RobustnessError(f"--labels: {len(labels)} given for {len(args.ckpts)} checkpoints")
    if len(set(labels)) != len(labels) or SGBM_LABEL in labels:
        raise RobustnessError(f"--labels: must be distinct and not {SGBM_LABEL!r}: {labels}")
    if args.limit is not None and args.limit < 1:
        raise RobustnessError(f"--limit: must be >= 1, got {args.limit}")
    if args.hybrid_trust_sigma_m is not None and not args.hybrid_trust_sigma_m > 0:
        raise RobustnessError(f"--hybrid-trust-sigma-m: must be positive, got "
                              f"{args.hybrid_trust_sigma_m}")  # fmt: skip
    unknown = [m for m in args.hybrid_from if m not in labels]
    if unknown:
        raise RobustnessError(f"--hybrid-from: {unknown[0]!r} is not one of --labels {labels}")
    bias = None
    if args.hybrid_bias_from is not None:
        if not args.hybrid_from:
            raise RobustnessError("--hybrid-bias-from needs --hybrid-from (it is the hybrid's)")
        bias = bias_from_file(args.hybrid_bias_from)
    name = args.data.name
    return Settings(
        data=args.data,
        split=args.split,
        limit=args.limit,
        models=dict(zip(labels, args.ckpts, strict=True)),
        out=args.out or REPO / "reports" / "robustness" / name,
        work=args.work or REPO / "datasets" / "robustness" / name,
        workers=args.workers,
        rendered=tuple(args.rendered_data),
        hybrid_from=tuple(args.hybrid_from),
        hybrid_trust_sigma_m=args.hybrid_trust_sigma_m,
        hybrid_bias=bias,
    )


@exit_on_input_error  # ours, and the dataset readers' and degrade's
def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    command = " ".join([program("python -m stereo_lightning.pipelines.robustness"), *argv])
    s = settings_from(args)
    refuse_destructive_output(s.out, [s.data, *s.models.values()], folder=True)
    sweeps = load_sweeps(args.sweeps)

    def job() -> Path:
        robustness(s, sweeps, command)
        return s.out / "report.md"

    return reported(PROGRAM, job)


if __name__ == "__main__":
    sys.exit(main())
