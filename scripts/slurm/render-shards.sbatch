#!/bin/bash
# Render one dataset as a Slurm job array: array task I renders shard I of the array's size,
# into one folder on a file system every node shares. Submit from the repository's root:
#
#   sbatch --array=0-31 --cpus-per-task=8 scripts/slurm/render-shards.sbatch \
#       configs/render/cnn-12-50.yaml datasets/cnn-12-50 --workers 8
#
# Arguments after the output folder go to the render unchanged. Every task resumes, so a
# re-submitted (or pre-empted and requeued) task finishes only the frames it lacks, and any
# split of the work gives the same bytes (tests/scaleout/test_slurm.py checks both).
#SBATCH --job-name=render-shards
#SBATCH --output=slurm-%x-%A_%a.out
#SBATCH --requeue
set -euo pipefail
if [ $# -lt 2 ] || [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
    echo "usage: sbatch --array=0-<N-1> $0 CONFIG OUT [render arguments...]" >&2
    exit 2
fi
config=$1 out=$2
shift 2
exec "${PYTHON:-.venv/bin/python}" blender/render_sequences.py --config "$config" --out "$out" \
    --shard "${SLURM_ARRAY_TASK_ID}/${SLURM_ARRAY_TASK_COUNT}" --resume "$@"
