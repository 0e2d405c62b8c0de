# The sphere set through the fitted rig of the pair and sequence sets (70°, docs/thesis.md §1)
# instead of its own 63°: the field-of-view row of make svr-gap. The same grid rules fit 314
# positions in view there; count 230 keeps the sample count, a seeded subset of them.
extends: sphere.yaml
name: sphere-hfov70
camera: {hfov_deg: 70.0}
