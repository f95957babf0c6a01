// Bindings of the safety-critical controller (controller.hpp; its closed loop around the plant:
// bind_sim.cpp). Numpy in, numpy/dicts out; set-up errors raise ValueError.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <sqam/controller.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <tuple>
#include <vector>

#include "arrays.hpp"
#include "bind.hpp"
#include "py_controller.hpp"

namespace sqam::bind {
namespace {

py::dict info_dict(const ControlInfo& i) {
  py::dict d;
  d["status"] = i.status;
  d["error"] = i.error;
  d["qp_status"] = i.qp_status;
  d["source"] = std::string(to_string(i.source));
  d["h_min"] = i.h_min;
  d["h_min_pair"] = py::make_tuple(i.h_min_robot, i.h_min_obstacle);
  d["pairs_evaluated"] = i.pairs_evaluated;
  d["barrier_rows"] = i.barrier_rows;
  d["active_rows"] = i.active_rows;
  d["relaxed_rows"] = i.relaxed_rows;
  d["slack"] = i.slack;
  d["qp_iterations"] = i.qp_iterations;
  d["proxy_iterations"] = i.proxy_iterations;
  d["proxy_cold_solves"] = i.proxy_cold_solves;
  d["proxy_warm_solves"] = i.proxy_warm_solves;
  d["pairs_waiting"] = i.pairs_waiting;
  d["reference_limited"] = i.reference_limited;
  d["bands_released"] = i.bands_released;
  d["thrust_limits_active"] = i.thrust_limits_active;
  d["outside_envelope"] = i.outside_envelope;
  d["error_bound"] = Vec6(i.error_bound);
  d["mode"] = std::string(to_string(i.mode));
  d["hold_reason"] = std::string(to_string(i.hold_reason));
  py::dict t;
  t["proxies"] = i.t_proxy_ns;
  t["assembly"] = i.t_assembly_ns;
  t["qp"] = i.t_qp_ns;
  t["inner_loop"] = i.t_inner_ns;
  t["total"] = i.t_total_ns;
  d["timing_ns"] = t;
  return d;
}

// Registration in pieces, called in this order by bind_control.

/// SafetySettings, the obstacle capacity and the DOB error-bound functions (dob_bound.hpp).
void bind_safety(py::module_& m) {
  bind_settings<SafetySettings>(m, "SafetySettings", "Outer-loop settings beyond Table 2 (controller.hpp)",
                                [](auto& cls, py::list& names) {
                                  using T = SafetySettings;
                                  SQAM_SAFETY_FIELDS(SQAM_DEF_FIELD)
                                  SQAM_SAFETY_FIELDS(SQAM_NAME_FIELD)
                                  cls.def("validate", [](const T& s) { raise_if(validate(s), "SafetySettings"); });
                                });
  m.attr("MAX_OBSTACLES") = kMaxObstacles;
  m.def("dob_error_gain", [](double eps, double a0, double a1, double rate_max, double range, double dt) {
    const double k = dob_error_gain(eps, a0, a1, rate_max, range, dt);
    if (std::isnan(k))
      fail("dob_error_gain: eps, a0, a1, dt must be > 0 and rate_max, range >= 0 (got eps=", eps, ", a0=", a0,
           ", a1=", a1, ", rate_max=", rate_max, ", range=", range, ", dt=", dt, ")");
    return k;
  }, py::arg("eps"), py::arg("a0"), py::arg("a1"), py::arg("rate_max"), py::arg("range"), py::arg("dt"),
     "kappa of the DOB error bound (dob_bound.hpp, MATH.md 11) for one axis.");
  m.def("dob_error_l1", [](double eps, double a0, double a1) {
    const double k = dob_error_l1(eps, a0, a1);
    if (std::isnan(k)) fail("dob_error_l1: eps, a0, a1 must be > 0 (got eps=", eps, ", a0=", a0, ", a1=", a1, ")");
    return k;
  }, py::arg("eps"), py::arg("a0"), py::arg("a1"), "||h||_1 of the DOB's error impulse response (one axis).");
}

/// ControllerCore: construction, obstacles, reset, references and the step.
void def_controller_step(py::class_<PyController>& cls) {
  cls
      .def(py::init([](const AMSettings& s, const SafetySettings& safety) {
        PyController p;
        raise_if(p.c->init(s, safety), "Controller");
        return p;
      }), py::arg("settings"), py::arg_v("safety", SafetySettings{}, "SafetySettings()"))
      .def("set_obstacles", [](PyController& p, const std::vector<std::pair<Superquadric3, py::object>>& obs) {
        if (obs.size() > std::size_t(kMaxObstacles)) fail("set_obstacles: at most ", kMaxObstacles, " obstacles, got ", obs.size());
        std::vector<Obstacle> o(obs.size());
        for (std::size_t j = 0; j < obs.size(); ++j) {
          o[j].shape = obs[j].first;
          o[j].pose = pose_of<3>(obs[j].second, "set_obstacles: obstacles", {py::ssize_t(j)});
        }
        raise_if(p.c->set_obstacles(o.data(), int(o.size())), "set_obstacles");
      }, py::arg("obstacles"), "List of (Superquadric3, 4x4 world pose).")
      .def("set_obstacle_enabled", [](PyController& p, int j, bool on) {
        if (p.c->set_obstacle_enabled(j, on) != Error::None)
          fail<py::index_error>("set_obstacle_enabled: obstacle index ", j, " not in [0, ", p.c->num_obstacles(), ")");
      }, py::arg("obstacle"), py::arg("enabled"),
         "Enable/disable an obstacle slot (real-time safe; a disabled obstacle is ignored by step()).")
      .def("obstacle_enabled", [](const PyController& p, int j) {
        if (j < 0 || j >= p.c->num_obstacles()) fail<py::index_error>("obstacle index ", j, " not in [0, ", p.c->num_obstacles(), ")");
        return p.c->obstacle_enabled(j);
      }, py::arg("obstacle"))
      .def("reset", [](PyController& p, const py::handle& q, const py::handle& qd, const py::handle& th,
                       const py::handle& thd, const py::object& hold) {
        Vec6 tau;
        const Vec6* ph = nullptr;
        if (!hold.is_none()) {
          tau = vec<6>(hold, "tau_hold");
          ph = &tau;
        }
        raise_error(p.c->reset(vec<6>(q, "q"), vec<6>(qd, "q_dot"), vec<3>(th, "theta"), vec<3>(thd, "theta_dot"), ph),
                    "Controller.reset");
      }, py::arg("q"), py::arg("q_dot"), py::arg("theta"), py::arg("theta_dot"), py::arg("tau_hold") = py::none())
      .def("set_references", [](PyController& p, const py::handle& q_d, const py::handle& th_d, const py::handle& thd_d) {
        raise_error(p.c->set_references(vec<6>(q_d, "q_d"), vec<3>(th_d, "theta_d"), vec<3>(thd_d, "theta_dot_d")),
                    "Controller.set_references");
      }, py::arg("q_d"), py::arg("theta_d"), py::arg("theta_dot_d"))
      .def("step", [](PyController& p, const py::handle& q, const py::handle& qd, const py::handle& th,
                      const py::handle& thd, const py::handle& q_t, const py::handle& th_t, const py::object& poses,
                      const py::object& q_dot_t, const py::object& q_ddot_t, const py::object& th_dot_t,
                      const py::object& th_ddot_t) {
        ControlInput in;
        in.q = vec<6>(q, "q");
        in.q_dot = vec<6>(qd, "q_dot");
        in.theta = vec<3>(th, "theta");
        in.theta_dot = vec<3>(thd, "theta_dot");
        in.q_t = vec<6>(q_t, "q_t");
        in.theta_t = vec<3>(th_t, "theta_t");
        if (!q_dot_t.is_none()) in.q_dot_t = vec<6>(q_dot_t, "q_dot_t");
        if (!q_ddot_t.is_none()) in.q_ddot_t = vec<6>(q_ddot_t, "q_ddot_t");
        if (!th_dot_t.is_none()) in.theta_dot_t = vec<3>(th_dot_t, "theta_dot_t");
        if (!th_ddot_t.is_none()) in.theta_ddot_t = vec<3>(th_ddot_t, "theta_ddot_t");
        std::vector<Pose3> P;
        if (!poses.is_none()) {
          for (const auto& h : poses) P.push_back(unchecked_pose3(h, "obstacle_poses", py::ssize_t(P.size())));
          if (int(P.size()) != p.c->num_obstacles())
            fail("obstacle_poses: one pose per obstacle (", p.c->num_obstacles(), "), got ", P.size());
          in.obstacle_poses = P.data();
        }
        ControlOutput out;
        p.c->step(in, out);
        py::dict d;
        d["thrust"] = Vec6(out.thrust);
        d["theta_d"] = Vec3(out.theta_d);
        d["theta_dot_d"] = Vec3(out.theta_dot_d);
        d["theta_ddot_d"] = Vec3(out.theta_ddot_d);
        d["q_d"] = Vec6(out.q_d);
        d["q_dot_d"] = Vec6(out.q_dot_d);
        d["tau"] = Vec6(out.tau);
        d["d_hat"] = Vec6(out.d_hat);
        d["info"] = info_dict(out.info);
        return d;
      }, py::arg("q"), py::arg("q_dot"), py::arg("theta"), py::arg("theta_dot"), py::arg("q_t"), py::arg("theta_t"),
         py::arg("obstacle_poses") = py::none(), py::arg("q_dot_t") = py::none(), py::arg("q_ddot_t") = py::none(),
         py::arg("theta_dot_t") = py::none(), py::arg("theta_ddot_t") = py::none());
}

/// ControllerCore: the pairs, the QP, the supervisor's state and the settings (introspection).
void def_controller_state(py::class_<PyController>& cls) {
  cls
      .def("pair", [](const PyController& p, int i, int j) {
        if (i < 0 || i >= kNumRobotSQs || j < 0 || j >= p.c->num_obstacles())
          fail<py::index_error>("pair index (", i, ", ", j, ") not in [0, ", kNumRobotSQs, ") x [0, ", p.c->num_obstacles(), ")");
        const PairTerms& t = p.c->pair(i, j);
        py::dict d;
        d["evaluated"] = t.evaluated;
        d["in_qp"] = t.in_qp;
        d["conservative"] = t.conservative;
        d["h"] = t.h;
        d["h_dot"] = t.h_dot;
        d["h_ddot_bias"] = t.h_ddot_bias;
        d["b_co"] = t.b_co;
        d["sigma"] = t.sigma;
        d["point_local"] = Vec3(t.point_local);
        d["delta_x"] = Vec3(t.delta_x);
        d["grad_h"] = Vec3(t.grad_h);
        d["A_dx"] = Mat39(t.A_dx);
        d["A_co"] = Eigen::Matrix<double, 1, 9>(t.A_co);
        return d;
      }, py::arg("robot_sq"), py::arg("obstacle"), "Terms of the pair's HOCBF row from the last step.")
      .def("qp", [](const PyController& p) {
        const auto& P = p.c->qp_problem();
        const int n = P.n, mm = P.m;
        Eigen::MatrixXd G = P.G.topLeftCorner(mm, n);
        Eigen::VectorXd h = P.h.head(mm), r1 = Eigen::VectorXd::Zero(mm), r2 = Eigen::VectorXd::Zero(mm);
        for (int r = 0; r < mm; ++r)  // the controller's rows share one penalty pair (ControlQP)
          if (P.soft[r]) r1[r] = P.penalty_l1(r), r2[r] = P.penalty_l2(r);
        std::vector<bool> soft(P.soft.begin(), P.soft.begin() + mm);
        std::vector<int> pairs(mm, -1);
        for (int r = kThrustRows; r < mm; ++r) pairs[r] = p.c->row_pair(r);
        py::dict d;
        d["P_diag"] = Eigen::VectorXd(P.P.diagonal().head(n));
        d["q"] = Eigen::VectorXd(P.q.head(n));
        d["G"] = G;
        d["h"] = h;
        d["soft"] = soft;
        d["rho_linear"] = r1;
        d["rho_quadratic"] = r2;
        d["row_pair"] = pairs;
        d["has_bounds"] = P.has_bounds;  // the attitude / altitude bands (hard, on q_dot_d's z, roll, pitch)
        d["lb"] = Eigen::VectorXd(P.lb.head(n));
        d["ub"] = Eigen::VectorXd(P.ub.head(n));
        return d;
      }, "The QP of the last step: rows 0..11 thrust limits, then normalized HOCBF rows; simple bounds "
         "lb <= x <= ub when has_bounds (the attitude / altitude bands).")
      .def("safe_thrust", [](const PyController& p, const py::handle& phi) { return Vec6(p.c->safe_thrust(vec<3>(phi, "phi"))); })
      .def_property_readonly("mode", [](const PyController& p) { return std::string(to_string(p.c->mode())); })
      .def_property_readonly("hold_reason", [](const PyController& p) { return std::string(to_string(p.c->hold_reason())); })
      .def_property_readonly("hold_pose", [](const PyController& p) { return Vec6(p.c->hold_pose()); })
      .def("request_hold", [](PyController& p) { p.c->request_hold(); }, "Enter Hold at the next step.")
      .def("resume", [](PyController& p) { p.c->resume(); }, "Leave Hold (references reset at the next step's state).")
      .def_property_readonly("error_bound_kappa", [](const PyController& p) { return Vec6(p.c->error_bound().kappa()); })
      .def_property_readonly("dt", [](const PyController& p) { return p.c->dt(); })
      .def_property_readonly("num_obstacles", [](const PyController& p) { return p.c->num_obstacles(); })
      .def_property_readonly("model", [](const PyController& p) { return p.c->model(); })
      .def_property_readonly("safety", [](const PyController& p) { return p.c->safety(); })
      .def("set_safety", [](PyController& p, const SafetySettings& s) { raise_if(p.c->set_safety(s), "set_safety"); },
           py::arg("safety"), "Replace the safety settings (validated; re-derives the QP cap, the error bound, the skip distances).")
      .def_property_readonly("skip_distance", [](const PyController& p) { return p.c->last_skip_distance(); })
      .def_property("dob_enabled", [](const PyController& p) { return p.c->dob().dob_enabled(); },
                    [](PyController& p, bool on) { p.c->set_dob_enabled(on); })
      .def("obstacle_pose", [](const PyController& p, int j) {
        if (j < 0 || j >= p.c->num_obstacles()) fail<py::index_error>("obstacle index ", j, " not in [0, ", p.c->num_obstacles(), ")");
        return pose_array(p.c->obstacle(j).pose);
      });
}

/// Timing helper of benchmarks/bench_controller.py.
void bind_controller_timing(py::module_& m) {
  m.def("bench_controller", [](PyController& pc, int n, double amplitude) {
    // A synthetic motion near hover (sway, arm swing), timed inside C++ (steady_clock).
    py::array_t<std::int64_t> out({py::ssize_t(n), py::ssize_t(5)});
    std::int64_t* o = out.mutable_data();
    Controller& c = *pc.c;
    Vec6 q0;
    q0 << 0, 0, 1, 0, 0, 0;
    c.reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero());
    {
      py::gil_scoped_release nogil;
      ControlInput in;
      ControlOutput res;
      for (int k = 0; k < n; ++k) {
        const double s = std::sin(1e-3 * k), co = std::cos(1e-3 * k);
        in.q = q0;
        in.q[0] = amplitude * s;
        in.q_dot[0] = amplitude * co;
        in.q[5] = 0.2 * s;
        in.q_dot[5] = 0.2 * co;
        in.theta[0] = 0.6 * std::sin(2e-3 * k);
        in.theta_dot[0] = 1.2 * std::cos(2e-3 * k);
        in.q_t = q0;
        in.q_t[1] = amplitude;
        const auto t0 = std::chrono::steady_clock::now();
        c.step(in, res);
        const auto t1 = std::chrono::steady_clock::now();
        o[5 * k + 0] = res.info.t_proxy_ns;
        o[5 * k + 1] = res.info.t_assembly_ns;
        o[5 * k + 2] = res.info.t_qp_ns;
        o[5 * k + 3] = res.info.t_inner_ns;
        o[5 * k + 4] = std::chrono::duration_cast<std::chrono::nanoseconds>(t1 - t0).count();
      }
    }
    return out;
  }, py::arg("controller"), py::arg("n"), py::arg("amplitude") = 0.3,
     "Per-step times [ns] (n, 5): proxies, assembly, QP, inner loop, whole step (outer clock).");
}

}  // namespace

void bind_control(py::module_& m) {
  bind_safety(m);
  py::class_<PyController> cls(m, "ControllerCore", "Safety-critical controller (eq. 15, 18, 21, 22)");
  def_controller_step(cls);
  def_controller_state(cls);
  bind_controller_timing(m);
}

}  // namespace sqam::bind
