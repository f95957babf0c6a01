# A wall with a window: four boxes around a 0.30 x 0.30 m opening (the lintel and the sill
# reach 2 cm into the posts: one union) in a 6 cm thick wall, and the ring 9 cm behind it at the
# opening's centre. The opening is smaller than the vehicle (0.78 m across the propeller discs):
# only the arm can pass it. At the flight level the robot's vertical band (~0.53 m) covers the
# sill and the lintel too, so in the plane the wall is solid and the planar planner cannot reach
# the ring (its reach check finds no free pose); the 3D planner (planner: 3d, docs/planner.md
# "3D whole-body planning") flies to a stand-off point in front of the wall and reaches through
# the window with the arm, the vehicle staying outside. Layout chosen.
name: window
robot: am.yaml
planner: 3d
workspace: [-2.0, 1.6, -2.0, 1.6]   # [m]
altitude: 1.2
duration: 30.0
obstacles:
  - name: post_left            # 0.06 thick x 0.55 x 2.0 m
    a: [0.03, 0.275, 1.0]
    eps: [0.1, 0.1]
    position: [0.0, -0.425, 1.0]
  - name: post_right
    a: [0.03, 0.275, 1.0]
    eps: [0.1, 0.1]
    position: [0.0, 0.425, 1.0]
  - name: sill                 # below the opening (top at 0.93 m)
    a: [0.03, 0.17, 0.465]
    eps: [0.1, 0.1]
    position: [0.0, 0.0, 0.465]
  - name: lintel               # above the opening (bottom at 1.23 m)
    a: [0.03, 0.17, 0.385]
    eps: [0.1, 0.1]
    position: [0.0, 0.0, 1.615]
  - name: ring_stand           # r = 2 cm stand under the ring (top at 0.96 m), 9 cm behind the wall
    a: [0.02, 0.02, 0.48]
    eps: [0.1, 1.0]
    position: [0.14, 0.0, 0.48]
  - name: column               # r = 15 cm column south-west of the wall
    a: [0.15, 0.15, 1.0]
    eps: [0.1, 1.0]
    position: [-1.1, -1.4, 1.0]
start: [-1.6, -0.7, 0.3, 0.0, 0.0]
target: [0.12, 0.0, 0.0]             # the end-effector at the ring's centre, the arm pointing east through the window
ring:
  center: [0.12, 0.0, 1.08]          # the opening's centre height (altitude + arm mount z)
  radius: 0.06
  axis_yaw: 0.0
simulation:
  mass_error: 0.05
  inertia_error: 0.10
  wind: [0.3, 0.0, 0.0]
  noise:
    position_std: 0.002
    attitude_std: 0.002
