# Every user-facing job is a target here; `make help` lists them.
SHELL := /bin/bash
# Every variable a target reads, with its default; `make help` lists each with the ## line above
# it (a comment after a value would end the value in spaces).
## the interpreter of .venv (make setup)
PY := .venv/bin/python
## render, preview: the config configs/render/DATASET.yaml
DATASET ?= sphere-small
## render, preview: the dataset folder
OUT ?= datasets/$(DATASET)
## render: child processes
WORKERS ?= 1
## render: extra arguments, passed through as they are
RENDER_ARGS ?=
## blender-deps: the Blender executable
BLENDER ?= blender
## the dataset a job reads (train-svr: datasets/sphere; rectification-cost: the medium set)
DATA ?= datasets/cnn-12-20-bg-rot-boom-small
train-svr: DATA = datasets/sphere
rectification-cost: DATA = datasets/cnn-12-20-bg-rot-boom-medium
## compare, evaluate, robustness: the split scored
SPLIT ?= test
## train-cnn: a recipe in configs/train/model/
ARCH ?= yolo
## train-rnn: a recipe in configs/train/model/
VARIANT ?= transfer-train
## train-cnn, train-rnn: a recipe file in place of ARCH or VARIANT (the run is runs/<model>-<dataset>/)
CONFIG ?=
## train-rnn: the CNN checkpoint the CNN-LSTM starts from
CNN_CKPT ?=
## train-cnn, train-rnn: extra fit arguments
TRAIN_ARGS ?=
## train-svr: extra arguments
SVR_ARGS ?=
## compare, robustness: checkpoints to score
CKPTS ?=
## evaluate: prediction files to score
PREDICTIONS ?=
## evaluate: the report folder
REPORT ?= reports/evaluate
## robustness, rectification-cost: the first N pairs only
LIMIT ?=
## robustness: re-renders of DATA's poses
RENDERED ?=
## robustness: extra arguments
ROBUSTNESS_ARGS ?=
## rectification-cost: the drifted render of the medium set's test poses (…-calibration-test.yaml)
DRIFTED ?= datasets/cnn-12-20-bg-rot-boom-medium-calibration-test
## rectification-cost: extra arguments
RECTIFICATION_ARGS ?=
## icp-bias-sources: the sets rendered
BIAS_SETS := cnn-12-20-bg-rot-boom-medium-640-depth cnn-12-20-bg-rot-boom-medium-640-depth-nospecular
## demo, demo-seeds: extra arguments
DEMO_ARGS ?=
## reproduce: medium | small
SCALE ?= medium
## reproduce: a training seed
SEED ?=
## reproduce: 1 adds the 6-DoF row
POSE ?=
## reproduce: 1 adds the key points and the hybrid
KEYPOINTS ?=
## gap: extra arguments
GAP_ARGS ?=
## keypoints: extra arguments
KEYPOINTS_ARGS ?=
## track-figure: its arguments (the sequence set and every frame's estimates, with σ)
TRACK_ARGS ?=
## tensorboard: the port
TB_PORT ?= 6006
## tensorboard: the host
TB_HOST ?= localhost
## test, test-slow, test-slurm, test-hostile: extra pytest arguments
PYTEST_ARGS ?=
## test: processes (pytest-xdist), auto = one per core, 0 = none
PYTEST_WORKERS ?= auto
## clean-runs: 1 to delete runs/
CONFIRM ?=

.DEFAULT_GOAL := help
.PHONY: help setup test clean-runs test-slow test-slurm test-hostile lint blender-deps render preview train-cnn train-rnn train-svr tensorboard compare evaluate robustness rectification-cost icp-bias-sources bench demo demo-seeds reproduce fit-rig thesis-reading svr-gap estimate-figure gap keypoints keypoint-curve curve clean

help: ## list the targets and the variables they read
	@grep -hE '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*?## "}; {printf "  make %-14s %s\n", $$1, $$2}'
	@echo "Variables (make TARGET VAR=value), with their defaults:"
	@awk '/^## / {doc = substr($$0, 4); next} doc && /^[A-Z_]+ [:?]?=/ {split($$0, v, / [:?]?= ?/); \
	  printf "  %-18s %s%s\n", v[1], doc, v[2] == "" ? "" : " [" v[2] "]"} {doc = ""}' $(MAKEFILE_LIST)

setup: ## create .venv with the pinned set and the Debian libraries bpy needs (idempotent)
	@bash scripts/setup.sh

# Whole test files stay on one process, so a module's fixtures are built once.
test: setup ## run the test suite (fast tests; slow ones are `make test-slow`)
	$(PY) -m pytest -q -n $(PYTEST_WORKERS) --dist loadfile $(PYTEST_ARGS)

