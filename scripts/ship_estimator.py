"""Package a trained key-point network and what was fitted beside it as estimator weights.

    python scripts/ship_estimator.py \\
        --checkpoint runs/reproduce/keypoint-train1.0000/run/checkpoints/best_….ckpt \\
        --reports reports/reproduce/keypoints reports/reproduce/keypoints/finish640x360 \\
        --live datasets/cnn-12-20-bg-rot-boom-medium \\
            datasets/cnn-12-20-bg-rot-boom-medium-640-scored \\
        --out stereo_lightning/estimator/shipped/keypoints-a10-12-20.npz

Each ``--reports`` folder is one finish of `make keypoints` / `make reproduce KEYPOINTS=1`
(its report.json, its evaluate report, its prediction files). From them: the key points' σ
temperature and the trust bound (fitted on the validation split), and per finish resolution
the hybrid's σ temperature and ICP's bias (both fitted on validation), and where the folder
scored it, the weights that average the hybrid's answer with the key points' and that
average's own σ temperature; the test figures go into the model card. With ``--live``, each
set's finish is then calibrated again on the live estimator's own answers to its validation
pairs (stereo_lightning.estimator.calibrate: the live path senses less than the batch hybrid,
and its answers differ), and its test pairs are scored as the estimator answers them. Writes
the ``.npz`` (weights only, stereo_lightning.estimator.weights) and ``MODEL_CARD.md`` beside
it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.evaluation.calibration import temperature_text  # noqa: E402
from stereo_lightning.pipelines.formatting import cm_interval  # noqa: E402
from stereo_lightning.tracking.fusion import describe  # noqa: E402

KEYPOINT_LABEL = "Stereo key points"
DEBIASED_LABEL = "SGBM + ICP, key-point start, bias off"
AVERAGED_LABEL = "SGBM + ICP and key points, averaged per axis"
NAMES = ("the hybrid's", "the key points'")  # the averaged pair, as the model card names them


def temperature(evaluate_report: dict, label: str) -> float | list[float] | None:
    entry = next((m for m in evaluate_report["models"] if m["label"] == label), None)
    calibrated = ((entry or {}).get("calibration") or {}).get("calibrated") or {}
    return calibrated.get("temperature")


def finish_of(folder: Path) -> tuple[str, dict, dict]:
    """(resolution "WxH", the keypoints report, the evaluate report) of one report folder."""
    result = json.loads((folder / "report.json").read_text())
    evaluated = json.loads((folder / result["scored_on"] / "report.json").read_text())
    width, height = evaluated["rig"]["resolution"]
    return f"{width}x{height}", result, evaluated


def ship_metadata(reports: list[Path], card: dict, checkpoint: Path) -> dict:
    from stereo_lightning.classical.bias import biases_from_json
    from stereo_lightning.classical.hybrid import trust_bound
    from stereo_lightning.machine.benchrecord import machine_description

    finishes, figures = {}, {}
    keypoints_file, keypoint_temperature = None, None
    for folder in reports:
        size, result, evaluated = finish_of(folder)
        models = result["models"]
        if keypoints_file is None:
            keypoints_file = Path(models[KEYPOINT_LABEL]["predictions"])
            keypoint_temperature = temperature(evaluated, KEYPOINT_LABEL)
        debiased = Path(models[DEBIASED_LABEL]["predictions"])
        bias = biases_from_json(debiased.with_suffix(".bias.json").read_text())[""]
        finishes[size] = {
            "sigma_temperature": temperature(evaluated, DEBIASED_LABEL),
            "icp_bias": json.loads(bias.to_json()),
        }
        if AVERAGED_LABEL in models:
            weights_file = Path(models[AVERAGED_LABEL]["predictions"]).with_suffix(".weights.json")
            fitted = json.loads(weights_file.read_text())
            fitted.pop("fit_split", None)
            finishes[size]["averaging"] = {
                **fitted,
                "sigma_temperature": temperature(evaluated, AVERAGED_LABEL),
            }
        figures[size] = {
            label: {k: models[label][k] for k in ("count", "rmse_m", "median_m", "p95_m",
                                                  "rmse_interval_m", "median_interval_m")}
            for label in (KEYPOINT_LABEL, DEBIASED_LABEL, AVERAGED_LABEL) if label in models
        }  # fmt: skip
        fit = result["fit"]
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True,
                            text=True).stdout.strip()  # fmt: skip
    return {
        "family": "a10",
        "card": card,
        "keypoint_sigma_temperature": keypoint_temperature,
        "trust_sigma_m": trust_bound(keypoints_file),
        "finishes": finishes,
        "model_card": {
            "data": card.get("name"),
            "train_pairs": fit.get("train_pairs"),
            "recipe": "configs/train/model/keypoint.yaml",
            "checkpoint": checkpoint.name,
            "best_epoch": fit.get("best_epoch"),
            "precision": fit.get("precision"),
            "command": "make reproduce KEYPOINTS=1",
            "commit": commit,
            "machine": machine_description(),
            "test": figures,
        },
    }


def calibrate_live(meta: dict, state: dict, datasets: list[Path], limit: int | None) -> dict:
    """``meta`` with the finish of each of ``datasets`` (by its resolution) fitted on the live
    estimator's answers to its validation split, and the live figures on its test split in
    the model card (``live_test``)."""
    import copy
    import tempfile

    from stereo_lightning.dataset import Dataset
    from stereo_lightning.estimator import Estimator
    from stereo_lightning.estimator.calibrate import (
        fit_live_calibration,
        live_answers,
        live_scores,
    )
    from stereo_lightning.estimator.estimator import resolution_key
    from stereo_lightning.estimator.weights import EstimatorWeights

    meta = copy.deepcopy(meta)
    with tempfile.TemporaryDirectory(prefix="ship-") as folder:
        for root in datasets:
            data = Dataset(root)
            card = data.card()
            size = resolution_key(card)
            if size not in meta["finishes"]:
                raise SystemExit(f"--live {root}: {size}, a finish none of --reports scored")
            weights = EstimatorWeights(state, meta).save(Path(folder) / "batch.npz")
            estimator = Estimator.load(weights, card, average=False)
            calibration = fit_live_calibration(live_answers(estimator, data, "val", limit))
            calibration["fitted_on"]["data"] = card.get("name")
            scores = live_scores(live_answers(estimator, data, "test", limit), calibration)
            meta["finishes"][size] = {**meta["finishes"][size], **calibration}
            meta["model_card"].setdefault("live_test", {})[size] = scores
            print(f"[ship] {size}: live hybrid {100 * scores['hybrid']['rmse_m']:.1f} cm, "
                  f"averaged {100 * scores['averaged']['rmse_m']:.1f} cm RMSE on test")  # fmt: skip
    return meta


def live_markdown(meta: dict) -> list[str]:
    """The model card's rows of the estimator as it answers (``calibrate_live``'s figures)."""
    live = meta["model_card"].get("live_test") or {}
    if not live:
        return []
    lines = [
        "",
        "As `estimate` answers (the live path, `estimator.LiveSettings`: SGBM in the start's "
        "window, ICP on 400 points), its finish calibrated on its own answers to the "
        "validation pairs:",
        "",
        "| finish | answer | test pairs | RMSE cm [90 %] | median cm [90 %] | p95 cm | "
        "σ covers 1σ / 2σ | ICP answered |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for size, scores in live.items():
        for key, answer in (("hybrid", "hybrid (`--no-average`)"),
                            ("averaged", "averaged with the key points")):  # fmt: skip
            row = scores[key]
            rmse, median = cm_interval(row, "rmse"), cm_interval(row, "median")
            lines.append(
                f"| SGBM + ICP at {size} | {answer} | {row['count']} | {rmse} | {median} | "
                f"{100 * row['p95_m']:.1f} | {100 * row['coverage_1sigma']:.0f} / "
                f"{100 * row['coverage_2sigma']:.0f} % | {100 * scores['icp_share']:.0f} % |"
            )
    return lines


def model_card_markdown(meta: dict) -> str:
    card = meta["model_card"]
    lines = [
        "# Model card: the shipped stereo key-point estimator",
        "",
        f"- Data: `{card['data']}` (the fitted 70° rig, 320 × 180), trained on its train split "
        f"with `{card['recipe']}`, best epoch {card['best_epoch']}, precision "
        f"{card['precision']}, on {card['machine']}.",
        f"- Made by `{card['command']}`, packaged by `scripts/ship_estimator.py` at commit "
        f"`{card['commit'][:12]}`.",
        f"- Calibrated on the validation split: key-point σ × "
        f"{temperature_text(meta['keypoint_sigma_temperature'])}; trusted starts where ‖σ‖ ≤ "
        f"{meta['trust_sigma_m']:.3f} m.",
        *[
            f"- At {size} ICP's bias, σ's temperatures and the averaging weights are fitted on "
            f"the live estimator's own answers to {found['fitted_on']['pairs']} validation "
            f"pairs of `{found['fitted_on'].get('data')}` (the table's batch rows used the "
            "batch hybrid's)."
            for size, found in meta["finishes"].items()
            if (found.get("fitted_on") or {}).get("path") == "live"
        ],
        *[
            f"- At {size} the hybrid's answer is averaged with the key points' "
            f"{describe(found['averaging'], NAMES)}, fitted on "
            "validation; `--no-average` answers with the hybrid alone."
            for size, found in meta["finishes"].items()
            if found.get("averaging")
        ],
        "",
        "| finish | estimator | test pairs | RMSE cm [90 %] | median cm [90 %] | p95 cm |",
        "|---|---|---:|---:|---:|---:|",
    ]
    shown = set()
    for size, rows in card["test"].items():
        for label, row in rows.items():
            finish = "none" if label == KEYPOINT_LABEL else f"SGBM + ICP at {size}"
            if (finish, label) in shown:  # the key points alone are the same at every finish
                continue
            shown.add((finish, label))
            rmse, median = cm_interval(row, "rmse"), cm_interval(row, "median")
            lines.append(f"| {finish} | {label} | {row['count']} | {rmse} | "
                         f"{median} | {100 * row['p95_m']:.1f} |")  # fmt: skip
    lines += live_markdown(meta)
    lines += [
        "",
        "Use: `stereo-lightning estimate --left L.png --right R.png --card dataset.json`, or",
        '`Estimator.load().estimate(left, right)` (docs/user-guide.md, "The estimator").',
    ]
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--reports", type=Path, nargs="+", required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--live", type=Path, nargs="+", default=[],
                        help="pair sets, one per finish resolution: each finish calibrated on "
                        "the live estimator's answers to the set's validation split")  # fmt: skip
    parser.add_argument("--limit", type=int, help="the first N pairs of each split (a check)")
    args = parser.parse_args()

    from stereo_lightning.dataset import Dataset
    from stereo_lightning.estimator.weights import EstimatorWeights, state_from_checkpoint

    result = json.loads((args.reports[0] / "report.json").read_text())
    card = Dataset(Path(result["data_root"])).card()
    meta = ship_metadata(args.reports, card, args.checkpoint)
    state = state_from_checkpoint(args.checkpoint)
    if args.live:
        meta = calibrate_live(meta, state, args.live, args.limit)
    EstimatorWeights(state, meta).save(args.out)
    (args.out.parent / "MODEL_CARD.md").write_text(model_card_markdown(meta))
    print(f"wrote {args.out} ({args.out.stat().st_size / 2**20:.1f} MiB) and MODEL_CARD.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
