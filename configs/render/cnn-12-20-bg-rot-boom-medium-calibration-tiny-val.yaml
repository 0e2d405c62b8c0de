# The validation render of cnn-12-20-bg-rot-boom-medium-calibration-val.yaml with a twentieth of
# its drift (±0.025° roll, ±0.015° pitch and yaw, ±0.1 % baseline): at f = 228.5 px a 0.015°
# turn moves a pixel by 0.06 px. Whether what rectifying costs SGBM grows with the turn or
# comes with any turn at all (docs/robustness.md, "What rectification costs").
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-calibration-tiny-val.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-calibration-tiny-val --workers 2
extends: cnn-12-20-bg-rot-boom-medium-calibration-val.yaml
name: cnn-12-20-bg-rot-boom-medium-calibration-tiny-val
camera: {right_error: {per_sequence: {roll_deg: 0.025, pitch_deg: 0.015, yaw_deg: 0.015, baseline_scale: 0.001}}}
