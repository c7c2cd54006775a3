name: cluttered-room
description: >
  A cluttered room of 8 x 6 m: a central table with four chairs, a pillar and a box in the
  middle; shelves, a sofa, a cabinet, a desk, a round table, boxes, a plant and a bin along
  the walls. Many small, differently shaped obstacles, seen from many sides as the robot
  drives twice round the central group.
floor: {center: [4.0, 3.0], size: [8.0, 6.0]}
obstacles:
  - {shape: polyline, closed: true, points: [[0, 0], [8, 0], [8, 6], [0, 6]]}
  # the central group
  - {name: table, shape: rectangle, center: [4.0, 3.0], size: [2.0, 1.0]}
  - {name: chair-1, shape: rectangle, center: [3.3, 2.2], size: [0.45, 0.45], angle_deg: 10}
  - {name: chair-2, shape: rectangle, center: [4.7, 2.2], size: [0.45, 0.45], angle_deg: -8}
  - {name: chair-3, shape: rectangle, center: [3.3, 3.8], size: [0.45, 0.45], angle_deg: 5}
  - {name: chair-4, shape: rectangle, center: [4.7, 3.8], size: [0.45, 0.45], angle_deg: -15}
  - {shape: circle, center: [2.4, 3.0], radius: 0.15, sides: 12}
  - {name: box, shape: rectangle, center: [5.6, 2.6], size: [0.4, 0.4], angle_deg: 23}
  # along the walls
  - {name: shelf, shape: rectangle, center: [2.5, 5.75], size: [2.0, 0.4]}
  - {name: sofa, shape: rectangle, center: [6.6, 5.6], size: [1.6, 0.7]}
  - {name: cabinet, shape: rectangle, center: [0.3, 3.0], size: [0.5, 1.2]}
  - {name: boxes, shape: rectangle, center: [7.6, 2.0], size: [0.6, 0.6], angle_deg: 12}
  - {name: desk, shape: rectangle, center: [4.5, 0.35], size: [1.4, 0.6]}
  - {shape: circle, center: [0.6, 0.6], radius: 0.35, sides: 20}
  - {shape: circle, center: [7.5, 0.5], radius: 0.2, sides: 12}
  - {shape: circle, center: [7.6, 3.6], radius: 0.15, sides: 10}
