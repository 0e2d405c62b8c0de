# The reproduction's test poses (cnn-12-20-bg-rot-boom-medium.yaml: same seed, count and splits)
# rendered with Workbench's 8-sample anti-aliasing on top of the 2×2 supersampling: the clean
# twin of cnn-12-20-bg-rot-boom-medium-aa8-calibration-test.yaml.
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-aa8-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-aa8-test --shard 0/5
extends: cnn-12-20-bg-rot-boom-medium.yaml
name: cnn-12-20-bg-rot-boom-medium-aa8-test
render: {only_split: test, workbench_aa: '8'}
