#pragma once
/// \file closed_loop.hpp
/// The closed loop around the Plant (sim/plant.hpp), one driver for every controller:
/// run_loop<Ctrl> runs, at each control period dt = ctrl.dt(): measure (Plant::measure), the
/// controller's step, the logs, then plant.substeps RK4 steps of the plant with the thrusts and
/// theta_d held. What differs per controller (its references, its step, its own log columns, when
/// the loop ends) is its LoopAdapter<Ctrl>; the measurement, the logged true state (the
/// measurement's noise-free, undelayed coordinates, Plant::last_true_q: one derivation of the
/// Euler angles, not a second one in the log), the status and the plant columns are the driver's.
/// The two entry points:
/// - run_dob_loop: the DOB inner loop alone (DobController, eq. 15) tracking the references
///   q_d[k], q_dot_d[k]; theta_d[k] goes to the servos as given.
/// - run_safety_loop: the full safety-critical controller (Controller, controller.hpp) with the
///   sampled targets q_t[k], theta_t[k] (eq. 11) and, when given, their rates and accelerations
///   (feed-forward, ControlInput), a time governor of the targets and obstacles that appear
///   mid-flight. Obstacles are those set on the controller (static poses). With `appear_time` (one
///   time per obstacle slot [s]), slot j is disabled on the controller
///   (Controller::set_obstacle_enabled) at every period starting before appear_time[j] and enabled
///   from then on: an obstacle that appears mid-flight (a controller that learns of it late).
/// Disturbances and faults come from the plant's PlantConditions. Logs go to caller-owned
/// row-major arrays (LoopLog, nullptr = not logged). Allocation-free; every function noexcept.

#include <sqam/controller.hpp>
#include <sqam/dob.hpp>
#include <sqam/sim/plant.hpp>

#include <cstdint>

