# A low wall (1.2 m high) across the whole workspace, the ring behind it. At the flight level
# (1.2 m) the wall crosses the robot's band and closes the plane: the planar planner finds no
# route. The 3D planner (planner: 3d) climbs where the column is free, flies over the wall in
# the layer whose band clears its top, and descends in front of the ring. Layout chosen.
name: hurdle
robot: am.yaml
planner: 3d
workspace: [-2.0, 2.0, -1.6, 1.6]   # [m]
altitude: 1.2
duration: 30.0
obstacles:
  - name: low_wall             # 0.20 thick x 3.4 x 1.2 m
    a: [0.1, 1.7, 0.6]
    eps: [0.1, 0.1]
    position: [-0.3, 0.0, 0.6]
  - name: crate                # 0.5 x 0.5 x 1.6 m box beside the route behind the wall
    a: [0.25, 0.25, 0.8]
    eps: [0.1, 0.1]
    position: [0.9, -1.0, 0.8]
start: [-1.6, -0.3, 0.0, 0.0, 0.0]
target: [1.4, 0.2, 0.0]
ring:
  center: [1.4, 0.2, 1.08]
  radius: 0.06
  axis_yaw: 0.0
simulation:
  mass_error: 0.05
  inertia_error: 0.10
  wind: [0.3, 0.0, 0.0]
  noise:
    position_std: 0.002
    attitude_std: 0.002
