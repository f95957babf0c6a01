# sqam aerial manipulator: the single description of the robot, its controller and planner.
# Loaded and validated by sqam_tools.config.load_config (unknown keys, wrong types and
# out-of-range values are errors naming the key path). Units are SI unless the key says
# otherwise (*_deg keys are degrees and are converted to radians by the loader).
#
# Conventions (docs/model.md): world z up, gravity along -z; q = [p; phi], phi = ZYX Euler
# (roll, pitch, yaw), R = Rz(yaw) Ry(pitch) Rx(roll); omega_body = Q(phi) phi_dot (MATH.md 1).
# Body frame: origin at the multirotor centre, x forward (towards the arm), z up.
# "chosen" marks a value the paper does not give.

vehicle:
  mass: 3.5                     # m [kg] total vehicle mass used by the model M, G (paper)
  inertia: [0.06, 0.06, 0.11]   # diag(J) [kg m^2] about the body axes, arm excluded (chosen)
  gravity: 9.81                 # g [m/s^2]
  arm_length: 0.278             # L [m] rotor distance from the centre (paper / MATH.md 3)
  tilt_deg: 15.0                # alpha_p [deg] rotor tilt about the rotor's own arm (paper)
  drag_coefficient: 0.016       # k_f [m] rotor drag torque per unit thrust (paper)
  rotor_azimuth_deg: [330.0, 30.0, 90.0, 150.0, 210.0, 270.0]  # psi_i [deg] (MATH.md 3)
  rotor_spin: [-1, 1, -1, 1, -1, 1]  # sigma_i [-] drag-torque sign per rotor (MATH.md 3)
  thrust_min: 1.0               # T_min [N] per rotor (paper, Table 2)
  thrust_max: 15.0              # T_max [N] per rotor (paper, Table 2)
  gimbal_cos_min: 1.0e-3        # [-] |cos(pitch)| below this is gimbal lock (|pitch| > 89.94 deg) (chosen)

propellers:                     # six flat 3D SQs, one per 9-inch propeller disc
  semi_axes: [0.1143, 0.1143, 0.01]  # [m] disc radius 0.1143 (9 in / 2), half-thickness 0.01 (chosen)
  eps: [0.1, 1.0]               # (eps1, eps2) [-]: flat top/bottom, round outline (chosen)
  height: 0.03                  # [m] disc centre above the body x-y plane (chosen)

arm:                            # 3-DOF arm (3x ROBOTIS XM430); geometry and masses chosen
  mount: [0.0, 0.0, -0.12]      # r_m [m] joint-1/2 centre in the body frame (chosen)
  link_lengths: [0.35, 0.30]    # l1, l2 [m] (chosen)
  link_half_widths: [0.02, 0.015]  # [m] SQ semi-axes a2 = a3 of link 1, 2 (chosen)
  link_eps: [0.2, 0.2]          # (eps1, eps2) [-] of both link SQs, box-like (chosen)
  # Arm masses (chosen): with J above, the Table 2 gains and 15 deg tilts, the vehicle's lateral
  # force authority at hover is only ~3.8 N, so an uncompensated arm weight torque above ~0.5 N m
  # (PD-only baseline, or the DOB before it converges) tilts it past what it can hold. With
  # 0.15/0.10/0.08 kg and the DOB started at d^ = 0, hovering with the arm extended saturated the
  # rotors in simulation; these lighter values keep the DOB loop inside the limits.
  link_masses: [0.10, 0.06]     # [kg] point masses at the link midpoints (chosen)
  eef_mass: 0.05                # [kg] point mass at the end-effector (chosen)
  joint_min_deg: [-150.0, -90.0, -150.0]  # [deg] theta1..3 lower limits (chosen)
  joint_max_deg: [150.0, 90.0, 150.0]     # [deg] theta1..3 upper limits (chosen)
  joint_speed_max: [4.0, 4.0, 4.0]        # [rad/s] servo rate limit (XM430 no-load ~4.8; chosen)

controller:                     # Table 2 gains (MATH.md 8) and the control rate
  rate_hz: 1000.0               # [Hz] fixed inner-loop rate; the DOB is discretized for it (chosen)
  Kp: [6.0, 6.0, 8.0, 80.0, 80.0, 35.0]  # diag K_p [1/s^2] on e = q_d - q (Table 2)
  Kd: [5.0, 5.0, 6.0, 35.0, 35.0, 20.0]  # diag K_d [1/s] on e_dot (Table 2)
  dob_a0: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # a_0 [-] Q-filter (Table 2)
  dob_a1: [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]  # a_1 [-] Q-filter (Table 2)
  dob_eps: [0.95, 0.95, 0.95, 0.95, 0.95, 0.95]  # eps_dob [s] Q-filter time scale (Table 2)
  # The paper states a0/a1^2 > 1/2 next to eq. 15, but its Table 2 (a0 = 1, a1 = 2) gives 1/4
  # (a critically damped Q-filter, double pole at -1/eps_dob). true makes the stated condition an
  # error; false (chosen) accepts Table 2. a0, a1 > 0 and 0 < eps_dob < 1 are always enforced.
  dob_strict_conditions: false
  alpha_co: 5.0                 # HOCBF class-K gain alpha_co [1/s] (Table 2)
  sigma_co: 1.0                 # HOCBF margin sigma_co [-] (Table 2)
  Q_q: [1.0, 1.0, 1.0, 3.0, 3.0, 3.0]  # diag Q_q [-] (Table 2, 6x6 per MATH.md 6 erratum)
  Q_theta_ddot: [4.0, 4.0, 4.0]  # diag Q_theta_ddot [-] (Table 2)
  Gamma_q: [4.0, 4.0, 4.0, 4.0, 4.0, 4.0]  # diag Gamma_q [1/s] (Table 2)
  Gamma_theta: [5.0, 5.0, 5.0]  # diag Gamma_theta [1/s] (Table 2)