test-slow: setup ## run only the tests marked slow (the Slurm ones included: installs Slurm)
	@bash scripts/slurm/install-local.sh
	$(PY) -m pytest -q -m slow $(PYTEST_ARGS)

test-slurm: setup ## the README's Slurm render array and DDP fit under a one-node Slurm (installs slurm-wlm, munge)
	@bash scripts/slurm/install-local.sh
	$(PY) -m pytest -q -m slow tests/scaleout $(PYTEST_ARGS)

test-hostile: setup ## the hostile user's battery: every misuse once refused wrongly, as a fresh process
	$(PY) -m pytest -q -m slow tests/hostile $(PYTEST_ARGS)

lint: setup ## ruff over the whole tree
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

blender-deps: setup ## give a Blender executable's Python numpy/pyarrow/yaml (BLENDER=/path/to/blender)
	@bash scripts/blender_deps.sh $(BLENDER)

render: setup ## render configs/render/DATASET.yaml into datasets/DATASET (WORKERS=K; continues a killed render)
	$(PY) blender/render_sequences.py --config configs/render/$(DATASET).yaml --out $(OUT) \
	  --workers $(WORKERS) $(if $(wildcard $(OUT)/dataset.json),--resume) $(RENDER_ARGS)

preview: setup ## contact sheet (left, right, |L-R|) and x/y/z histograms into reports/DATASET/
	$(PY) -m stereo_lightning.studio.preview --data $(OUT) --out reports/$(DATASET)

train-cnn: setup ## train a CNN: ARCH=yolo|small|medium|large (a recipe in configs/train/model/) DATA=datasets/… [CONFIG=…]
	@$(PY) scripts/train_recipe.py train-cnn --recipe "$(ARCH)" --named-by ARCH --config "$(CONFIG)" \
	  --data "$(DATA)" -- $(TRAIN_ARGS)

train-rnn: setup ## train a CNN-LSTM: VARIANT=transfer-train|transfer-static|full-train (transfer-*-from-medium for 12–50 m) CNN_CKPT=… DATA=datasets/rnn-12-50
	@$(PY) scripts/train_recipe.py train-rnn --recipe "$(VARIANT)" --named-by VARIANT --config "$(CONFIG)" \
	  --data "$(DATA)" --cnn-checkpoint "$(CNN_CKPT)" -- $(TRAIN_ARGS)

train-svr: setup ## the SVR baseline of thesis chapter II: DATA=datasets/sphere
	$(PY) -m stereo_lightning.svr fit --data $(DATA) --out runs/svr/$(notdir $(DATA)) $(SVR_ARGS)

tensorboard: setup ## learning curves and residual plots of every run under runs/ (TB_PORT=6006 TB_HOST=localhost)
	$(PY) -m tensorboard.main --logdir runs --port $(TB_PORT) --host $(TB_HOST)

compare: setup ## predict CKPTS="a.ckpt b.ckpt", run SGBM + ICP on DATA's SPLIT (default test), score all in one report
	$(PY) -m stereo_lightning.pipelines.compare --data $(DATA) --split $(SPLIT) \
	  $(if $(CKPTS),--ckpts $(CKPTS))

evaluate: setup ## score prediction files PREDICTIONS="a.parquet b.parquet" on DATA's SPLIT into REPORT (default reports/evaluate)
	$(PY) -m stereo_lightning.evaluation --data $(DATA) --split $(SPLIT) --out $(REPORT) \
	  --overwrite --predictions $(PREDICTIONS)

robustness: setup ## RMSE against level of each degradation for CKPTS="…" and SGBM + ICP on DATA's SPLIT (LIMIT=N pairs; RENDERED="…" re-renders of its poses)
	$(PY) -m stereo_lightning.pipelines.robustness --data $(DATA) --split $(SPLIT) \
	  $(if $(CKPTS),--ckpts $(CKPTS)) $(if $(LIMIT),--limit $(LIMIT)) \
	  $(if $(RENDERED),--rendered-data $(RENDERED)) $(ROBUSTNESS_ARGS)

rectification-cost: setup ## what rectifying a drifted pair costs SGBM + ICP: DATA's first LIMIT test pairs beside DRIFTED, a drifted render of their poses
	$(PY) -m stereo_lightning.classical.rectification_cost --data $(DATA) --drifted $(DRIFTED) \
	  $(if $(LIMIT),--limit $(LIMIT)) $(RECTIFICATION_ARGS)

