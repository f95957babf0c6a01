# Perturbation ranges of the `sqam sweep` Monte-Carlo safety campaign on the lab scenario.
# Every run draws each quantity independently and uniformly from its range, from its own
# numpy Generator seeded by (seed0, run index); `sqam sweep ... --only INDEX` replays one run.
# Units: [m], [rad], [N], [s]; relative errors are fractions (0.1 = 10 %).
# Ranges are chosen to stay close to a lab setup: obstacles are measured to a few cm
# (motion-capture markers), the vehicle is weighed to a few %, the fan of sec. 6 blows ~2 N.
obstacles:
  position_xy: 0.03        # [m] each obstacle centre x and y shifted by U(-0.03, 0.03)
  yaw: 0.05                # [rad] each obstacle yaw shifted by U(-0.05, 0.05)
  size_rel: 0.05           # [-] each semi-axis scaled by 1 + U(-0.05, 0.05)
start:
  position_xy: 0.10        # [m] start x and y (z_sys[0:2]) shifted by U(-0.10, 0.10)
  yaw: 0.10                # [rad] start heading psi shifted by U(-0.10, 0.10)
target:
  position_xy: 0.02        # [m] end-effector target x, y shifted by U(-0.02, 0.02); the ring moves with it
  heading: 0.05            # [rad] target heading shifted by U(-0.05, 0.05)
model:
  mass_error: [-0.10, 0.10]      # [-] relative error of the controller's nominal mass (plant m = m (1 + e))
  inertia_error: [-0.20, 0.20]   # [-] relative error of the nominal inertia (all three axes)
wind:
  force: [0.0, 0.6]        # [N] constant horizontal wind force magnitude; direction U(0, 2 pi)
gust:
  peak: [0.0, 2.5]         # [N] fan jet peak force magnitude, horizontal; direction U(0, 2 pi)
  start: [2.0, 25.0]       # [s] start of the ramp up (mission time)
  duration: [1.0, 8.0]     # [s] from the start of the ramp up to the start of the ramp down
noise:
  position_std: [0.0, 0.004]     # [m] std of the position measurement noise
  attitude_std: [0.0, 0.004]     # [rad] std of the Euler-angle measurement noise
latency:
  measurement_delay: [0.0, 0.0]  # [s] sensor latency (<= 0.25: 255 periods at 1 kHz); 0 in the documented
                                 # campaign (docs/sweep.md), e.g. [0.0, 0.01] to draw it
run:
  settle: 5.0              # [s] hold at the final target after T_d