planner:                        # Table 2 planner parameters (MATH.md 7-8)
  alpha: 20.0                   # proxy flow gain alpha of eq. 10c [-] (Table 2; read with local_planner.proxy_flow)
  T_d: 30.0                     # [s] duration of the planned motion, s(t) = t / T_d (Table 2); a scenario without `duration` uses it
  d0: 1.0e-3                    # [m] d0 = 1.0 mm of the stiffness k(d) (Table 2)
  k_min: 1.0e-7                 # [N/m] (Table 2)
  k_max: 1000.0                 # [N/m] (Table 2)
  K_tgt: [1600.0, 1600.0, 800.0]  # diag K_tgt = 800 diag{2, 2, 1} [N/m, N/m, N m/rad] (Table 2)
  hover_height: 1.0             # h_t [m] flight height of the planar plan, eq. 11 (chosen); a scenario without `altitude` uses it

plant:                          # simulator-only properties of the real robot (chosen)
  substeps: 2                   # [-] RK4 steps per control period (plant at 2 kHz for a 1 kHz controller)
  motor_time_constant: 0.03     # [s] first-order rotor thrust lag
  servo_gain: 20.0              # [1/s] servo position loop: theta_dot_cmd = gain (theta_d - theta), rate-limited
  servo_time_constant: 0.02     # [s] servo velocity lag

timing:                         # limits of the planned trajectory's timing (sqam_tools.timing, MATH.md 10; all chosen)
  # TOPP-RA finds the fastest s(t) along the planned whole-body path within these limits; the
  # mission's other legs (take-off, deploy, insert, ascend, withdraw) are stretched to respect them.
  base_speed_max: 0.2           # [m/s] horizontal speed of the base: 2/3 of the controller's ref_speed_max (0.3), so that
                                # without feed-forward its reference keeps up (steady lag v / Gamma_q = 5 cm)
  base_acceleration_max: 0.3    # [m/s^2] horizontal acceleration of the base (norm)
  vertical_speed_max: 0.2       # [m/s] take-off and grasp legs
  vertical_acceleration_max: 0.2  # [m/s^2]
  yaw_rate_max: 0.5             # [rad/s]
  yaw_acceleration_max: 0.5     # [rad/s^2]
  joint_speed_max: [1.0, 1.0, 1.0]  # [rad/s] a quarter of the servos' 4 rad/s (arm.joint_speed_max, an upper bound here)
  joint_acceleration_max: [2.0, 2.0, 2.0]  # [rad/s^2]
  thrust_margin: 1.5            # m [N]: every rotor's planned thrust within [thrust_min + m, thrust_max - m]
  grid_step: 0.015              # [m] TOPP-RA grid spacing along the path's arc length (metres of base travel
                                # + 0.3 m per radian of yaw and joints); the path spline has a knot every 3 steps
  near_clearance: 0.15          # [m] where the robot's distance to the scene along the path is below this ...
  near_speed_max: 0.1           # [m/s] ... the base speed is capped here (near_clearance 0: no cap). Chosen: at 0.2 m/s the
                                # barrier's braking in a 1 m gap (8 cm per side) asked for ~4.4 N lateral, more than
                                # the tilted rotors give (generated narrow_gap_301: thrusts at 1.0 N; at 0.1 m/s 2.7 N margin)

barrier:                        # how the controller's HOCBF sees the scene (sqam_tools.mission; Python only; chosen)
  obstacle_max_aspect: 3.0      # [-] an obstacle whose horizontal semi-axes differ by more than this (box-like section) is
                                # given to the controller as three SQs (ends of half-length 3 x the short semi-axis, a
                                # middle piece; their union contains it): near the end of a long thin SQ the robust
                                # margin's standoff h >= sigma / alpha^2 reaches ~ (aspect x the metric standoff) along
                                # the long axis, into the gap beside it (docs/controller.md "Elongated obstacles")

