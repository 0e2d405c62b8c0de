# The sphere set with a 2 m sphere instead of 4 m: the sphere-size row of make svr-gap. A smaller
# sphere is wholly in view at 322 grid points at 63°; count 230 keeps the sample count, a seeded
# subset of them.
extends: sphere.yaml
name: sphere-r2
scene: {sphere_radius_m: 2.0}
