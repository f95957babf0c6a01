# A beam across the whole workspace, its bottom at 1.35 m, the ring beyond it. At the flight
# level (1.2 m) the beam crosses the robot's band (up to ~1.45 m) and closes the plane: the
# planar planner finds no route. The 3D planner (planner: 3d) descends where the column is free,
# passes under the beam in the layer whose band clears its bottom, and climbs back to the ring's
# height in front of it. Layout chosen.
name: beam
robot: am.yaml
planner: 3d
workspace: [-2.0, 2.0, -1.6, 1.6]   # [m]
altitude: 1.2
duration: 30.0
obstacles:
  - name: beam                 # 0.20 x 3.4 x 0.30 m, bottom at 1.35 m
    a: [0.1, 1.7, 0.15]
    eps: [0.1, 0.1]
    position: [-0.2, 0.0, 1.5]
  - name: pillar               # r = 15 cm pillar beside the route
    a: [0.15, 0.15, 1.0]
    eps: [0.1, 1.0]
    position: [0.8, 0.9, 1.0]
start: [-1.6, 0.3, 0.0, 0.0, 0.0]
target: [1.5, -0.2, 0.0]
ring:
  center: [1.5, -0.2, 1.08]
  radius: 0.06
  axis_yaw: 0.0
simulation:
  mass_error: 0.05
  inertia_error: 0.10
  wind: [0.3, 0.0, 0.0]
  noise:
    position_std: 0.002
    attitude_std: 0.002
