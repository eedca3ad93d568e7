# A third course, for held-out checks: an S-shaped course (3 m wide corridors) of three legs
# that turns left, then right, so that it has both turn directions, and starts on grass among
# blue (nonhostile) bins. Along the route:
#   GO → GN → GO (the first turn) → CO → CH → CO (the second turn) → CN → GO → GH (goal)
# The bins stand at other spacings (1.6–2.2 m) and further off the corridors' centre lines
# (0.2–0.35 m) than the other two courses', two in a row on the same hand in places; the last
# stretch ends among orange bins, so GH runs on to the goal.
format_version: 1
name: s_course
description: S-shaped course, left then right turns, bins passed on either hand (six contexts)
bounds: [0.0, 0.0, 13.0, 9.0]
wall_height_m: 1.0
walls:
  - [[0.0, 0.0], [13.0, 0.0], [13.0, 9.0], [0.0, 9.0], [0.0, 0.0]]
  - [[0.0, 3.0], [10.0, 3.0]]        # between the first and second legs
  - [[3.0, 6.0], [13.0, 6.0]]        # between the second and third legs
terrain:
  default: grass
  regions:
    - terrain: cement                # the second half of the first turn, the second leg, the
                                     # second turn and the third leg's start
      polygon: [[0.0, 3.0], [13.0, 3.0], [13.0, 6.0], [6.0, 6.0], [6.0, 9.0], [0.0, 9.0]]
obstacles:                           # bins (radius 0.2 m, height 0.5 m)
  - {x: 3.2, y: 1.75, radius_m: 0.2, height_m: 0.5, class: nonhostile}
  - {x: 4.8, y: 1.25, radius_m: 0.2, height_m: 0.5, class: nonhostile}
  - {x: 6.4, y: 1.25, radius_m: 0.2, height_m: 0.5, class: nonhostile}
  - {x: 8.4, y: 4.15, radius_m: 0.2, height_m: 0.5, class: hostile}
  - {x: 6.2, y: 4.85, radius_m: 0.2, height_m: 0.5, class: hostile}
  - {x: 2.6, y: 7.7, radius_m: 0.2, height_m: 0.5, class: nonhostile}
  - {x: 4.4, y: 7.25, radius_m: 0.2, height_m: 0.5, class: nonhostile}
  - {x: 8.0, y: 7.2, radius_m: 0.2, height_m: 0.5, class: hostile}
  - {x: 10.0, y: 7.8, radius_m: 0.2, height_m: 0.5, class: hostile}
contexts:
  names: [GO, CO, GH, GN, CH, CN]
  open: {grass: GO, cement: CO}
  regions:                           # as jackal_course's: on to a terrain change (or the goal)
                                     # less than 1 m on
    - {context: GN, polygon: [[2.2, 0.0], [7.4, 0.0], [7.4, 3.0], [2.2, 3.0]]}
    - {context: CH, polygon: [[5.2, 3.0], [9.4, 3.0], [9.4, 6.0], [5.2, 6.0]]}
    - {context: CN, polygon: [[0.0, 6.0], [6.0, 6.0], [6.0, 9.0], [0.0, 9.0]]}
    - {context: GH, polygon: [[7.0, 6.0], [13.0, 6.0], [13.0, 9.0], [7.0, 9.0]]}
start: [1.5, 1.5, 0.0]
goal: [11.5, 7.5]
