# Renderer hold-out: the test split of cnn-12-20-bg-rot-boom-medium (the same seed, count and
# splits, so the same 500 poses), rendered with Cycles instead of Workbench. Models trained on
# the Workbench renders are scored on it: the cheapest sim-to-sim gap this machine can measure.
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-cycles-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-cycles-test --workers 2
extends: cnn-12-20-bg-rot-boom-medium.yaml
name: cnn-12-20-bg-rot-boom-medium-cycles-test
render: {engine: cycles, cycles_samples: 16, only_split: test}
