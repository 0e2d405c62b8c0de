# Chapter II: a pure red sphere on the 4 m grid of thesis 2.2.1, no boom, no ground.
# The thesis gives neither the sphere's size nor the camera's field of view, but says that "a
# smaller sphere size would allow a wider variety of y and z values at low x": its sphere was
# large. A 4 m sphere with a 63 deg horizontal field (16:9) puts 230 points on the grid (the
# thesis: 229); the full SVR grid then picks the thesis's winner family (RBF, PCA 0.5) and
# scores R^2 0.94, where a 1 m sphere at 52.5 deg (233 points) scored 0.30 with its images
# too small for HOG neighbours to overlap (docs/thesis.md §9). count must equal the grid size.
name: sphere
seed: 2022
kind: sphere_grid
count: 230
camera: {hfov_deg: 63.0, resolution: [640, 360], baseline_m: 2.0}
sampling:
  sphere_grid: {x_start_m: 20.0, x_stop_m: 44.0, step_m: 4.0}
splits: {train: 184, holdout: 23, test: 23}  # 10 % test, 10 % held out (over-fit rule), rest train
scene:
  subject: sphere
  sphere_radius_m: 4.0
  sphere_color: [1.0, 0.0, 0.0]
  boom: false
  ground: {enabled: false}
render: {engine: workbench}
