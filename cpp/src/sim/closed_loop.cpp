// The closed loop around the plant: the driver's row log and the two controllers' adapters.
#include <sqam/sim/closed_loop.hpp>

#include <algorithm>
#include <cmath>

namespace sqam::sim {
namespace {

template <int N>
inline void put(double* column, int k, const Eigen::Matrix<double, N, 1>& v) noexcept {
  if (column) Eigen::Map<Eigen::Matrix<double, N, 1>>(column + N * k) = v;
}

}  // namespace

void log_row(int k, const Plant& plant, const Vec6& q_meas, const Vec6& T_cmd, const Vec3& theta_d,
             const Vec6& tau, const Vec6& d_hat, Status status, Error error, const LoopLog& log) noexcept {
  const PlantState& s = plant.state();
  if (log.t) log.t[k] = plant.time();
  // The true state as the measurement derived it this period (before noise and delay).
  put(log.q, k, plant.last_true_q());
  put(log.q_dot, k, plant.last_true_q_dot());
  put(log.q_meas, k, q_meas);
  put(log.theta, k, s.theta);
  put(log.theta_dot, k, s.theta_dot);
  put(log.T, k, s.thrust);
  if (log.d_ext) put(log.d_ext, k, plant.disturbance(plant.time()));
  put(log.theta_d, k, theta_d);
  put(log.T_cmd, k, T_cmd);
  put(log.tau, k, tau);
  put(log.d_hat, k, d_hat);
  if (log.status) log.status[k] = static_cast<std::int32_t>(status);
  if (log.error) log.error[k] = static_cast<std::int32_t>(error);
}

// ---------------------------------------------------------------- DobController
Status LoopAdapter<DobController>::step(int k, const Vec6& q, const Vec6& q_dot, const PlantState&) noexcept {
  const Eigen::Map<const Vec6> q_d(in_.q_d + 6 * k), q_dot_d(in_.q_dot_d + 6 * k);
  theta_d_ = Eigen::Map<const Vec3>(in_.theta_d + 3 * k);
  out_ = ctrl_.step(q, q_dot, q_d, q_dot_d, ctrl_.dt());
  return out_.status;
}

void LoopAdapter<DobController>::log(int k, const LoopLog& log) const noexcept {
  put(log.q_d, k, Vec6(Eigen::Map<const Vec6>(in_.q_d + 6 * k)));
  put(log.q_dot_d, k, Vec6(Eigen::Map<const Vec6>(in_.q_dot_d + 6 * k)));
}

// ---------------------------------------------------------------- Controller
int LoopAdapter<Controller>::steps() const noexcept {
  if (in_.n < 1 || !in_.q_t || !in_.theta_t) return 0;
  const SafetyGovernor* g = in_.gov;
  if (!g) return in_.n;
  if (!(g->error_full >= 0.0 && g->error_stop > g->error_full && g->n_max >= in_.n)) return 0;
  return g->n_max;
}

void LoopAdapter<Controller>::begin(double t) noexcept {
  if (!in_.appear_time) return;
  for (int j = 0; j < ctrl_.num_obstacles(); ++j) ctrl_.set_obstacle_enabled(j, t >= in_.appear_time[j]);
}

Status LoopAdapter<Controller>::step(int, const Vec6& q, const Vec6& q_dot, const PlantState& x) noexcept {
  cin_.q = q;
  cin_.q_dot = q_dot;
  cin_.theta = x.theta;
  cin_.theta_dot = x.theta_dot;
  // Targets at tau: sample i0 blended with i1 by f (f = 0 on track: exactly sample k).
  const int n = in_.n;
  const int i0 = static_cast<int>(tau_);
  const int i1 = i0 + 1 < n ? i0 + 1 : n - 1;
  const double f = tau_ - i0;
  auto at6 = [&](const double* a) -> Vec6 {
    const Vec6 a0 = Eigen::Map<const Vec6>(a + 6 * i0);
    return f > 0.0 ? Vec6((1.0 - f) * a0 + f * Eigen::Map<const Vec6>(a + 6 * i1)) : a0;
  };
  auto at3 = [&](const double* a) -> Vec3 {
    const Vec3 a0 = Eigen::Map<const Vec3>(a + 3 * i0);
    return f > 0.0 ? Vec3((1.0 - f) * a0 + f * Eigen::Map<const Vec3>(a + 3 * i1)) : a0;
  };
  cin_.q_t = at6(in_.q_t);
  cin_.theta_t = at3(in_.theta_t);
  if (const SafetyFeedForward* ff = in_.ff) {
    const double g = rate_;
    if (ff->q_dot_t) cin_.q_dot_t = g * at6(ff->q_dot_t);
    if (ff->q_ddot_t) cin_.q_ddot_t = (g * g) * at6(ff->q_ddot_t);
    if (ff->theta_dot_t) cin_.theta_dot_t = g * at3(ff->theta_dot_t);
    if (ff->theta_ddot_t) cin_.theta_ddot_t = (g * g) * at3(ff->theta_ddot_t);
  }
  return ctrl_.step(cin_, out_);
}

void LoopAdapter<Controller>::log(int k, const LoopLog& log) const noexcept {
  const ControlInfo& info = out_.info;
  put(log.q_d, k, out_.q_d);
  put(log.q_dot_d, k, out_.q_dot_d);
  if (log.h_min) log.h_min[k] = info.h_min;
  if (log.h_pair) {
    log.h_pair[2 * k] = info.h_min_robot;
    log.h_pair[2 * k + 1] = info.h_min_obstacle;
  }
  if (log.slack) log.slack[k] = info.slack;
  if (log.rows) {
    log.rows[3 * k] = info.barrier_rows;
    log.rows[3 * k + 1] = info.active_rows;
    log.rows[3 * k + 2] = info.qp_iterations;
  }
  if (log.tracking) {
    log.tracking[3 * k] = info.reference_limited ? 1 : 0;
    log.tracking[3 * k + 1] = info.thrust_limits_active;
    log.tracking[3 * k + 2] = info.outside_envelope ? 1 : 0;
  }
  if (log.timing) {
    std::int64_t* tm = log.timing + 5 * k;
    tm[0] = info.t_proxy_ns;
    tm[1] = info.t_assembly_ns;
    tm[2] = info.t_qp_ns;
    tm[3] = info.t_inner_ns;
    tm[4] = info.t_total_ns;
  }
  if (log.mode) {
    log.mode[2 * k] = static_cast<std::int32_t>(info.mode);
    log.mode[2 * k + 1] = static_cast<std::int32_t>(info.hold_reason);
  }
  put(log.error_bound, k, info.error_bound);
}

bool LoopAdapter<Controller>::next(int k) noexcept {
  SafetyGovernor* g = in_.gov;
  if (!g) {
    tau_ += 1.0;
    return true;
  }
  const int n = in_.n;
  if (g->tau) g->tau[k] = tau_;
  const double e = (cin_.q_t.head<3>() - cin_.q.head<3>()).norm();
  rate_ = std::min(1.0, std::max(0.0, (g->error_stop - e) / (g->error_stop - g->error_full)));
  if (!std::isfinite(rate_)) rate_ = 0.0;  // a NaN measurement stops the clock
  if (k >= n - 1 && tau_ >= n - 1) return false;
  tau_ = std::min(tau_ + rate_, static_cast<double>(n - 1));
  return true;
}

void LoopAdapter<Controller>::finish(int steps) noexcept {
  if (in_.gov) in_.gov->steps = steps;
}

// ---------------------------------------------------------------- entry points
Status run_dob_loop(Plant& plant, DobController& ctrl, int n, const double* q_d, const double* q_dot_d,
                    const double* theta_d, const LoopLog& log) noexcept {
  return run_loop(plant, ctrl, DobReferences{n, q_d, q_dot_d, theta_d}, log);
}

Status run_safety_loop(Plant& plant, Controller& ctrl, int n, const double* q_t, const double* theta_t,
                       const LoopLog& log, const double* appear_time, const SafetyFeedForward* ff,
                       SafetyGovernor* gov) noexcept {
  return run_loop(plant, ctrl, SafetyTargets{n, q_t, theta_t, appear_time, ff, gov}, log);
}

}  // namespace sqam::sim
