# A second course with a different layout and context order, for generalisation: an L-shaped
# course (3 m wide corridors) that starts on cement and turns left. Along the route:
#   CO → CN → GO → GH → GO (the corner) → CO → CH → GN → GO (goal)
format_version: 1
name: l_course
description: L-shaped course, a different layout and context order (six contexts)
bounds: [0.0, 0.0, 14.0, 16.0]
wall_height_m: 1.0
walls:
  - [[0.0, 0.0], [14.0, 0.0], [14.0, 16.0], [11.0, 16.0], [11.0, 3.0], [0.0, 3.0], [0.0, 0.0]]
terrain:
  default: grass
  regions:
    - terrain: cement
      polygon: [[0.0, 0.0], [7.0, 0.0], [7.0, 3.0], [0.0, 3.0]]
    - terrain: cement
      polygon: [[11.0, 6.0], [14.0, 6.0], [14.0, 10.3], [11.0, 10.3]]
obstacles:
  - {x: 3.6, y: 1.35, radius_m: 0.2, height_m: 0.5, class: nonhostile}
  - {x: 5.8, y: 1.65, radius_m: 0.2, height_m: 0.5, class: nonhostile}
  - {x: 8.8, y: 1.65, radius_m: 0.2, height_m: 0.5, class: hostile}
  - {x: 10.8, y: 1.35, radius_m: 0.2, height_m: 0.5, class: hostile}
  - {x: 12.65, y: 7.7, radius_m: 0.2, height_m: 0.5, class: hostile}
  - {x: 12.35, y: 9.5, radius_m: 0.2, height_m: 0.5, class: hostile}
  - {x: 12.35, y: 11.5, radius_m: 0.2, height_m: 0.5, class: nonhostile}
  - {x: 12.65, y: 13.3, radius_m: 0.2, height_m: 0.5, class: nonhostile}
contexts:
  names: [GO, CO, GH, GN, CH, CN]
  open: {grass: GO, cement: CO}
  regions:                           # as jackal_course's: on to a terrain change less than 1 m on
    - {context: CN, polygon: [[2.6, 0.0], [7.0, 0.0], [7.0, 3.0], [2.6, 3.0]]}
    - {context: GH, polygon: [[7.8, 0.0], [11.8, 0.0], [11.8, 3.0], [7.8, 3.0]]}
    - {context: CH, polygon: [[11.0, 6.7], [14.0, 6.7], [14.0, 10.3], [11.0, 10.3]]}
    - {context: GN, polygon: [[11.0, 10.3], [14.0, 10.3], [14.0, 14.3], [11.0, 14.3]]}
start: [1.5, 1.5, 0.0]
goal: [12.5, 15.0]
