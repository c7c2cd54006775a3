name: thesis-b
description: >
  Thesis scenario B: the robot stands still for 2 s (Fig. 25), turns once in place about its
  origin with command 3 (left) held for one nominal turn, 2 pi / 6.516 rad/s = 0.964 s
  (Figs. 26-27), then stands still again. The LiDAR is limited to 1 m in software.
world: thesis-b
start: [0.0, 0.0, 0.0]
params:
  lidar: {range_limit: 1.0, scan_rate: 8.0}
reference:
  source: thesis Table 3 (hand-measured distances, sensor to the middle of each board)
  distances: {A: 0.972, B: 0.380, C: 0.470, D: 0.520, E: 0.982}
plan:
  type: commands
  steps:
    - {duration: 2.0, command: 0}
    - {duration: 0.9642857, command: 3}
    - {duration: 2.0, command: 0}
