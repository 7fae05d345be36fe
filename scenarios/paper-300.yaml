name: paper-300
description: The paper's 300x300 map with 25% obstacles (30 x 30 m), 5 robots, goal known.
map:
  kind: paper-300
  seed: 0
team:
  n_robots: 5
  radius: 0.15
  spacing: 0.7
lidar:
  max_range: 5.0
  beams: 180
  every_steps: 2
mapping:
  every_steps: 2
exploration:
  # plan for the body the local controllers protect (radius + 0.03 m) plus half a cell of
  # inflation discretisation: paths hugging walls at the bare radius jam the convoy
  inflation_margin: 0.08
  mode: goal-known
chain:
  trigger: entered
  entered_distance: 1.5
  theta_view: 2.0
  d_robot: 5.0
sim:
  max_time: 240.0
output:
  frame_every_steps: 10
