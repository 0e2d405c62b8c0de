# Every user-facing job is a target here; `make help` lists them.
SHELL := /bin/bash
PY := .venv/bin/python
DATASET ?= sphere-small
OUT ?= datasets/$(DATASET)
BLENDER ?= blender
PYTEST_ARGS ?=
# Test processes: one per core (pytest-xdist); whole files stay on one process, so a
# module's fixtures are built once. PYTEST_WORKERS=0 runs everything in this process.
PYTEST_WORKERS ?= auto
WORKERS ?= 1
ARCH ?= yolo
VARIANT ?= transfer-train
DATA ?= datasets/cnn-12-20-bg-rot-boom-small
# The training recipe (configs/train/model/<ARCH or VARIANT>.yaml unless given); the run is
# named after the model and the data folder (runs/<model>-<dataset>/).
CONFIG ?=
CNN_CKPT ?=
TRAIN_ARGS ?=
SVR_ARGS ?=
DEMO_ARGS ?=
CKPTS ?=
SPLIT ?= test
PREDICTIONS ?=
REPORT ?= reports/evaluate
RENDER_ARGS ?=
SCALE ?= medium
SEED ?=
POSE ?=
KEYPOINTS ?=
GAP_ARGS ?=
KEYPOINTS_ARGS ?=
RECTIFICATION_ARGS ?=
CONFIRM ?=
TB_PORT ?= 6006
TB_HOST ?= localhost

.DEFAULT_GOAL := help
.PHONY: help setup test clean-runs test-slow test-slurm test-hostile lint blender-deps render preview train-cnn train-rnn train-svr tensorboard compare evaluate robustness rectification-cost icp-bias-sources bench demo demo-seeds reproduce fit-rig thesis-reading svr-gap gap keypoints keypoint-curve curve clean

help: ## list the targets
	@grep -hE '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | \
	  awk 'BEGIN {FS = ":.*?## "}; {printf "  make %-14s %s\n", $$1, $$2}'
	@echo "Extra arguments, passed through as they are: RENDER_ARGS (render), TRAIN_ARGS"
	@echo "  (train-cnn, train-rnn), SVR_ARGS (train-svr), ROBUSTNESS_ARGS (robustness),"
	@echo "  DEMO_ARGS (demo), GAP_ARGS (gap), KEYPOINTS_ARGS (keypoints), PYTEST_ARGS (test)."
	@echo "  PYTEST_WORKERS (test): test processes, auto = one per core, 0 = none."

setup: ## create .venv with the pinned set and the Debian libraries bpy needs (idempotent)
	@bash scripts/setup.sh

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
	@config=$${CONFIG:-configs/train/model/$(ARCH).yaml}; \
	  test -f "$$config" || { echo "train-cnn: no $$config; ARCH names a recipe in configs/train/model/ (or pass CONFIG=path)" >&2; exit 2; }; \
	  test -f "$(DATA)/dataset.json" || { echo "train-cnn: $(DATA) holds no dataset; render it first (make render DATASET=…)" >&2; exit 2; }; \
	  set -x; $(PY) -m stereo_lightning fit --config "$$config" --data.init_args.root $(DATA) $(TRAIN_ARGS)

train-rnn: setup ## train a CNN-LSTM: VARIANT=transfer-train|transfer-static|full-train (transfer-*-from-medium for 12–50 m) CNN_CKPT=… DATA=datasets/rnn-12-50
	@config=$${CONFIG:-configs/train/model/$(VARIANT).yaml}; \
	  test -f "$$config" || { echo "train-rnn: no $$config; VARIANT names a recipe in configs/train/model/ (or pass CONFIG=path)" >&2; exit 2; }; \
	  test -f "$(DATA)/dataset.json" || { echo "train-rnn: $(DATA) holds no dataset; render it first (make render DATASET=…)" >&2; exit 2; }; \
	  set -x; $(PY) -m stereo_lightning fit --config "$$config" --data.init_args.root $(DATA) \
	  $(if $(CNN_CKPT),--model.init_args.cnn_checkpoint $(CNN_CKPT)) $(TRAIN_ARGS)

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

# The drifted render of the medium set's test poses (configs/render/…-calibration-test.yaml),
# beside that set itself unless DATA=… is given.
DRIFTED ?= datasets/cnn-12-20-bg-rot-boom-medium-calibration-test
rectification-cost: DATA = datasets/cnn-12-20-bg-rot-boom-medium
rectification-cost: setup ## what rectifying a drifted pair costs SGBM + ICP: DATA's first LIMIT test pairs beside DRIFTED, a drifted render of their poses
	$(PY) -m stereo_lightning.classical.rectification_cost --data $(DATA) --drifted $(DRIFTED) \
	  $(if $(LIMIT),--limit $(LIMIT)) $(RECTIFICATION_ARGS)