local_planner:                  # equilibrium-manifold local planner beyond Table 2 (planar_planner.hpp LocalPlannerSettings;
                                # d0, k_min, k_max, K_tgt are the planner: section's). Every key optional: a missing one keeps
                                # its C++ default; the values below are those defaults (a test keeps them equal; all chosen)
  margin: 0.04                  # d' [m]: the obstacles' dilation of W_px; the smallest margin the adaptive one (planner/plan.py) uses
  k_post: 2.0                   # [N m/rad] posture stiffness on theta1, theta3
  eta: 100.0                    # [1/unit s] correction gain of eq. 10b
  mu_min: 1.0e-6                # [N/m] smallest eigenvalue kept by the Levenberg shift
  cull_distance: 0.05           # [m] pairs whose lower bound on e is above this are skipped
  max_point_step: 0.02          # [m] step control: largest motion of any robot point per step
  settle_max_steps: 400         # [-] settling-phase step cap
  settle_tolerance: 1.0e-4      # [N, N m] settling stops when |d_z W| <= this
  max_halvings: 12              # [-] step-control halvings per step
  paper_potential: false        # true: W_px = 1/2 k(d_ij - d') |p_i - p_j|^2 with d_ij = F_j (the paper's; margin and d0 in F's units)
  proxy_flow: false             # true: proxies by eq. 10c, dGamma/ds = -alpha d_gamma W (planner.alpha; needs paper_potential)
  proxy_point_step: 0.002       # [m] eq. 10c sub-step: largest motion of a proxy point
  proxy_substeps: 64            # [-] eq. 10c sub-steps per pair and integration step at most

safety:                         # the controller's settings beyond Table 2 (controller.hpp SafetySettings: the meaning, unit and
                                # reason of each is documented there and in docs/controller.md). Every key optional: a missing
                                # one keeps its C++ default; the values below are those defaults (a test keeps them equal), so
                                # the simulator flies what the firmware build flies. Ranges: SafetySettings validate().
  barrier_enabled: true         # HOCBF rows (eq. 21) in the QP
  skip_far_pairs: true          # skip pairs that cannot become active within the horizon ("Pair skipping")
  barrier_hard: false           # hard HOCBF rows (eq. 21 as printed; infeasible -> thrust-only QP, status infeasible)
  slack_l1: 10000.0             # l1 penalty of a normalized HOCBF slack
  slack_l2: 100000.0            # l2 penalty of a normalized HOCBF slack
  proxy_iterations: 1           # Newton iterations of a warm-started proxy per step
  proxy_cold_iterations: 40     # Newton iterations of a cold-started proxy
  proxy_cold_budget: 1          # cold proxy solves per step at most (the others wait on a conservative box row)
  proxy_refresh_period: 8       # pairs with h > skip_h_keep re-solve every N steps
  qp_max_iterations: 100        # QP working-set changes per step
  skip_horizon_factor: 1.0      # T_h = factor / alpha_co + dt
  skip_accel_max: 40.0          # [m/s^2] bound on any robot point's acceleration
  skip_h_keep: 2.0              # pairs with h <= this are never skipped
  disturbance_bound: 0.0        # fixed bound a_d on the DOB's error [m/s^2, rad/s^2] (0: the observer-error bound alone)
  disturbance_rate_trans: 6.0   # [m/s^3] disturbance envelope of the observer-error bound (MATH.md 11; mission.run
  disturbance_range_trans: 1.0  # [m/s^2]  derives its flights' from the scenario's disturbances unless its safety= sets them)
  dob_initial_error_trans: 0.3  # [m/s^2]
  disturbance_rate_rot: 5.0     # [rad/s^3]
  disturbance_range_rot: 0.5    # [rad/s^2]
  dob_initial_error_rot: 0.5    # [rad/s^2]
  ref_speed_max: 0.3            # [m/s] bound on eq. 22's translational correction
  ref_rate_max: 1.0             # [rad/s] bound on its rotational correction
  tilt_max: 0.35                # [rad] roll/pitch of the target used in the reference
  attitude_rate_band: 0.1       # [rad/s] roll/pitch of q_dot_d within x_ref +- this (.inf: eq. 22 as printed)
  altitude_rate_band: 0.1       # [m/s] z of q_dot_d within x_ref +- this
  supervisor_enabled: true      # loss-of-control supervisor (Hold)
  loc_saturation_time: 0.3      # [s] thrust rows active this long -> Hold
  loc_tracking_error: 0.3       # [m] |p_d - p| beyond this -> Hold
  loc_target_error: .inf        # [m] |p_t - p| beyond this -> Hold (blocked); the mission's flights use 0.5 unless set here
  loc_tilt: 0.6                 # [rad] |roll| or |pitch| beyond this -> Hold
  hold_weight_level: 10.0       # [-] Q_q factor on z, roll, pitch in Hold
  hold_lean_gain: 1.0           # [-] fraction of the commanded horizontal force taken by leaning in Hold
  arm_weight_feedforward: true  # feed the arm's weight wrench forward (false: eq. 15 as printed)
