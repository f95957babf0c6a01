# Pillar-like clutter (paper sec. 5, Fig. 4 right): a lattice of square and round pillars with
# 0.6 m gaps. The target is inside the lattice next to the central pillar: the vehicle stays
# outside the inner ring and reaches in with the arm. Layout chosen for sqam.
name: pillars
robot: am.yaml
workspace: [-2.2, 2.2, -2.2, 2.2]
altitude: 1.0
duration: 30.0
obstacles:
  - {name: p_nw, a: [0.15, 0.15, 1.2], eps: [0.1, 0.1], position: [-0.9, 0.9, 1.2], yaw: 0.0}
  - {name: p_n,  a: [0.15, 0.15, 1.2], eps: [0.1, 1.0], position: [0.0, 0.9, 1.2], yaw: 0.0}
  - {name: p_ne, a: [0.15, 0.15, 1.2], eps: [0.1, 0.1], position: [0.9, 0.9, 1.2], yaw: 0.3}
  - {name: p_w,  a: [0.15, 0.15, 1.2], eps: [0.1, 1.0], position: [-0.9, 0.0, 1.2], yaw: 0.0}
  - {name: p_c,  a: [0.15, 0.15, 1.2], eps: [0.1, 0.1], position: [0.0, 0.0, 1.2], yaw: 0.785}
  - {name: p_e,  a: [0.15, 0.15, 1.2], eps: [0.1, 1.0], position: [0.9, 0.0, 1.2], yaw: 0.0}
  - {name: p_sw, a: [0.15, 0.15, 1.2], eps: [0.1, 0.1], position: [-0.9, -0.9, 1.2], yaw: 0.0}
  - {name: p_s,  a: [0.15, 0.15, 1.2], eps: [0.1, 1.0], position: [0.0, -0.9, 1.2], yaw: 0.0}
  - {name: p_se, a: [0.15, 0.15, 1.2], eps: [0.1, 0.1], position: [0.9, -0.9, 1.2], yaw: -0.3}
start: [-1.8, -1.7, 0.0, 0.0, 0.0]
target: [0.60, 0.45, 3.141592653589793]   # the arm reaches in through the gap between p_ne and p_e
ring:                               # the ring the end-effector passes (in the gap between p_ne and p_e): at the target, at
  center: [0.60, 0.45, 0.88]         # the arm's height (altitude + arm mount z), its axis along the target heading (chosen)
  radius: 0.06                      # [m]
  axis_yaw: 3.141592653589793       # [rad]
