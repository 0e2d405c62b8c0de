# Calibration error, rendered: the 500 test poses of cnn-12-20-bg-rot-boom-medium (the same
# seed, count and splits) seen by a rig whose right camera has drifted. Per sequence, uniform
# within ±0.3° of yaw and pitch, ±0.5° of roll and ±2 % of baseline (stereo_lightning/studio/
# rig_error.py; each pair's values are in the manifest, the rule in the card). At the 70° rig's
# f = 228.5 px a 0.3° yaw moves the disparity by 1.2 px, about 5 % of the depth at 20 m (22.9
# px of disparity there). `make robustness` (its calibration section) scores SGBM + ICP told
# the nominal rig and the true one, and the reproduction's CNN, on it.
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-calibration-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-calibration-test --workers 2
extends: cnn-12-20-bg-rot-boom-medium.yaml
name: cnn-12-20-bg-rot-boom-medium-calibration-test
camera: {right_error: {per_sequence: {roll_deg: 0.5, pitch_deg: 0.3, yaw_deg: 0.3, baseline_scale: 0.02}}}
render: {only_split: test}
