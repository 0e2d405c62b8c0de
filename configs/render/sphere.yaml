# Chapter II: a pure red sphere on the 4 m grid of thesis 2.2.1, no boom, no ground.
# The thesis camera's field of view is not given; at 90 deg the grid would hold 1,001 points. A
# 52.5 deg horizontal field (16:9) gives 233 grid points, the nearest to the thesis's 229
# (224 below 52.3 deg); count must equal the grid size to use all of it.
name: sphere
seed: 2022
kind: sphere_grid
count: 233
camera: {hfov_deg: 52.5, resolution: [640, 360], baseline_m: 2.0}
sampling:
  sphere_grid: {x_start_m: 20.0, x_stop_m: 44.0, step_m: 4.0}
splits: {train: 187, holdout: 23, test: 23}  # 10 % test, 10 % held out (over-fit rule), rest train
scene:
  subject: sphere
  sphere_radius_m: 1.0
  sphere_color: [1.0, 0.0, 0.0]
  boom: false
  ground: {enabled: false}
render: {engine: workbench}
