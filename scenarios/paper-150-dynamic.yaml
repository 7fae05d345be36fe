name: paper-150-dynamic
description: The paper's Fig. 8 setting - 150x150 map with 45% obstacles (15 x 15 m), moving discs.
map:
  kind: paper-150
  seed: 0
team:
  n_robots: 5
  radius: 0.12
  spacing: 0.6
  v_max: 0.5
lidar:
  max_range: 4.0
  beams: 180
  every_steps: 2
mapping:
  every_steps: 2
dynamic:
  count: 3
  radius: 0.15
  speed: 0.25
exploration:
  mode: goal-known
chain:
  trigger: entered
  entered_distance: 1.0
  theta_view: 2.0
  d_robot: 3.5
sim:
  max_time: 180.0
output:
  frame_every_steps: 6
