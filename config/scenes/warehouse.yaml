# A warehouse aisle as people model it: eight racks (config/scenes/rack.yaml, 5 SQs each: 40 SQs,
# touching within each rack) in two rows facing a 2.6 m aisle, and a pallet at the aisle's far end.
# The vehicle flies down the aisle and puts the end effector at a tag on the pallet.
# `sqam plan config/scenes/warehouse.yaml`, `sqam run config/scenes/warehouse.yaml`.
name: warehouse
robot: am.yaml
workspace: [-1.5, 13.5, -3.2, 3.2]
obstacles:
  - {include: rack.yaml, prefix: left_0,  position: [1.45, 1.8, 0.0]}
  - {include: rack.yaml, prefix: left_1,  position: [4.25, 1.8, 0.0]}
  - {include: rack.yaml, prefix: left_2,  position: [7.05, 1.8, 0.0]}
  - {include: rack.yaml, prefix: left_3,  position: [9.85, 1.8, 0.0]}
  - {include: rack.yaml, prefix: right_0, position: [1.45, -1.8, 0.0], yaw: 3.141592653589793}
  - {include: rack.yaml, prefix: right_1, position: [4.25, -1.8, 0.0], yaw: 3.141592653589793}
  - {include: rack.yaml, prefix: right_2, position: [7.05, -1.8, 0.0], yaw: 3.141592653589793}
  - {include: rack.yaml, prefix: right_3, position: [9.85, -1.8, 0.0], yaw: 3.141592653589793}
  - {name: pallet, a: [0.4, 0.6, 0.5], eps: [0.1, 0.1], position: [12.6, 0.0, 0.5]}
start: [0.0, 0.0, 0.0, 0.0, 0.0]
target: [11.7, 0.0, 0.0]
