# What `make robustness` sweeps: per degradation, one parameter over levels from mild to
# clearly severe (the clean images are level 0, placed on the plot's axis at `none`). `fixed`
# holds the degradation's other parameters; a value may be [low, high], drawn per sample. A
# second sweep of one degradation gets its own name and says its `kind`.
# Units and meanings: stereo_lightning/studio/degrade.py and docs/reference/data-format.md.
sweeps:
  sensor_noise:
    parameter: read_sigma_dn       # Gaussian read noise, 8-bit steps (1 DN = 1/255 of white)
    unit: DN
    none: 0
    values: [2, 4, 8, 16, 32]
    fixed: {full_well_e: 10000}    # shot noise of a 10,000-electron well beside it
  exposure:
    parameter: gain                # linear light × gain: low light
    unit: "×"
    none: 1.0
    values: [0.5, 0.25, 0.12, 0.06, 0.03]
  gamma:
    kind: exposure
    parameter: gamma               # a display gamma on the encoded values (> 1 darkens)
    unit: ""
    none: 1.0
    values: [1.25, 1.5, 2.0, 2.5, 3.0]
  motion_blur:
    parameter: length_px           # a line kernel this long, in a random direction per pair
    unit: px
    none: 0
    values: [2, 4, 8, 12, 16]
    fixed: {angle_deg: [0, 180]}
  haze:
    parameter: beta_per_m          # attenuation: e^(−βd) of the light at depth d survives
    unit: 1/m
    none: 0
    values: [0.01, 0.02, 0.04, 0.08, 0.16]
  jpeg:
    parameter: quality
    unit: ""
    none: 100
    values: [80, 60, 40, 20, 5]
  lens_distortion:
    parameter: k1                  # Brown–Conrady radial term (barrel when negative)
    unit: ""
    none: 0
    # Barrel distortion folds back before the corners of a 90° image beyond k1 ≈ −0.11
    # (the degrade command refuses such values).
    values: [-0.02, -0.04, -0.06, -0.08, -0.1]
