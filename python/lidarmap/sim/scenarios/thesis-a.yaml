name: thesis-a
description: >
  Thesis scenario A: the robot stands still for 2 s (the "standing still" map of Fig. 21),
  then drives forward with command 1 until it has passed board C (Figs. 22-23), then stops.
  The LiDAR is limited to 1 m in software, as on the thesis's ESP32.
world: thesis-a
start: [0.0, 0.0, 0.0]
params:
  lidar: {range_limit: 1.0, scan_rate: 8.0}
reference:
  source: thesis Table 2 (hand-measured distances, sensor to the middle of each board)
  distances: {A: 0.380, B: 0.627, C: 0.802}
plan:
  type: commands
  steps:
    - {duration: 2.0, command: 0}
    - {duration: 2.3, command: 1}   # 0.44 m/s x 2.3 s: about 1.0 m, past the end of board C
    - {duration: 1.5, command: 0}
