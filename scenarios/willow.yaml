name: willow
description: The real Willow Garage office map (shared data folder), goal unknown - explore.
map:
  kind: file
  data_file: ros-maps/willow-garage/willow-2010-02-18-0.10.yaml
  start: [19.25, 30.55]
team:
  n_robots: 5
  radius: 0.15
  spacing: 0.7
lidar:
  max_range: 6.0
  beams: 180
  every_steps: 3
mapping:
  every_steps: 3
exploration:
  # plan for the body the local controllers protect (radius + 0.03 m) plus half a cell of
  # inflation discretisation: paths hugging walls at the bare radius jam the convoy
  inflation_margin: 0.08
  mode: goal-unknown
chain:
  trigger: entered
  entered_distance: 2.0
  theta_view: 2.0
  d_robot: 6.0
sim:
  max_time: 300.0
output:
  frame_every_steps: 15
