# Domain randomisation for the stereo key points (make keypoints --train-degradations): what
# broke the network trained at one exposure in make robustness (docs/robustness.md): half the
# light, a display gamma of 1.25, 8 px of blur, 16 DN of read noise. Each step is drawn per
# training pair and applied with its probability (about one pair in five stays clean); the
# ranges reach the sweeps' first to middle levels and leave the severe ones for testing.
# Beside configs/degrade/randomise.yaml (the CNNs'), this one draws the gamma too, and
# brightens as well as darkens.
# python -m stereo_lightning.pipelines.keypoints --train-degradations configs/degrade/randomise-photometric.yaml
degradations:
  - {kind: exposure, gain: [0.12, 1.5], gamma: [0.8, 1.6], probability: 0.5}
  - {kind: motion_blur, length_px: [1, 6], angle_deg: [0, 180], probability: 0.3}
  - {kind: sensor_noise, full_well_e: 10000, read_sigma_dn: [1, 12], probability: 0.5}
  - {kind: jpeg, quality: [30, 95], probability: 0.3}
