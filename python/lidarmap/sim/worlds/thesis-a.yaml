name: thesis-a
description: >
  The thesis's test bed for scenario A (ch. 6.1, Table 2): a 2000 x 920 mm table top with
  three 470 x 20 mm styrofoam boards standing on it. The world frame is the robot's start
  frame: the LiDAR at the origin looking along +x, the robot driving forward between the
  boards. The boards run along the path; each near face is placed so that the distance from
  the start sensor position to its midpoint is the hand-measured value: A 380, B 627,
  C 802 mm. The table has no walls: its top lies below the scan plane and the LiDAR sees
  only the boards (beyond the table there is nothing within the X4's range).
floor: {center: [0.6, 0.0], size: [2.0, 0.92]}
obstacles:
  # near face y = 0.30 m; midpoint (0.2332381, 0.30): 0.380 m from the origin
  - {name: A, shape: rectangle, center: [0.2332381, 0.31], size: [0.47, 0.02]}
  # near face y = -0.25 m; midpoint (0.5750035, -0.25): 0.627 m
  - {name: B, shape: rectangle, center: [0.5750035, -0.26], size: [0.47, 0.02]}
  # near face y = 0.28 m; midpoint (0.7515344, 0.28): 0.802 m
  - {name: C, shape: rectangle, center: [0.7515344, 0.29], size: [0.47, 0.02]}