namespace sqam::sim {

/// The logs of a closed loop, caller-owned row-major arrays of (at least) as many rows as the loop
/// runs; nullptr = not logged. Columns marked "safety loop" are written by run_safety_loop only.
struct LoopLog {
  // The plant (both loops).
  double* t = nullptr;          ///< (n) time at the start of the period [s]
  double* q = nullptr;          ///< (n, 6) true pose [p; Euler] (Plant::last_true_q: noise-free, undelayed; yaw unwrapped)
  double* q_dot = nullptr;      ///< (n, 6) true [v; Euler rates] (Plant::last_true_q_dot)
  double* q_meas = nullptr;     ///< (n, 6) measured pose (noise, delay, dropout)
  double* theta = nullptr;      ///< (n, 3) true joint angles [rad]
  double* theta_dot = nullptr;  ///< (n, 3) true joint rates [rad/s]
  double* T = nullptr;          ///< (n, 6) actual rotor thrusts [N]
  double* d_ext = nullptr;      ///< (n, 3) true external force (wind + gust) [N]
  // The controller (both loops).
  double* theta_d = nullptr;    ///< (n, 3) arm command to the servos [rad]
  double* T_cmd = nullptr;      ///< (n, 6) commanded thrusts (controller output; the DOB's unclipped) [N]
  double* tau = nullptr;        ///< (n, 6) generalized force of eq. 15 [N; N m]
  double* d_hat = nullptr;      ///< (n, 6) DOB estimate used [N; N m]
  double* q_d = nullptr;        ///< (n, 6) desired pose: the DOB loop's reference, the safety loop's internal one after the step
  double* q_dot_d = nullptr;    ///< (n, 6) desired rate: the DOB loop's reference, the safety loop's QP solution
  std::int32_t* status = nullptr;  ///< (n) Status of the step
  std::int32_t* error = nullptr;   ///< (n) Error of the step
  // The safety loop (ControlInfo).
  double* h_min = nullptr;         ///< (n) min h over the evaluated pairs [-]
  std::int32_t* h_pair = nullptr;  ///< (n, 2) (robot SQ, obstacle) achieving h_min
  double* slack = nullptr;         ///< (n) largest HOCBF slack [1/s^2]
  std::int32_t* rows = nullptr;    ///< (n, 3) barrier rows, active rows, QP iterations
  std::int32_t* tracking = nullptr;  ///< (n, 3) info.reference_limited, thrust_limits_active, outside_envelope
  std::int64_t* timing = nullptr;  ///< (n, 5) ns: proxies, assembly, QP, inner loop, total
  std::int32_t* mode = nullptr;    ///< (n, 2) info.mode (0 track, 1 hold), info.hold_reason (HoldReason)
  double* error_bound = nullptr;   ///< (n, 6) info.error_bound [m/s^2; rad/s^2]
};

/// The DOB loop's references, row-major: (n, 6), (n, 6), (n, 3).
struct DobReferences {
  int n = 0;                        ///< steps
  const double* q_d = nullptr;      ///< (n, 6) desired pose [m; rad]
  const double* q_dot_d = nullptr;  ///< (n, 6) desired rate [m/s; rad/s]
  const double* theta_d = nullptr;  ///< (n, 3) arm command [rad]
};

/// Optional feed-forward of the timed targets, row-major like the targets (nullptr = zero).
struct SafetyFeedForward {
  const double* q_dot_t = nullptr;       ///< (n, 6) [m/s; rad/s]
  const double* q_ddot_t = nullptr;      ///< (n, 6) [m/s^2; rad/s^2]
  const double* theta_dot_t = nullptr;   ///< (n, 3) [rad/s]
  const double* theta_ddot_t = nullptr;  ///< (n, 3) [rad/s^2]
};

/// Optional time governor of the targets (a path-progress coupling, the mission layer's, not the
/// controller's): the targets are read at a governed index tau instead of k, tau_0 = 0,
/// tau_{k+1} = min(tau_k + g_k, n - 1), g_k = clamp((error_stop - e_k) / (error_stop - error_full), 0, 1)
/// with e_k = |p_t(tau_k) - p_k| (the measured position), the target linearly interpolated
/// between samples and its feed-forward scaled by g (rates) and g^2 (accelerations). While the
/// vehicle keeps within error_full of its target the clock runs at full rate (tau = k exactly:
/// the same run as without a governor); pushed off by a gust or held by the barrier, the targets
/// wait for it instead of running away. The loop runs until tau has reached n - 1 (at k >= n - 1)
/// or n_max steps.
struct SafetyGovernor {
  double error_full = 0.05;  ///< [m] target error at or below which the clock runs at full rate
  double error_stop = 0.25;  ///< [m] target error at or above which it stops (> error_full)
  int n_max = 0;             ///< steps at most (>= n); the logs must hold n_max rows
  double* tau = nullptr;     ///< (n_max) log of the governed target index tau_k (nullptr = not logged)
  int steps = 0;             ///< out: steps run (n .. n_max)
};

/// The safety loop's targets (eq. 11), row-major (n, 6) and (n, 3), and its options.
struct SafetyTargets {
  int n = 0;                          ///< target samples (steps without a governor)
  const double* q_t = nullptr;        ///< (n, 6) target pose [m; rad]
  const double* theta_t = nullptr;    ///< (n, 3) target joint angles [rad]
  const double* appear_time = nullptr;  ///< nullptr (all obstacles present throughout) or one time per obstacle slot [s] (+inf = never seen)
  const SafetyFeedForward* ff = nullptr;  ///< nullptr = no feed-forward
  SafetyGovernor* gov = nullptr;      ///< nullptr = targets by k, n steps
};

/// The per-controller part of run_loop; specialized for each controller below. An adapter holds
/// the controller's input and output of the current step and provides:
///   using Input;                      the loop's references / targets
///   LoopAdapter(Ctrl&, const Input&)
///   int steps() const                 rows to run at most; 0 = invalid input (nothing runs)
///   void begin(double t)              before the measurement at plant time t
///   Status step(int k, const Vec6& q, const Vec6& q_dot, const PlantState& x)  the controller's step
///   const Vec6& thrust(), const Vec3& theta_d(), const Vec6& tau(), const Vec6& d_hat(), Error error()
///   void log(int k, const LoopLog&)   the controller's own columns (q_d, q_dot_d, the safety loop's)
///   bool next(int k)                  after the plant step of row k: false ends the loop
///   void finish(int steps)            after the loop with the number of rows run
template <class Ctrl>
class LoopAdapter;

/// DobController: references by k, n steps.
template <>
class LoopAdapter<DobController> {
 public:
  using Input = DobReferences;
  LoopAdapter(DobController& ctrl, const Input& in) noexcept : ctrl_(ctrl), in_(in) {}
  int steps() const noexcept { return in_.n > 0 && in_.q_d && in_.q_dot_d && in_.theta_d ? in_.n : 0; }
  void begin(double) noexcept {}
  Status step(int k, const Vec6& q, const Vec6& q_dot, const PlantState& x) noexcept;
  const Vec6& thrust() const noexcept { return out_.thrust; }
  const Vec3& theta_d() const noexcept { return theta_d_; }
  const Vec6& tau() const noexcept { return out_.tau; }
  const Vec6& d_hat() const noexcept { return out_.d_hat; }
  Error error() const noexcept { return out_.error; }
  void log(int k, const LoopLog& log) const noexcept;
  bool next(int) noexcept { return true; }
  void finish(int) noexcept {}

