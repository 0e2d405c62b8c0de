#!/usr/bin/env bash
# make evaluate: predict DATA's split with each checkpoint (through its run's own config), run
# the SGBM + ICP baseline on the same split, and write one report comparing them all.
# Usage: scripts/evaluate_checkpoints.sh DATA SPLIT REPORT [CKPT ...]
set -euo pipefail
cd "$(dirname "$0")/.."
data=$1 split=$2 report=$3; shift 3
PY=.venv/bin/python
mkdir -p "$report"
predictions=() labels=()
for ckpt in "$@"; do
    run_dir=$(dirname "$(dirname "$ckpt")")  # <run>/checkpoints/<file>.ckpt
    label=$(basename "$(dirname "$run_dir")")/$(basename "$run_dir")
    out="$report/$(echo "$label" | tr '/' '-').parquet"
    "$PY" -m stereo_lightning predict --config "$run_dir/config.yaml" --ckpt_path "$ckpt" \
        --data.init_args.root "$data" --data.init_args.predict_split "$split" \
        --prediction_writer.output "$out" --prediction_writer.overwrite true \
        --trainer.logger false --trainer.default_root_dir "$report/predict-${out##*/}"
    predictions+=("$out") labels+=("$label")
done
"$PY" -m stereo_lightning.classical --data "$data" --split "$split" \
    --out "$report/classical.parquet" --overwrite
predictions+=("$report/classical.parquet") labels+=("SGBM+ICP")
"$PY" -m stereo_lightning.evaluation --data "$data" --split "$split" --out "$report" \
    --predictions "${predictions[@]}" --labels "${labels[@]}" --overwrite
echo "evaluate: $report/report.md"
