"""Package a trained key-point network and what was fitted beside it as estimator weights.

    python scripts/ship_estimator.py \\
        --checkpoint runs/reproduce/keypoint-train1.0000/run/checkpoints/best_….ckpt \\
        --reports reports/reproduce/keypoints reports/reproduce/keypoints/finish640x360 \\
        --out stereo_lightning/estimator/shipped/keypoints-a10-12-20.npz

Each ``--reports`` folder is one finish of `make keypoints` / `make reproduce KEYPOINTS=1`
(its report.json, its evaluate report, its prediction files). From them: the key points' σ
temperature and the trust bound (fitted on the validation split), and per finish resolution
the hybrid's σ temperature and ICP's bias (both fitted on validation), and where the folder
scored it, the weights that average the hybrid's answer with the key points' and that
average's own σ temperature; the test figures go into the model card. Writes the ``.npz``
(weights only, stereo_lightning.estimator.weights) and ``MODEL_CARD.md`` beside it.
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

KEYPOINT_LABEL = "Stereo key points"
DEBIASED_LABEL = "SGBM + ICP, key-point start, bias off"
AVERAGED_LABEL = "SGBM + ICP and key points, averaged per axis"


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
            "icp_bias": {
                "slope": list(bias.slope),
                "offset_m": list(bias.offset_m),
                "pairs": bias.pairs,
            },
        }
        if AVERAGED_LABEL in models:
            weights_file = Path(models[AVERAGED_LABEL]["predictions"]).with_suffix(".weights.json")
            finishes[size]["averaging"] = {
                "second_weight": json.loads(weights_file.read_text())["second_weight"],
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


def model_card_markdown(meta: dict) -> str:
    card = meta["model_card"]
    lines = [
        "# Model card: the shipped stereo key-point estimator",
        "",
        f"- Data: `{card['data']}` (the fitted 70° rig, 320 × 180), trained on its train split "
        f"with `{card['recipe']}`, best epoch {card['best_epoch']}, precision "
        f"{card['precision']}, on {card['machine']}.",
        f"- Made by `{card['command']}` at commit `{card['commit'][:12]}`, packaged by "
        "`scripts/ship_estimator.py`.",
        f"- Calibrated on the validation split: key-point σ × "
        f"{temperature_text(meta['keypoint_sigma_temperature'])}; trusted starts where ‖σ‖ ≤ "
        f"{meta['trust_sigma_m']:.3f} m.",
        *[
            f"- At {size} the hybrid's answer is averaged with the key points', their weight "
            f"per axis {' / '.join(f'{w:.2f}' for w in found['averaging']['second_weight'])} "
            "(x / y / z), fitted on validation; `--no-average` answers with the hybrid alone."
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
            rmse, median = (
                "{:.1f} [{:.1f}, {:.1f}]".format(100 * row[f"{stat}_m"],
                                                 *[100 * v for v in row[f"{stat}_interval_m"]])
                for stat in ("rmse", "median")
            )  # fmt: skip
            lines.append(f"| {finish} | {label} | {row['count']} | {rmse} | "
                         f"{median} | {100 * row['p95_m']:.1f} |")  # fmt: skip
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
    args = parser.parse_args()

    from stereo_lightning.dataset import Dataset
    from stereo_lightning.estimator.weights import EstimatorWeights, state_from_checkpoint

    result = json.loads((args.reports[0] / "report.json").read_text())
    card = Dataset(Path(result["data_root"])).card()
    meta = ship_metadata(args.reports, card, args.checkpoint)
    EstimatorWeights(state_from_checkpoint(args.checkpoint), meta).save(args.out)
    (args.out.parent / "MODEL_CARD.md").write_text(model_card_markdown(meta))
    print(f"wrote {args.out} ({args.out.stat().st_size / 2**20:.1f} MiB) and MODEL_CARD.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