 private:
  DobController& ctrl_;
  Input in_;
  DobOutput out_;
  Vec3 theta_d_ = Vec3::Zero();
};

/// Controller: targets by k (or by the governor's tau), obstacles enabled at their appear times.
template <>
class LoopAdapter<Controller> {
 public:
  using Input = SafetyTargets;
  LoopAdapter(Controller& ctrl, const Input& in) noexcept : ctrl_(ctrl), in_(in) {}
  /// 0 for invalid targets or an invalid governor (error_stop <= error_full or n_max < n).
  int steps() const noexcept;
  void begin(double t) noexcept;
  Status step(int k, const Vec6& q, const Vec6& q_dot, const PlantState& x) noexcept;
  const Vec6& thrust() const noexcept { return out_.thrust; }
  const Vec3& theta_d() const noexcept { return out_.theta_d; }
  const Vec6& tau() const noexcept { return out_.tau; }
  const Vec6& d_hat() const noexcept { return out_.d_hat; }
  Error error() const noexcept { return out_.info.error; }
  void log(int k, const LoopLog& log) const noexcept;
  bool next(int k) noexcept;
  void finish(int steps) noexcept;

 private:
  Controller& ctrl_;
  Input in_;
  ControlInput cin_;
  ControlOutput out_;
  double tau_ = 0.0;   // governed target index (== k without a governor or while on track)
  double rate_ = 1.0;  // the governor's g of the last step: the targets' clock rate
};

/// The plant's columns and the controller's common ones (t, q, q_dot, q_meas, theta, theta_dot, T,
/// d_ext, theta_d, T_cmd, tau, d_hat, status, error) of row k; q_meas is the measurement, q and
/// q_dot its noise-free, undelayed coordinates (Plant::last_true_q, last_true_q_dot).
void log_row(int k, const Plant& plant, const Vec6& q_meas, const Vec6& T_cmd, const Vec3& theta_d,
             const Vec6& tau, const Vec6& d_hat, Status status, Error error, const LoopLog& log) noexcept;

/// The worse of two step statuses over a run: the first status that is neither Solved nor
/// SolvedRelaxed stays, else SolvedRelaxed over Solved.
inline Status worse_status(Status run, Status step) noexcept {
  const bool run_ok = run == Status::Solved || run == Status::SolvedRelaxed;
  if (!run_ok) return run;
  if (step == Status::Solved) return run;
  return step;
}

/// The closed loop (file comment) of `ctrl` around `plant` for the adapter's input. Returns the
/// worst status of the steps (worse_status; the loop continues with the command of a failed
/// step), or InvalidInput without running when the adapter rejects its input.
template <class Ctrl>
Status run_loop(Plant& plant, Ctrl& ctrl, const typename LoopAdapter<Ctrl>::Input& input,
                const LoopLog& log) noexcept {
  LoopAdapter<Ctrl> a(ctrl, input);
  const int n_max = a.steps();
  if (n_max < 1) return Status::InvalidInput;
  const double dt = ctrl.dt();
  const int substeps = plant.settings().substeps;
  Status worst = Status::Solved;
  Vec6 q, q_dot;
  int k = 0;
  for (; k < n_max; ++k) {
    a.begin(plant.time());
    plant.measure(q, q_dot);
    const Status st = a.step(k, q, q_dot, plant.state());
    worst = worse_status(worst, st);
    log_row(k, plant, q, a.thrust(), a.theta_d(), a.tau(), a.d_hat(), st, a.error(), log);
    a.log(k, log);
    plant.step(a.thrust(), a.theta_d(), dt, substeps);
    if (!a.next(k)) {
      ++k;
      break;
    }
  }
  a.finish(k);
  return worst;
}

/// The DOB loop: n steps of DobController::step(q, q_dot, q_d[k], q_dot_d[k]) with theta_d[k] to
/// the servos. References are row-major (n, 6), (n, 6), (n, 3). Returns the first non-solved
/// status (the loop continues with the held command) or Status::Solved.
Status run_dob_loop(Plant& plant, DobController& ctrl, int n, const double* q_d, const double* q_dot_d,
                    const double* theta_d, const LoopLog& log) noexcept;

/// The safety loop: n control steps of Controller::step (gov: more, see SafetyGovernor). Targets
/// are row-major (n, 6) and (n, 3). Returns the first status that is neither Solved nor
/// SolvedRelaxed, or the "worst" of those two. appear_time: nullptr (all obstacles present
/// throughout) or ctrl.num_obstacles() times [s] (+inf = never seen). gov: nullptr (targets by k,
/// n steps) or a governor (targets by tau, gov->steps steps; an invalid governor, error_stop <=
/// error_full or n_max < n, returns InvalidInput and runs nothing).
Status run_safety_loop(Plant& plant, Controller& ctrl, int n, const double* q_t, const double* theta_t,
                       const LoopLog& log, const double* appear_time = nullptr, const SafetyFeedForward* ff = nullptr,
                       SafetyGovernor* gov = nullptr) noexcept;

}  // namespace sqam::sim
