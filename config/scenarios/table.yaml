# A table (a slab on four legs, touching) with the object to pick standing on it, and a cabinet
# (two overlapping boxes) beside the route. The slab and the legs lie below the robot's vertical
# band at the flight level (docs/planner.md, "Flight level"), so the planar planner flies over
# them; the object on the table and the cabinet cross it. Layout chosen.
name: table
robot: am.yaml
workspace: [-2.0, 1.5, -1.5, 1.6]   # [m]
altitude: 1.2                  # h_t [m]: the arm (mount z -0.12) passes 1.08 m, 0.28 m above the slab
duration: 30.0
obstacles:
  - name: slab                 # 0.90 x 0.70 x 0.04 m table top, top face at 0.80 m
    a: [0.45, 0.35, 0.02]
    eps: [0.1, 0.1]
    position: [0.75, 0.0, 0.78]
  - name: leg_1                # 0.06 x 0.06 m legs, 2 cm into the slab
    a: [0.03, 0.03, 0.39]
    eps: [0.1, 0.1]
    position: [0.35, -0.30, 0.39]
  - name: leg_2
    a: [0.03, 0.03, 0.39]
    eps: [0.1, 0.1]
    position: [1.15, -0.30, 0.39]
  - name: leg_3
    a: [0.03, 0.03, 0.39]
    eps: [0.1, 0.1]
    position: [1.15, 0.30, 0.39]
  - name: leg_4
    a: [0.03, 0.03, 0.39]
    eps: [0.1, 0.1]
    position: [0.35, 0.30, 0.39]
  - name: target_object        # r = 5 cm, 0.40 m tall, standing on the slab (touching it)
    a: [0.05, 0.05, 0.2]
    eps: [0.1, 1.0]
    position: [0.70, 0.0, 1.0]
  - name: cabinet              # 0.60 x 0.40 x 1.80 m
    a: [0.3, 0.2, 0.9]
    eps: [0.1, 0.1]
    position: [-0.6, 1.05, 0.9]
  - name: cabinet_side         # 0.40 x 0.40 x 1.20 m, 5 cm into the cabinet
    a: [0.2, 0.2, 0.6]
    eps: [0.1, 0.1]
    position: [-0.15, 1.05, 0.6]
start: [-1.5, -0.6, 0.0, 0.0, 0.0]
target: [0.45, 0.0, 0.0]             # end-effector 0.25 m in front of the object's axis
ring:
  center: [0.45, 0.0, 1.08]          # at the arm's height (altitude + arm mount z)
  radius: 0.06
  axis_yaw: 0.0
simulation:
  mass_error: 0.05
  inertia_error: 0.10
  wind: [0.3, 0.0, 0.0]
  noise:
    position_std: 0.002
    attitude_std: 0.002
