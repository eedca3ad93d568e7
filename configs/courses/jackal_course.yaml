# The default course, modelled on Fig. 3 of the VAGN paper: a U-shaped ~20 m course (3 m wide
# corridors) with two grass and two cement stretches and small orange (hostile) and blue
# (nonhostile) bins, so that all six contexts exist. Along the route:
#   GO → GH → CO → CH → CO (the turn) → CN → GN → GO → CO (goal)
# Hostile and nonhostile bins are geometrically identical: only their colour differs.
format_version: 1
name: jackal_course
description: U-shaped course after Fig. 3 of the VAGN paper (six contexts)
bounds: [0.0, 0.0, 20.0, 6.0]        # x_min, y_min, x_max, y_max (m, map frame)
wall_height_m: 1.0
walls:                               # polylines
  - [[0.0, 0.0], [20.0, 0.0], [20.0, 6.0], [0.0, 6.0], [0.0, 0.0]]
  - [[0.0, 3.0], [16.5, 3.0]]        # the divider between the two legs
terrain:
  default: grass
  regions:                           # later regions win where they overlap
    - terrain: cement                # the first cement stretch: bottom leg, turn, top leg start
      polygon: [[8.6, 0.0], [20.0, 0.0], [20.0, 6.0], [11.0, 6.0], [11.0, 3.0], [8.6, 3.0]]
    - terrain: cement                # the second cement stretch, up to the goal
      polygon: [[0.0, 3.0], [5.0, 3.0], [5.0, 6.0], [0.0, 6.0]]
obstacles:                           # bins (radius 0.2 m, height 0.5 m) in gentle slaloms
  - {x: 4.5, y: 1.65, radius_m: 0.2, height_m: 0.5, class: hostile}
  - {x: 7.1, y: 1.35, radius_m: 0.2, height_m: 0.5, class: hostile}
  - {x: 11.0, y: 1.65, radius_m: 0.2, height_m: 0.5, class: hostile}
  - {x: 13.8, y: 1.35, radius_m: 0.2, height_m: 0.5, class: hostile}
  - {x: 15.3, y: 4.35, radius_m: 0.2, height_m: 0.5, class: nonhostile}
  - {x: 12.5, y: 4.65, radius_m: 0.2, height_m: 0.5, class: nonhostile}
  - {x: 10.0, y: 4.35, radius_m: 0.2, height_m: 0.5, class: nonhostile}
  - {x: 7.4, y: 4.65, radius_m: 0.2, height_m: 0.5, class: nonhostile}
contexts:
  names: [GO, CO, GH, GN, CH, CN]
  open: {grass: GO, cement: CO}      # open ground takes its terrain's open context
  regions:                           # near bins: about 1 m before the first to 1 m after the last,
                                     # or on to the terrain's change when that is nearer than
                                     # 1 m more: a sliver between them would be a context no
                                     # camera sees (its nearest ground is 0.67 m ahead)
    - {context: GH, polygon: [[3.5, 0.0], [8.6, 0.0], [8.6, 3.0], [3.5, 3.0]]}
    - {context: CH, polygon: [[10.0, 0.0], [14.8, 0.0], [14.8, 3.0], [10.0, 3.0]]}
    - {context: CN, polygon: [[11.0, 3.0], [16.3, 3.0], [16.3, 6.0], [11.0, 6.0]]}
    - {context: GN, polygon: [[6.4, 3.0], [11.0, 3.0], [11.0, 6.0], [6.4, 6.0]]}
start: [1.5, 1.5, 0.0]               # x, y, yaw
goal: [1.5, 4.5]
