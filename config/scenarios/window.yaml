# A wall with a window: four boxes around a 0.30 x 0.30 m opening (the lintel and the sill
# reach 2 cm into the posts: one union), the ring on a stand behind it. The opening is smaller
# than the vehicle (0.78 m across the propeller discs) and, at the flight level, the robot's
# vertical band (~0.53 m) covers the sill and the lintel too: in the plane the wall is solid,
# so the planar planner flies round its end and reaches the ring from the side. Reaching
# through the window with the vehicle outside needs the 3D planner (docs/planner.md, not done).
# Layout chosen.
name: window
robot: am.yaml
workspace: [-2.0, 1.6, -2.0, 1.6]   # [m]
altitude: 1.2
duration: 30.0
obstacles:
  - name: post_left            # 0.10 thick x 0.55 x 2.0 m
    a: [0.05, 0.275, 1.0]
    eps: [0.1, 0.1]
    position: [0.0, -0.425, 1.0]
  - name: post_right
    a: [0.05, 0.275, 1.0]
    eps: [0.1, 0.1]
    position: [0.0, 0.425, 1.0]
  - name: sill                 # below the opening (top at 0.93 m)
    a: [0.05, 0.17, 0.465]
    eps: [0.1, 0.1]
    position: [0.0, 0.0, 0.465]
  - name: lintel               # above the opening (bottom at 1.23 m)
    a: [0.05, 0.17, 0.385]
    eps: [0.1, 0.1]
    position: [0.0, 0.0, 1.615]
  - name: ring_stand           # r = 4 cm stand carrying the ring, 0.55 m behind the wall
    a: [0.04, 0.04, 0.55]
    eps: [0.1, 1.0]
    position: [0.65, 0.25, 0.55]
  - name: column               # r = 15 cm column south-west of the wall
    a: [0.15, 0.15, 1.0]
    eps: [0.1, 1.0]
    position: [-1.1, -1.4, 1.0]
start: [-1.5, 0.0, 0.0, 0.0, 0.0]
target: [0.65, 0.0, 1.5707963267948966]   # from the south, the arm pointing north at the stand
ring:
  center: [0.65, 0.0, 1.08]
  radius: 0.06
  axis_yaw: 1.5707963267948966
simulation:
  mass_error: 0.05
  inertia_error: 0.10
  wind: [0.3, 0.0, 0.0]
  noise:
    position_std: 0.002
    attitude_std: 0.002
