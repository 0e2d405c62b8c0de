"""The robustness job's steps: each degraded level, each model's and SGBM + ICP's (and the
hybrids') predictions on a set, made once and keyed by what they depend on, and the scores on a
re-render of the same poses. Part of ``make robustness`` (pipelines.robustness)."""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import yaml

from stereo_lightning.classical import LABEL as CLASSICAL_LABEL
from stereo_lightning.classical.bias import AxisBias, corrected_table
from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.atomic import write_table
from stereo_lightning.dataset.manifest import OPTIONAL_DEFAULTS
from stereo_lightning.pipelines.robustness_sweeps import RobustnessError, Sweep
from stereo_lightning.pipelines.scoring import samples_by_family, scores
from stereo_lightning.pipelines.steps import (
    PY,
    HybridStart,
    check_run_checkpoints,
    classical_command,
    predict_command,
    predictions_current,
    run_class_path,
    run_step,
)
from stereo_lightning.studio.rig_error import MANIFEST_COLUMNS as RIG_ERROR_COLUMNS

PROGRAM = "robustness"
SGBM_LABEL = CLASSICAL_LABEL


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
    hybrid = None if start is None else HybridStart(start[1], trust)
    args = classical_command(data, predictions, split=s.split, last_frames=sequences, rig=rig,
                             limit=limit, start=hybrid)  # fmt: skip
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
