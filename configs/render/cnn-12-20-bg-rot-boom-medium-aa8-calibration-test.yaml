# The drifted test render (cnn-12-20-bg-rot-boom-medium-calibration-test.yaml) with Workbench's
# 8-sample anti-aliasing on top of the 2×2 supersampling, beside its clean twin
# (cnn-12-20-bg-rot-boom-medium-aa8-test.yaml): does SGBM + ICP told the true rig still lose
# half its precision when the views alias less? `make rectification-cost` on the two
# (docs/robustness.md "What rectification costs"). A fifth of the pairs is enough:
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-aa8-calibration-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-aa8-calibration-test --shard 0/5
extends: cnn-12-20-bg-rot-boom-medium-calibration-test.yaml
name: cnn-12-20-bg-rot-boom-medium-aa8-calibration-test
render: {workbench_aa: '8'}
