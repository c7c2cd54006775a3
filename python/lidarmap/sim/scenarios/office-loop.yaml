name: office-loop
description: >
  Once round the office's ring corridor (about 42 m at 0.35 m/s) and on past the start,
  so the end of the run revisits its beginning. The LiDAR has its full 10 m range.
world: office
start: [6.0, 3.9, 0.0]
plan:
  type: waypoints
  points: [[16.1, 3.9], [16.1, 11.1], [3.9, 11.1], [3.9, 3.9], [9.0, 3.9]]
  speed: 0.35
  lookahead: 0.5
  max_turn_rate: 1.5
  control_rate: 10
  hold_start: 1.0
  hold_end: 1.0
