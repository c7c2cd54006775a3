name: office
description: >
  An office floor of 20 x 15 m: a ring corridor 1.8 m wide round two central labs, with
  offices between the corridor and the outer walls. Doors (1 m gaps) open from the corridor
  into the offices and labs; pillars, a bench, a water cooler and boxes stand along the
  corridor walls and desks in the rooms, so that the LiDAR has structure to match while
  the corridor still has long, nearly featureless stretches. The robot drives the loop of
  the corridor, so drift and the revisit at the end can be studied.
floor: {center: [10.0, 7.5], size: [20.0, 15.0]}
obstacles:
  # outer walls
  - {shape: polyline, closed: true, points: [[0, 0], [20, 0], [20, 15], [0, 15]]}
  # corridor's outer side, with doors into the offices
  - {shape: polyline, points: [[0, 3], [6, 3]]}
  - {shape: polyline, points: [[7, 3], [10.5, 3]]}
  - {shape: polyline, points: [[11.5, 3], [15, 3]]}
  - {shape: polyline, points: [[16, 3], [20, 3]]}
  - {shape: polyline, points: [[0, 12], [5, 12]]}
  - {shape: polyline, points: [[6, 12], [9.5, 12]]}
  - {shape: polyline, points: [[10.5, 12], [14.5, 12]]}
  - {shape: polyline, points: [[15.5, 12], [20, 12]]}
  - {shape: polyline, points: [[3, 3], [3, 5]]}
  - {shape: polyline, points: [[3, 6], [3, 9]]}
  - {shape: polyline, points: [[3, 10], [3, 12]]}
  - {shape: polyline, points: [[17, 3], [17, 5]]}
  - {shape: polyline, points: [[17, 6], [17, 9]]}
  - {shape: polyline, points: [[17, 10], [17, 12]]}
  # walls between offices
  - {shape: polyline, points: [[8.5, 0], [8.5, 3]]}
  - {shape: polyline, points: [[13, 0], [13, 3]]}
  - {shape: polyline, points: [[7.5, 12], [7.5, 15]]}
  - {shape: polyline, points: [[12.5, 12], [12.5, 15]]}
  - {shape: polyline, points: [[0, 7.5], [3, 7.5]]}
  - {shape: polyline, points: [[17, 7.5], [20, 7.5]]}
  # the central labs (4.8..15.2 x 4.8..10.2), doors south at x 11.5-12.5 and north at x 7-8
  - {shape: polyline, points: [[11.5, 4.8], [4.8, 4.8], [4.8, 10.2], [7, 10.2]]}
  - {shape: polyline, points: [[8, 10.2], [15.2, 10.2], [15.2, 4.8], [12.5, 4.8]]}
  - {shape: polyline, points: [[10, 4.8], [10, 10.2]]}
  # along the corridor
  - {name: pillar-1, shape: rectangle, center: [8.5, 3.15], size: [0.3, 0.3]}
  - {name: pillar-2, shape: rectangle, center: [13.0, 3.15], size: [0.3, 0.3]}
  - {name: pillar-3, shape: rectangle, center: [7.5, 11.85], size: [0.3, 0.3]}
  - {name: pillar-4, shape: rectangle, center: [12.5, 11.85], size: [0.3, 0.3]}
  - {name: pillar-5, shape: rectangle, center: [10.0, 4.65], size: [0.3, 0.3]}
  - {name: pillar-6, shape: rectangle, center: [10.0, 10.35], size: [0.3, 0.3]}
  - {name: water-cooler, shape: rectangle, center: [16.8, 7.5], size: [0.4, 0.4]}
  - {name: bench, shape: rectangle, center: [3.2, 7.5], size: [0.4, 1.2]}
  - {name: boxes, shape: rectangle, center: [11.0, 11.75], size: [0.6, 0.4], angle_deg: 8}
  - {shape: circle, center: [3.3, 3.3], radius: 0.2, sides: 12}
  # offices
  - {shape: rectangle, center: [4.0, 1.0], size: [1.4, 0.7]}
  - {shape: rectangle, center: [11.0, 1.2], size: [1.2, 0.6]}
  - {shape: rectangle, center: [17.0, 1.0], size: [1.6, 0.7]}
  - {shape: rectangle, center: [19.6, 2.0], size: [0.4, 1.0]}
  - {shape: rectangle, center: [3.5, 13.8], size: [1.4, 0.7]}
  - {shape: rectangle, center: [10.0, 14.0], size: [1.6, 0.7]}
  - {shape: rectangle, center: [16.5, 13.5], size: [1.2, 0.6], angle_deg: 17}
  - {shape: rectangle, center: [1.2, 5.2], size: [1.2, 0.6], angle_deg: 90}
  - {shape: circle, center: [1.5, 10.5], radius: 0.5, sides: 20}
  - {shape: rectangle, center: [18.8, 5.0], size: [1.2, 0.6]}
  - {shape: rectangle, center: [18.5, 10.5], size: [1.0, 1.0], angle_deg: 30}
  # labs
  - {shape: rectangle, center: [7.3, 7.5], size: [2.5, 1.0]}
  - {shape: rectangle, center: [12.7, 7.5], size: [2.5, 1.0]}
  - {shape: rectangle, center: [5.2, 7.5], size: [0.4, 2.0]}
  - {shape: rectangle, center: [14.8, 6.5], size: [0.4, 2.0]}
