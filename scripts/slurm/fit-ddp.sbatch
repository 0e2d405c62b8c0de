#!/bin/bash
# Data-parallel training under Slurm: one process per task, Lightning reads its rank, its
# node and the rendezvous from Slurm's environment (no launcher of its own). The devices and
# nodes follow the allocation, so the same file serves one CPU node and many GPU nodes:
#
#   sbatch --nodes=1 --ntasks-per-node=2 scripts/slurm/fit-ddp.sbatch \
#       --config configs/train/model/medium.yaml --data.init_args.root datasets/cnn-12-50 --trainer.accelerator cpu
#   sbatch --nodes=2 --ntasks-per-node=4 --gres=gpu:4 scripts/slurm/fit-ddp.sbatch \
#       --config configs/train/model/medium.yaml --data.init_args.root datasets/cnn-12-50 --trainer.accelerator gpu
#
# Arguments go to `stereo_lightning fit` unchanged; batch_size is per process.
#SBATCH --job-name=fit-ddp
#SBATCH --output=slurm-%x-%j.out
set -euo pipefail
if [ -z "${SLURM_NTASKS_PER_NODE:-}" ]; then
    echo "usage: sbatch --nodes=M --ntasks-per-node=K $0 [fit arguments...]" >&2
    exit 2
fi
exec srun "${PYTHON:-.venv/bin/python}" -m stereo_lightning fit "$@" \
    --trainer.strategy ddp --trainer.devices "${SLURM_NTASKS_PER_NODE%%(*}" \
    --trainer.num_nodes "${SLURM_NNODES}"