BIAS_SETS = cnn-12-20-bg-rot-boom-medium-640-depth cnn-12-20-bg-rot-boom-medium-640-depth-nospecular
icp-bias-sources: setup ## where SGBM + ICP's bias comes from: ICP from the true pose on 40 pairs' sensed and depth-pass clouds, with and without the specular highlight (renders them first)
	@for set in $(BIAS_SETS); do \
	  $(MAKE) --no-print-directory render DATASET=$$set RENDER_ARGS="--shard 0/125" || exit 1; \
	  echo "$$set:"; $(PY) scripts/icp_bias_sources.py --data datasets/$$set --split all --pairs 40 || exit 1; \
	done

# The whole-split network where make keypoints KEYPOINTS_ARGS="--train-fraction 1" trained
# it, else the default run's 813-pair one; with its own validation and test predictions,
# the trust bound the hybrid is scored with.
ifneq ($(wildcard runs/keypoints/keypoint-train1.0000/run/checkpoints/best_*.ckpt),)
KEYPOINT_CHECKPOINT = $(firstword $(wildcard runs/keypoints/keypoint-train1.0000/run/checkpoints/best_*.ckpt))
KEYPOINT_PREDICTIONS = $(wildcard reports/keypoints/train1/predictions/keypoint-train1.0000.parquet)
else
KEYPOINT_CHECKPOINT = $(firstword $(wildcard runs/keypoints/keypoint-train0.2500/run/checkpoints/best_*.ckpt))
KEYPOINT_PREDICTIONS = $(wildcard reports/keypoints/train0.25/predictions/keypoint-train0.2500.parquet)
endif

bench: setup ## every benchmark: figures into benchmarks.json, their table into BENCHMARKS.md
	$(PY) scripts/bench_render.py --out benchmarks.json
	$(PY) scripts/bench_training.py --out benchmarks.json
	# The latency targets are for an idle machine: OpenMP's default (active) wait, not the
	# script's passive default for shared cores.
	OMP_WAIT_POLICY=ACTIVE $(PY) scripts/bench_latency.py --out benchmarks.json
	$(MAKE) render DATASET=cnn-12-20-bg-rot-small
	$(MAKE) render DATASET=cnn-12-20-bg-rot-boom-small
	$(PY) scripts/bench_classical.py --data datasets/cnn-12-20-bg-rot-small \
	  datasets/cnn-12-20-bg-rot-boom-small --pairs 20 --out benchmarks.json
	# The live hybrid needs a trained key-point network (its start decides ICP's work):
	# make keypoints trains one on the medium set.
	$(if $(KEYPOINT_CHECKPOINT),\
	  $(PY) scripts/bench_classical.py --data datasets/cnn-12-20-bg-rot-boom-medium --pairs 40 \
	    --hybrid --keypoint-checkpoint $(KEYPOINT_CHECKPOINT) \
	    $(if $(KEYPOINT_PREDICTIONS),--trust-from $(KEYPOINT_PREDICTIONS)) --out benchmarks.json,\
	  @echo "bench: skipping the live hybrid: run make keypoints first")
	$(PY) scripts/bench_svr.py --out benchmarks.json
	$(if $(wildcard datasets/cnn-12-20-bg-rot-boom-medium/dataset.json),\
	  $(PY) scripts/bench_precision_accuracy.py --seeds 0 1 --out benchmarks.json,\
	  @echo "bench: skipping the bf16 accuracy check: run make reproduce first (it renders its data)")
	$(if $(wildcard runs/reproduce/yolo-mirror/run/fit.done),\
	  $(PY) scripts/bench_robustness.py --out benchmarks.json,\
	  @echo "bench: skipping the robustness timing: run make reproduce first (its CNN is timed)")
	$(PY) scripts/benchmarks_table.py benchmarks.json BENCHMARKS.md
	$(PY) scripts/results_table.py

.PHONY: docs
docs: setup ## regenerate the README's results table, BENCHMARKS.md and docs/reference/ from benchmarks.json and the code
	$(PY) scripts/results_table.py
	$(PY) scripts/benchmarks_table.py benchmarks.json BENCHMARKS.md
	$(PY) scripts/reference_docs.py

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

keypoint-curve: setup ## the key-point model's learning curve from the sizes make keypoints trained (reports/keypoints/curve.md)
	$(PY) -m stereo_lightning.pipelines.keypoint_curve --bench-out benchmarks.json

clean: ## remove caches (keeps .venv, datasets/, runs/ and reports/)
	rm -rf .pytest_cache .ruff_cache lightning_logs
	find . -name __pycache__ -type d -prune -not -path './.venv/*' -exec rm -rf {} +

clean-runs: ## delete every training run under runs/ (checkpoints included): needs CONFIRM=1
	@test "$(CONFIRM)" = 1 || { echo "clean-runs: deletes runs/ and every checkpoint in it; run make clean-runs CONFIRM=1" >&2; exit 2; }
	rm -rf runs
