# The two exposure sweeps of sweeps.yaml alone (low light by gain, a display gamma): the quick
# photometric check of a model whose question is lighting (e.g. trained with Cycles renders),
# to run beside its re-rendered sets: make robustness … ROBUSTNESS_ARGS="--sweeps
# configs/robustness/exposure.yaml". Levels as in sweeps.yaml, so the rows compare.
sweeps:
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
