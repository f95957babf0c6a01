# A shelf: two uprights and a back panel (overlapping: one U-shaped union in the plane) and
# three boards between them; the object to pick stands on the middle board and the arm reaches
# into the shelf between the boards while the vehicle stays in front of it. The boards lie
# outside the robot's vertical band at the flight level (docs/planner.md, "Flight level").
# Layout chosen.
name: shelf
robot: am.yaml
workspace: [-2.0, 1.4, -1.5, 1.5]   # [m]
altitude: 1.2                  # h_t [m]: band ~[0.91, 1.45] m between the boards at 0.815 and 1.57 m
duration: 30.0
obstacles:
  - name: upright_left         # 0.40 deep x 0.04 x 1.60 m
    a: [0.2, 0.02, 0.8]
    eps: [0.1, 0.1]
    position: [0.8, -0.6, 0.8]
  - name: upright_right
    a: [0.2, 0.02, 0.8]
    eps: [0.1, 0.1]
    position: [0.8, 0.6, 0.8]
  - name: back_panel           # 2 cm thick, reaching into both uprights
    a: [0.01, 0.62, 0.8]
    eps: [0.1, 0.1]
    position: [0.99, 0.0, 0.8]
  - name: board_low            # 3 cm boards, into both uprights
    a: [0.2, 0.6, 0.015]
    eps: [0.1, 0.1]
    position: [0.8, 0.0, 0.3]
  - name: board_middle         # top face at 0.815 m
    a: [0.2, 0.6, 0.015]
    eps: [0.1, 0.1]
    position: [0.8, 0.0, 0.8]
  - name: board_top            # bottom face at 1.57 m
    a: [0.2, 0.6, 0.015]
    eps: [0.1, 0.1]
    position: [0.8, 0.0, 1.585]
  - name: target_object        # r = 5 cm, 0.30 m tall, on the middle board (touching it)
    a: [0.05, 0.05, 0.15]
    eps: [0.1, 1.0]
    position: [0.85, 0.0, 0.965]
start: [-1.5, -0.8, 0.0, 0.0, 0.0]
target: [0.60, 0.0, 0.0]             # end-effector at the shelf's front face, 0.25 m before the object's axis
ring:
  center: [0.60, 0.0, 1.08]
  radius: 0.06
  axis_yaw: 0.0
simulation:
  mass_error: 0.05
  inertia_error: 0.10
  wind: [0.3, 0.0, 0.0]
  noise:
    position_std: 0.002
    attitude_std: 0.002
