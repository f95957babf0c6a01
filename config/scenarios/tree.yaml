# Tree-like clutter (paper sec. 5, Fig. 4 left): a trunk with branches radiating from it. The
# target sits between two branches, closer to the trunk than the vehicle can fly: only the
# thin arm reaches it. Branches are vertical plates spanning the flight band (z 0.75-1.25 m).
# Layout chosen for sqam (the paper gives no coordinates). Obstacles must be pairwise disjoint.
name: tree
robot: am.yaml
workspace: [-2.0, 2.4, -2.0, 2.0]
altitude: 1.0
duration: 30.0
obstacles:
  - {name: trunk,    a: [0.12, 0.12, 1.2], eps: [0.1, 1.0], position: [1.0, 0.0, 1.2], yaw: 0.0}
  - {name: branch_1, a: [0.40, 0.035, 0.25], eps: [0.2, 0.2], position: [1.536, 0.195, 1.0], yaw: 0.3491}
  - {name: branch_2, a: [0.40, 0.035, 0.25], eps: [0.2, 0.2], position: [0.950, 0.568, 1.0], yaw: 1.6581}
  - {name: branch_3, a: [0.40, 0.035, 0.25], eps: [0.2, 0.2], position: [0.464, 0.195, 1.0], yaw: 2.7925}
  - {name: branch_4, a: [0.40, 0.035, 0.25], eps: [0.2, 0.2], position: [0.634, -0.437, 1.0], yaw: 4.0143}
  - {name: branch_5, a: [0.40, 0.035, 0.25], eps: [0.2, 0.2], position: [1.285, -0.494, 1.0], yaw: 5.2360}
  - {name: bush,     a: [0.35, 0.25, 0.5], eps: [0.5, 1.0], position: [-0.6, 1.1, 0.5], yaw: 0.4}
start: [-1.5, -1.3, 0.0, 0.0, 0.0]
target: [0.71, -0.08, 0.26]   # in the wedge between branch_3 and branch_4 (facing the start); heading points at the trunk
ring:                               # the ring the end-effector passes (in the wedge, facing the trunk): at the target, at
  center: [0.71, -0.08, 0.88]        # the arm's height (altitude + arm mount z), its axis along the target heading (chosen)
  radius: 0.06                      # [m]
  axis_yaw: 0.26                    # [rad]
