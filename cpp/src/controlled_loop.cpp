// Closed loop: Plant + Controller::step at the control rate.
#include <sqam/controlled_loop.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>

namespace sqam {

Status run_controlled_loop(Plant& plant, Controller& ctrl, int n, const double* q_t, const double* theta_t,
                           const ControlledLoopLog& log, const double* appear_time,
                           const ControlledLoopFeedForward* ff, ControlledLoopGovernor* gov) noexcept {
  const double dt = ctrl.dt();
  if (gov && !(gov->error_full >= 0.0 && gov->error_stop > gov->error_full && gov->n_max >= n)) return Status::InvalidInput;
  const int n_run = gov ? gov->n_max : n;
  double tau = 0.0;   // governed target index (== k without a governor or while on track)
  double rate = 1.0;  // the governor's g of the last step: the targets' clock rate
  const int sub = ctrl.model().settings().plant.substeps;
  Status worst = Status::Solved;
  ControlInput in;
  ControlOutput out;
  const int n_obs = ctrl.num_obstacles();
  int k = 0;
  for (; k < n_run; ++k) {
    if (appear_time)
      for (int j = 0; j < n_obs; ++j) ctrl.set_obstacle_enabled(j, plant.time() >= appear_time[j]);
    plant.measure(in.q, in.q_dot);
    const PlantState& s = plant.state();
    in.theta = s.theta;
    in.theta_dot = s.theta_dot;
    // Targets at tau: sample i0 blended with i1 by f (f = 0 on track: exactly sample k).
    const int i0 = static_cast<int>(tau);
    const int i1 = i0 + 1 < n ? i0 + 1 : n - 1;
    const double f = tau - i0;
    auto at6 = [&](const double* a) -> Vec6 {
      const Vec6 a0 = Eigen::Map<const Vec6>(a + 6 * i0);
      return f > 0.0 ? Vec6((1.0 - f) * a0 + f * Eigen::Map<const Vec6>(a + 6 * i1)) : a0;
    };
    auto at3 = [&](const double* a) -> Vec3 {
      const Vec3 a0 = Eigen::Map<const Vec3>(a + 3 * i0);
      return f > 0.0 ? Vec3((1.0 - f) * a0 + f * Eigen::Map<const Vec3>(a + 3 * i1)) : a0;
    };
    in.q_t = at6(q_t);
    in.theta_t = at3(theta_t);
    if (ff) {
      const double g = rate;
      if (ff->q_dot_t) in.q_dot_t = g * at6(ff->q_dot_t);
      if (ff->q_ddot_t) in.q_ddot_t = (g * g) * at6(ff->q_ddot_t);
      if (ff->theta_dot_t) in.theta_dot_t = g * at3(ff->theta_dot_t);
      if (ff->theta_ddot_t) in.theta_ddot_t = (g * g) * at3(ff->theta_ddot_t);
    }
    const Status st = ctrl.step(in, out);
    if (st == Status::SolvedRelaxed && worst == Status::Solved) worst = st;
    if (st != Status::Solved && st != Status::SolvedRelaxed &&
        (worst == Status::Solved || worst == Status::SolvedRelaxed))
      worst = st;
    const Mat3 R = Eigen::Quaterniond(s.quat[0], s.quat[1], s.quat[2], s.quat[3]).toRotationMatrix();
    Vec3 phi = euler_zyx(R);
    phi[2] = in.q[5] + std::remainder(phi[2] - in.q[5], 2.0 * kPi);
    Mat3 Qinv;
    Vec3 rates = Vec3::Zero();
    if (euler_rate_matrix_inverse(phi, 1e-9, Qinv) == Error::None) rates = Qinv * s.omega;
    if (log.t) log.t[k] = plant.time();
    if (log.q) Eigen::Map<Vec6>(log.q + 6 * k) << s.p, phi;
    if (log.q_dot) Eigen::Map<Vec6>(log.q_dot + 6 * k) << s.v, rates;
    if (log.theta) Eigen::Map<Vec3>(log.theta + 3 * k) = s.theta;
    if (log.theta_dot) Eigen::Map<Vec3>(log.theta_dot + 3 * k) = s.theta_dot;
    if (log.theta_d) Eigen::Map<Vec3>(log.theta_d + 3 * k) = out.theta_d;
    if (log.q_d) Eigen::Map<Vec6>(log.q_d + 6 * k) = out.q_d;
    if (log.q_dot_d) Eigen::Map<Vec6>(log.q_dot_d + 6 * k) = out.q_dot_d;
    if (log.T_cmd) Eigen::Map<Vec6>(log.T_cmd + 6 * k) = out.thrust;
    if (log.T) Eigen::Map<Vec6>(log.T + 6 * k) = s.thrust;
    if (log.h_min) log.h_min[k] = out.info.h_min;
    if (log.h_pair) {
      log.h_pair[2 * k] = out.info.h_min_robot;
      log.h_pair[2 * k + 1] = out.info.h_min_obstacle;
    }
    if (log.slack) log.slack[k] = out.info.slack;
    if (log.status) log.status[k] = static_cast<std::int32_t>(out.info.status);
    if (log.error) log.error[k] = static_cast<std::int32_t>(out.info.error);
    if (log.rows) {
      log.rows[3 * k] = out.info.barrier_rows;
      log.rows[3 * k + 1] = out.info.active_rows;
      log.rows[3 * k + 2] = out.info.qp_iterations;
    }
    if (log.tracking) {
      log.tracking[3 * k] = out.info.reference_limited ? 1 : 0;
      log.tracking[3 * k + 1] = out.info.thrust_limits_active;
      log.tracking[3 * k + 2] = out.info.outside_envelope ? 1 : 0;
    }
    if (log.timing) {
      std::int64_t* tm = log.timing + 5 * k;
      tm[0] = out.info.t_proxy_ns;
      tm[1] = out.info.t_assembly_ns;
      tm[2] = out.info.t_qp_ns;
      tm[3] = out.info.t_inner_ns;
      tm[4] = out.info.t_total_ns;
    }
    if (log.mode) {
      log.mode[2 * k] = static_cast<std::int32_t>(out.info.mode);
      log.mode[2 * k + 1] = static_cast<std::int32_t>(out.info.hold_reason);
    }
    if (log.error_bound) Eigen::Map<Vec6>(log.error_bound + 6 * k) = out.info.error_bound;
    plant.step(out.thrust, out.theta_d, dt, sub);
    if (!gov) {
      tau += 1.0;
      continue;
    }
    if (gov->tau) gov->tau[k] = tau;
    const double e = (in.q_t.head<3>() - in.q.head<3>()).norm();
    rate = std::min(1.0, std::max(0.0, (gov->error_stop - e) / (gov->error_stop - gov->error_full)));
    if (!std::isfinite(rate)) rate = 0.0;  // a NaN measurement stops the clock
    if (k >= n - 1 && tau >= n - 1) {
      ++k;
      break;
    }
    tau = std::min(tau + rate, static_cast<double>(n - 1));
  }
  if (gov) gov->steps = k;
  return worst;
}

}  // namespace sqam
