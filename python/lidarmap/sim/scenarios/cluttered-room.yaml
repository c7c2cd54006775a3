name: cluttered-room
description: >
  Twice round the central table of the cluttered room (about 37 m at 0.3 m/s), so every
  obstacle is seen again on the second lap. The LiDAR has its full 10 m range.
world: cluttered-room
start: [1.2, 1.2, 0.0]
plan:
  type: waypoints
  points: [[6.8, 1.2], [6.8, 4.8], [1.2, 4.8], [1.2, 1.2]]
  laps: 2
  speed: 0.3
  lookahead: 0.5
  max_turn_rate: 1.5
  control_rate: 10
  hold_start: 1.0
  hold_end: 1.0
