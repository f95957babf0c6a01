# The paper's object-picking experiment (sec. 6, Fig. 7-8), laid out for sqam.
# Obstacle sizes are the paper's; their placement and the target are chosen so that the
# 0.6 m gap between the cuboids is narrower than the vehicle (0.78 m across the propeller
# discs) but lets the arm through: the ring is reachable only by the arm.
name: lab
robot: am.yaml                 # relative to the bundled config/ directory, or a path
workspace: [-2.0, 1.2, -1.6, 1.6]   # [xmin, xmax, ymin, ymax] [m]
altitude: 1.0                  # h_t [m], eq. 11
duration: 30.0                 # T_d [s] of the planned motion (Table 2)
obstacles:                     # 3D SQs: semi-axes a [m], eps = [eps1, eps2], centre, yaw [rad]
  - name: cuboid_1             # 0.40 x 0.31 x 1.03 m (blue cuboid)
    a: [0.2, 0.155, 0.515]
    eps: [0.1, 0.1]
    position: [0.0, 0.50, 0.515]
    yaw: 1.5707963267948966
  - name: cuboid_2             # 0.48 x 0.39 x 1.27 m (brown cuboid)
    a: [0.24, 0.195, 0.635]
    eps: [0.1, 0.1]
    position: [0.0, -0.54, 0.635]
    yaw: 1.5707963267948966
  - name: cylinder             # r = 0.29 m, h = 0.72 m (white cylinder)
    a: [0.29, 0.29, 0.36]
    eps: [0.1, 1.0]
    position: [-0.95, 1.05, 0.36]
    yaw: 0.0
  - name: target_object        # the object to pick, on a stand behind the gap (chosen)
    a: [0.06, 0.06, 0.45]
    eps: [0.1, 1.0]
    position: [0.55, 0.0, 0.45]
    yaw: 0.0
start: [-1.4, -0.9, 0.0, 0.0, 0.0]   # z_sys = [x, y, psi, theta1, theta3] [m, m, rad, rad, rad]
target: [0.30, 0.0, 0.0]             # end-effector [x, y, heading] [m, m, rad]
ring:                                # the ring on the target object the end-effector passes
  center: [0.30, 0.0, 0.88]          # [m] (at the arm's height: altitude + arm mount z)
  radius: 0.06                       # [m]
  axis_yaw: 0.0                      # [rad] ring axis direction in the plane
simulation:
  mass_error: 0.05                   # relative error of the controller's nominal mass [-]
  inertia_error: 0.10                # relative error of the nominal inertia [-]
  wind: [0.3, 0.0, 0.0]              # constant wind force [N] in F_W
  gust:                              # industrial fan: smooth pulse of horizontal force
    start: 12.0                      # [s]
    duration: 6.0                    # [s]
    peak: [0.0, 2.0, 0.0]            # [N]
  noise:
    position_std: 0.002              # [m]
    attitude_std: 0.002              # [rad]