icp-bias-sources: setup ## where SGBM + ICP's bias comes from: ICP from the true pose on 40 pairs' sensed and depth-pass clouds, with and without the specular highlight (renders them first)
	@for set in $(BIAS_SETS); do \
	  $(MAKE) --no-print-directory render DATASET=$$set RENDER_ARGS="--shard 0/125" || exit 1; \
	  echo "$$set:"; $(PY) scripts/icp_bias_sources.py --data datasets/$$set --split all --pairs 40 || exit 1; \
	done

bench: setup ## every benchmark: figures into benchmarks.json, their table into BENCHMARKS.md
	$(PY) scripts/bench.py

.PHONY: docs
docs: setup ## regenerate the README's results table, BENCHMARKS.md and docs/reference/ from benchmarks.json and the code
	$(PY) scripts/results_table.py
	$(PY) scripts/benchmarks_table.py benchmarks.json BENCHMARKS.md
	$(PY) scripts/reference_docs.py

estimate-figure: setup ## the README's picture: a test pair of the 640 x 360 medium set, its detected key points and the estimate (docs/images/estimate.png)
	$(PY) scripts/estimate_figure.py --data datasets/cnn-12-20-bg-rot-boom-medium-640-scored

demo: setup ## the main job on a small default (render, train, evaluate, report)
	$(PY) -m stereo_lightning.pipelines.demo $(DEMO_ARGS)

demo-seeds: setup ## the demo's CNN and CNN-LSTM at training seeds 0, 1, 2 and their spread (reports/demo-seeds/; DEMO_ARGS="--seeds …"); rerun to continue
	$(PY) -m stereo_lightning.pipelines.demo_seeds $(DEMO_ARGS)

reproduce: setup ## the largest CPU reproduction: SCALE=medium|small SEED=N POSE=1 (6-DoF row) KEYPOINTS=1 (key points, hybrid); rerun to continue after a kill
	$(PY) -m stereo_lightning.pipelines.reproduce --scale $(SCALE) $(if $(SEED),--seed $(SEED)) $(if $(POSE),--pose) $(if $(KEYPOINTS),--keypoints) \
	  $(if $(filter medium,$(SCALE)),$(if $(SEED),,--bench-out benchmarks.json))

fit-rig: setup ## the field of view that explains the thesis's stated extents (reports/thesis-rig/)
	$(PY) scripts/fit_thesis_rig.py

thesis-reading: setup ## which reading of the thesis's RMSE (Euclidean, pooled, per-axis mean) its SVR's R² allows (reports/thesis-reading/)
	$(PY) scripts/thesis_reading.py --bench-out benchmarks.json

svr-gap: setup ## the SVR's gap to the thesis one factor at a time: field of view, sphere size, the RMSE's readings (reports/svr-gap/)
	$(PY) scripts/svr_gap.py --bench-out benchmarks.json

gap: setup ## the gap to the thesis, one factor at a time at 813 training pairs, CNN, CNN-LSTM and SGBM + ICP (GAP_ARGS=…); rerun to continue
	$(PY) -m stereo_lightning.pipelines.gap --bench-out benchmarks.json $(GAP_ARGS)

keypoints: setup ## the stereo key-point model and the hybrid on the reproduction's test pairs (KEYPOINTS_ARGS=…); rerun to continue
	$(PY) -m stereo_lightning.pipelines.keypoints --bench-out benchmarks.json $(KEYPOINTS_ARGS)

curve: setup ## the CNN's learning curve at five sizes (two seeds at the three smallest) and the CNN-LSTM's at three (reports/curve/; after make gap's whole-split fit); rerun to continue
	$(PY) -m stereo_lightning.pipelines.curve --bench-out benchmarks.json

track-figure: setup ## a few test trajectories, each frame, the causal track and the smoother against the truth (TRACK_ARGS="--data D --predictions P [--out F.png]")
	$(PY) scripts/track_figure.py $(TRACK_ARGS)

keypoint-curve: setup ## the key-point model's learning curve from the sizes make keypoints trained (reports/keypoints/curve.md)
	$(PY) -m stereo_lightning.pipelines.keypoint_curve --bench-out benchmarks.json

clean: ## remove caches (keeps .venv, datasets/, runs/ and reports/)
	rm -rf .pytest_cache .ruff_cache lightning_logs
	find . -name __pycache__ -type d -prune -not -path './.venv/*' -exec rm -rf {} +

clean-runs: ## delete every training run under runs/ (checkpoints included): needs CONFIRM=1
	@test "$(CONFIRM)" = 1 || { echo "clean-runs: deletes runs/ and every checkpoint in it; run make clean-runs CONFIRM=1" >&2; exit 2; }
	rm -rf runs
