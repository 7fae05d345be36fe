name: paper-150-dynamic
description: The paper's Fig. 8 setting - 150x150 grid with 45% obstacles at 0.2 m/cell (30 x 30 m), three moving discs.
map:
  kind: paper-150
  seed: 1
  resolution: 0.2
team:
  n_robots: 5
  radius: 0.15
  spacing: 0.7
  v_max: 0.6
lidar:
  max_range: 5.0
  beams: 180
  every_steps: 3
mapping:
  every_steps: 3
dynamic:
  count: 3
  radius: 0.2
  speed: 0.3
exploration:
  # plan with the clearance the map was generated for (0.2 m, one cell): at the bare radius
  # (under a cell) paths run along walls in cells the robots cannot stand in
  inflation_margin: 0.05
  mode: goal-known
control:
  every_steps: 2
  detect_every: 4
  clearance: 0.03
chain:
  trigger: entered
  entered_distance: 1.5
  theta_view: 2.0
  d_robot: 5.0
  # the known map at 0.2 m/cell can miss a wall corner the link grazes; keep most of a cell
  los_margin: 0.15
sim:
  max_time: 240.0
output:
  frame_every_steps: 8
