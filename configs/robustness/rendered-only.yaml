# One exposure level only (half the light), for a run whose question is the re-renders
# (RENDERED: a drifted rig told the true one, another engine): every model and SGBM + ICP on
# the clean set, on each re-render and at this level. make robustness …
# ROBUSTNESS_ARGS="--sweeps configs/robustness/rendered-only.yaml". The level is sweeps.yaml's
# first, so the row compares.
sweeps:
  exposure:
    parameter: gain                # linear light × gain: low light
    unit: "×"
    none: 1.0
    values: [0.5]
