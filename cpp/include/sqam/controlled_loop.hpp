#pragma once
/// \file controlled_loop.hpp
/// Closed loop of the full safety-critical controller (controller.hpp) around the Plant of
/// simulator.hpp: at each control period, measure, Controller::step with the sampled targets
/// q_t[k], theta_t[k] (eq. 11) and, when given, their rates and accelerations (feed-forward,
/// ControlInput), then advance the plant with the thrusts and theta_d held.
/// Obstacles are those set on the controller (static poses). With `appear_time` (one time per
/// obstacle slot [s]), slot j is disabled on the controller (Controller::set_obstacle_enabled)
/// at every period starting before appear_time[j] and enabled from then on: an obstacle that
/// appears mid-flight (a controller that learns of it late). Disturbances and faults come from
/// the plant's Scenario. Logs go to caller-owned row-major arrays (nullptr = not logged).

#include <sqam/controller.hpp>
#include <sqam/simulator.hpp>

#include <cstdint>

namespace sqam {

struct ControlledLoopLog {
  double* t = nullptr;          ///< (n) time at the start of the period [s]
  double* q = nullptr;          ///< (n, 6) true pose [p; Euler], yaw on the measurement's branch
  double* q_dot = nullptr;      ///< (n, 6) true [v; Euler rates]
  double* theta = nullptr;      ///< (n, 3) true joint angles [rad]
  double* theta_dot = nullptr;  ///< (n, 3) [rad/s]
  double* theta_d = nullptr;    ///< (n, 3) arm command [rad]
  double* q_d = nullptr;        ///< (n, 6) internal desired pose after the step
  double* q_dot_d = nullptr;    ///< (n, 6) QP solution
  double* T_cmd = nullptr;      ///< (n, 6) commanded thrusts [N]
  double* T = nullptr;          ///< (n, 6) actual rotor thrusts [N]
  double* h_min = nullptr;      ///< (n) min h over the evaluated pairs [-]
  std::int32_t* h_pair = nullptr;  ///< (n, 2) (robot SQ, obstacle) achieving h_min
  double* slack = nullptr;      ///< (n) largest HOCBF slack [1/s^2]
  std::int32_t* status = nullptr;  ///< (n) Status of the step
  std::int32_t* error = nullptr;   ///< (n) Error of the step
  std::int32_t* rows = nullptr;    ///< (n, 3) barrier rows, active rows, QP iterations
  std::int32_t* tracking = nullptr;  ///< (n, 3) info.reference_limited, thrust_limits_active, outside_envelope
  std::int64_t* timing = nullptr;  ///< (n, 5) ns: proxies, assembly, QP, inner loop, total
  std::int32_t* mode = nullptr;    ///< (n, 2) info.mode (0 track, 1 hold), info.hold_reason (HoldReason)
  double* error_bound = nullptr;   ///< (n, 6) info.error_bound [m/s^2; rad/s^2]
};

/// Optional feed-forward of the timed targets, row-major like the targets (nullptr = zero).
struct ControlledLoopFeedForward {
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
struct ControlledLoopGovernor {
  double error_full = 0.05;  ///< [m] target error at or below which the clock runs at full rate
  double error_stop = 0.25;  ///< [m] target error at or above which it stops (> error_full)
  int n_max = 0;             ///< steps at most (>= n); the logs must hold n_max rows
  double* tau = nullptr;     ///< (n_max) log of the governed target index tau_k (nullptr = not logged)
  int steps = 0;             ///< out: steps run (n .. n_max)
};

/// Run n control steps. Targets are row-major (n, 6) and (n, 3). Returns the first status that
/// is neither Solved nor SolvedRelaxed, or the "worst" of those two. appear_time: nullptr (all
/// obstacles present throughout) or ctrl.num_obstacles() times [s] (+inf = never seen).
/// gov: nullptr (targets by k, n steps) or a governor (targets by tau, gov->steps steps; an
/// invalid governor, error_stop <= error_full or n_max < n, returns InvalidInput and runs nothing).
Status run_controlled_loop(Plant& plant, Controller& ctrl, int n, const double* q_t, const double* theta_t,
                           const ControlledLoopLog& log, const double* appear_time = nullptr,
                           const ControlledLoopFeedForward* ff = nullptr,
                           ControlledLoopGovernor* gov = nullptr) noexcept;

}  // namespace sqam
