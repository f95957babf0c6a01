// Closed loop: Plant + Controller::step at the control rate.
#include <sqam/controlled_loop.hpp>

#include <Eigen/Geometry>

#include <cmath>

namespace sqam {

Status run_controlled_loop(Plant& plant, Controller& ctrl, int n, const double* q_t, const double* theta_t,
                           const ControlledLoopLog& log, const double* appear_time,
                           const ControlledLoopFeedForward* ff) noexcept {
  const double dt = ctrl.dt();
  const int sub = ctrl.model().settings().plant.substeps;
  Status worst = Status::Solved;
  ControlInput in;
  ControlOutput out;
  const int n_obs = ctrl.num_obstacles();
  for (int k = 0; k < n; ++k) {
    if (appear_time)
      for (int j = 0; j < n_obs; ++j) ctrl.set_obstacle_enabled(j, plant.time() >= appear_time[j]);
    plant.measure(in.q, in.q_dot);
    const PlantState& s = plant.state();
    in.theta = s.theta;
    in.theta_dot = s.theta_dot;
    in.q_t = Eigen::Map<const Vec6>(q_t + 6 * k);
    in.theta_t = Eigen::Map<const Vec3>(theta_t + 3 * k);
    if (ff) {
      if (ff->q_dot_t) in.q_dot_t = Eigen::Map<const Vec6>(ff->q_dot_t + 6 * k);
      if (ff->q_ddot_t) in.q_ddot_t = Eigen::Map<const Vec6>(ff->q_ddot_t + 6 * k);
      if (ff->theta_dot_t) in.theta_dot_t = Eigen::Map<const Vec3>(ff->theta_dot_t + 3 * k);
      if (ff->theta_ddot_t) in.theta_ddot_t = Eigen::Map<const Vec3>(ff->theta_ddot_t + 3 * k);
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
  }
  return worst;
}

}  // namespace sqam
