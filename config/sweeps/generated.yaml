# Perturbation ranges of `sqam sweep generated`: a campaign over the seeded scene families of
# sqam_tools.scenes (cluttered fields, narrow gaps, forests, targets on stands). Run i flies
# scene KINDS[i % 4] with seed seed0 + i // 4; the scene itself is the random draw, so its
# obstacles, start and target are not jittered again. The disturbance is the full envelope the
# issue asks for on these scenes: side gusts up to 2 N at any time of a 100-300 s mission,
# wind, model mismatch, sensor noise and up to 10 ms of measurement latency.
# Units: [m], [rad], [N], [s]; relative errors are fractions (0.1 = 10 %).
obstacles:
  position_xy: 0.0
  yaw: 0.0
  size_rel: 0.0
start:
  position_xy: 0.0
  yaw: 0.0
target:
  position_xy: 0.0
  heading: 0.0
model:
  mass_error: [-0.10, 0.10]      # [-] relative error of the controller's nominal mass (plant m = m (1 + e))
  inertia_error: [-0.20, 0.20]   # [-] relative error of the nominal inertia (all three axes)
wind:
  force: [0.0, 0.5]        # [N] constant horizontal wind force magnitude; direction U(0, 2 pi)
gust:
  peak: [0.0, 2.0]         # [N] fan jet peak force magnitude, horizontal; direction U(0, 2 pi)
  start: [2.0, 100.0]      # [s] start of the ramp up (mission time; the missions last 100-300 s)
  duration: [1.0, 8.0]     # [s] from the start of the ramp up to the start of the ramp down
noise:
  position_std: [0.0, 0.004]     # [m] std of the position measurement noise
  attitude_std: [0.0, 0.004]     # [rad] std of the Euler-angle measurement noise
latency:
  measurement_delay: [0.0, 0.01] # [s] sensor latency
run:
  settle: 5.0              # [s] hold at the final target after the mission
