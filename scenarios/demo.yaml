name: demo
description: Small and fast - 4 robots, 6x6 m block map, one moving disc.
map:
  kind: random
  rows: 60
  cols: 60
  coverage: 0.12
  resolution: 0.1
  seed: 0
team:
  n_robots: 4
  model: unicycle
  radius: 0.12
  v_max: 0.6
  spacing: 0.6
lidar:
  max_range: 3.0
  beams: 120
  noise_std: 0.01
  every_steps: 2
mapping:
  every_steps: 2
dynamic:
  count: 1
  radius: 0.15
  speed: 0.25
exploration:
  mode: goal-known
control:
  local: dwa
  follower: lyapunov
  localisation: ekf
chain:
  trigger: entered
  entered_distance: 0.8
  theta_view: 2.0
  d_robot: 2.5
sim:
  dt: 0.1
  max_time: 60.0
  seed: 0
output:
  frame_every_steps: 4
  max_frames: 90
