# A pallet rack, 2.7 m long, 1.0 m deep, 1.8 m high, in its own frame (centre of the footprint at
# the origin, long side along x): two end frames and three shelf boards touching them. An obstacle
# file (only `obstacles`): scenarios place copies of it with `{include: rack.yaml, position, yaw}`.
name: rack
obstacles:
  - {name: frame_left,  a: [0.05, 0.5, 0.9],  eps: [0.1, 0.1], position: [-1.3, 0.0, 0.9]}
  - {name: frame_right, a: [0.05, 0.5, 0.9],  eps: [0.1, 0.1], position: [1.3, 0.0, 0.9]}
  - {name: board_low,   a: [1.25, 0.5, 0.03], eps: [0.1, 0.1], position: [0.0, 0.0, 0.3]}
  - {name: board_mid,   a: [1.25, 0.5, 0.03], eps: [0.1, 0.1], position: [0.0, 0.0, 1.0]}
  - {name: board_top,   a: [1.25, 0.5, 0.03], eps: [0.1, 0.1], position: [0.0, 0.0, 1.7]}
