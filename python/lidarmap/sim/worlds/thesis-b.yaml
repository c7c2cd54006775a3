name: thesis-b
description: >
  The thesis's test bed for scenario B (ch. 6.2, Table 3): the 2000 x 920 mm table top with
  five 470 x 20 mm boards around the robot, which turns in place at the table's centre.
  The world frame is the robot's start frame (LiDAR at the origin looking along +x). Each
  board's near face is placed so that the distance from the sensor to its midpoint is the
  hand-measured value: A 972, B 380, C 470, D 520, E 982 mm. A and E stand across the
  table near its ends, B, C and D along its sides. No walls: the LiDAR sees only the boards.
floor: {center: [0.0, 0.0], size: [2.0, 0.92]}
obstacles:
  # near face x = 0.96 m; midpoint (0.96, -0.1522629): 0.972 m
  - {name: A, shape: rectangle, center: [0.97, -0.1522629], size: [0.47, 0.02], angle_deg: 90}
  # near face y = 0.38 m; midpoint (0, 0.38): 0.380 m
  - {name: B, shape: rectangle, center: [0.0, 0.39], size: [0.47, 0.02]}
  # near face y = -0.30 m; midpoint (0.3618011, -0.30): 0.470 m
  - {name: C, shape: rectangle, center: [0.3618011, -0.31], size: [0.47, 0.02]}
  # near face y = -0.32 m; midpoint (-0.4098780, -0.32): 0.520 m
  - {name: D, shape: rectangle, center: [-0.4098780, -0.33], size: [0.47, 0.02]}
  # near face x = -0.97 m; midpoint (-0.97, 0.1530490): 0.982 m
  - {name: E, shape: rectangle, center: [-0.98, 0.1530490], size: [0.47, 0.02], angle_deg: 90}
