// Bindings of the safety-critical controller (controller.hpp) and its closed loop
// (controlled_loop.hpp). Numpy in, numpy/dicts out; set-up errors raise ValueError.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <sqam/controlled_loop.hpp>
#include <sqam/controller.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <tuple>
#include <vector>

#include "arrays.hpp"
#include "bind.hpp"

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

/// The controller plus the obstacle list, owned on the heap (the object is ~200 kB).
struct PyController {
  std::unique_ptr<Controller> c = std::make_unique<Controller>();
};

#define SQAM_DEF_SAFETY(name) cls.def_readwrite(#name, &SafetySettings::name);
#define SQAM_NAME_SAFETY(name) names.append(#name);

// Registration in pieces, called in this order by bind_control.

/// SafetySettings, the obstacle capacity and the DOB error-bound functions (dob_bound.hpp).
void bind_safety(py::module_& m) {
  {
    py::class_<SafetySettings> cls(m, "SafetySettings", "Outer-loop settings beyond Table 2 (controller.hpp)");
    cls.def(py::init<>());
    py::list names;
    SQAM_SAFETY_FIELDS(SQAM_DEF_SAFETY)
    SQAM_SAFETY_FIELDS(SQAM_NAME_SAFETY)
    cls.attr("_fields") = py::tuple(names);
    cls.def("validate", [](const SafetySettings& s) { raise_if(validate(s), "SafetySettings"); });
  }
  m.attr("MAX_OBSTACLES") = kMaxObstacles;
  m.def("dob_error_gain", [](double eps, double a0, double a1, double rate_max, double range, double dt) {
    const double k = dob_error_gain(eps, a0, a1, rate_max, range, dt);
    if (std::isnan(k))
      throw py::value_error("dob_error_gain: eps, a0, a1, dt must be > 0 and rate_max, range >= 0 (got eps=" +
                            std::to_string(eps) + ", a0=" + std::to_string(a0) + ", a1=" + std::to_string(a1) +
                            ", rate_max=" + std::to_string(rate_max) + ", range=" + std::to_string(range) +
                            ", dt=" + std::to_string(dt) + ")");
    return k;
  }, py::arg("eps"), py::arg("a0"), py::arg("a1"), py::arg("rate_max"), py::arg("range"), py::arg("dt"),
     "kappa of the DOB error bound (dob_bound.hpp, MATH.md 11) for one axis.");
  m.def("dob_error_l1", [](double eps, double a0, double a1) {
    const double k = dob_error_l1(eps, a0, a1);
    if (std::isnan(k)) throw py::value_error("dob_error_l1: eps, a0, a1 must be > 0");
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
        if (obs.size() > std::size_t(kMaxObstacles))
          throw py::value_error("set_obstacles: at most " + std::to_string(kMaxObstacles) + " obstacles");
        std::vector<Obstacle> o(obs.size());
        for (std::size_t j = 0; j < obs.size(); ++j) {
          o[j].shape = obs[j].first;
          o[j].pose = pose_of(obs[j].second, "obstacle pose");
        }
        raise_if(p.c->set_obstacles(o.data(), int(o.size())), "set_obstacles");
      }, py::arg("obstacles"), "List of (Superquadric3, 4x4 world pose).")
      .def("set_obstacle_enabled", [](PyController& p, int j, bool on) {
        if (p.c->set_obstacle_enabled(j, on) != Error::None)
          throw py::index_error("set_obstacle_enabled: obstacle index " + std::to_string(j) + " not in [0, " +
                                std::to_string(p.c->num_obstacles()) + ")");
      }, py::arg("obstacle"), py::arg("enabled"),
         "Enable/disable an obstacle slot (real-time safe; a disabled obstacle is ignored by step()).")
      .def("obstacle_enabled", [](const PyController& p, int j) {
        if (j < 0 || j >= p.c->num_obstacles()) throw py::index_error("obstacle index");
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
        const Error e = p.c->reset(vec<6>(q, "q"), vec<6>(qd, "q_dot"), vec<3>(th, "theta"),
                                   vec<3>(thd, "theta_dot"), ph);
        if (e != Error::None) throw py::value_error(std::string("Controller.reset: ") + to_string(e));
      }, py::arg("q"), py::arg("q_dot"), py::arg("theta"), py::arg("theta_dot"), py::arg("tau_hold") = py::none())
      .def("set_references", [](PyController& p, const py::handle& q_d, const py::handle& th_d, const py::handle& thd_d) {
        const Error e = p.c->set_references(vec<6>(q_d, "q_d"), vec<3>(th_d, "theta_d"), vec<3>(thd_d, "theta_dot_d"));
        if (e != Error::None) throw py::value_error(std::string("Controller.set_references: ") + to_string(e));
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
          for (const auto& h : poses) P.push_back(pose_of(h, "obstacle pose"));
          if (int(P.size()) != p.c->num_obstacles()) throw py::value_error("obstacle_poses: one pose per obstacle");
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
        if (i < 0 || i >= kNumRobotSQs || j < 0 || j >= p.c->num_obstacles()) throw py::index_error("pair index");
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
        if (j < 0 || j >= p.c->num_obstacles()) throw py::index_error("obstacle index");
        return pose_array(p.c->obstacle(j).pose);
      });
}

/// The full controller's closed loop around the plant (controlled_loop.hpp).
void bind_controlled_loop(py::module_& m) {
  m.def("run_controlled_loop", [](Plant& plant, PyController& pc, const Arr& q_t, const Arr& th_t,
                                  const py::object& appear, const py::object& q_dot_t, const py::object& q_ddot_t,
                                  const py::object& th_dot_t, const py::object& th_ddot_t,
                                  const py::object& governor) {
    const py::ssize_t n = q_t.ndim() == 2 ? q_t.shape(0) : -1;
    if (n < 1 || q_t.shape(1) != 6) throw py::value_error("q_t: expected shape (n, 6)");
    if (th_t.ndim() != 2 || th_t.shape(0) != n || th_t.shape(1) != 3) throw py::value_error("theta_t: expected shape (n, 3)");
    // Optional feed-forward arrays: None = zero, else (n, 6) / (n, 3), finite.
    auto ff_array = [&](const py::object& o, py::ssize_t w, const char* name) -> Arr {
      if (o.is_none()) return Arr(std::vector<py::ssize_t>{0, w});
      Arr a = Arr::ensure(o);
      if (!a || a.ndim() != 2 || a.shape(0) != n || a.shape(1) != w)
        throw py::value_error(std::string(name) + ": expected shape (" + std::to_string(n) + ", " + std::to_string(w) + ")");
      for (py::ssize_t k = 0; k < n * w; ++k)
        if (!std::isfinite(a.data()[k]))
          throw py::value_error(std::string(name) + "[" + std::to_string(k / w) + ", " + std::to_string(k % w) +
                                "] = " + std::to_string(a.data()[k]) + " is not finite");
      return a;
    };
    const Arr f_qd = ff_array(q_dot_t, 6, "q_dot_t"), f_qdd = ff_array(q_ddot_t, 6, "q_ddot_t"),
              f_thd = ff_array(th_dot_t, 3, "theta_dot_t"), f_thdd = ff_array(th_ddot_t, 3, "theta_ddot_t");
    ControlledLoopFeedForward ff;
    ff.q_dot_t = f_qd.size() ? f_qd.data() : nullptr;  // size 0: None
    ff.q_ddot_t = f_qdd.size() ? f_qdd.data() : nullptr;
    ff.theta_dot_t = f_thd.size() ? f_thd.data() : nullptr;
    ff.theta_ddot_t = f_thdd.size() ? f_thdd.data() : nullptr;
    std::vector<double> appear_time;
    if (!appear.is_none()) {
      Arr a = Arr::ensure(appear);
      if (!a || a.ndim() != 1 || a.shape(0) != pc.c->num_obstacles())
        throw py::value_error("appear_time: expected one time per obstacle (" + std::to_string(pc.c->num_obstacles()) + ")");
      for (py::ssize_t j = 0; j < a.shape(0); ++j) {
        if (std::isnan(a.data()[j]))
          throw py::value_error("appear_time[" + std::to_string(j) + "] is NaN (use inf for never)");
        appear_time.push_back(a.data()[j]);
      }
    }
    // Optional governor (error_full, error_stop, n_max): the logs hold n_max rows, trimmed to the steps run.
    ControlledLoopGovernor gov;
    const bool governed = !governor.is_none();
    if (governed) {
      auto g = governor.cast<std::tuple<double, double, int>>();
      gov.error_full = std::get<0>(g);
      gov.error_stop = std::get<1>(g);
      gov.n_max = std::get<2>(g);
      if (!(gov.error_full >= 0.0) || !std::isfinite(gov.error_full))
        throw py::value_error("governor error_full = " + std::to_string(gov.error_full) + ": expected a finite value >= 0 [m]");
      if (!(gov.error_stop > gov.error_full) || !std::isfinite(gov.error_stop))
        throw py::value_error("governor error_stop = " + std::to_string(gov.error_stop) + ": expected finite and > error_full [m]");
      if (gov.n_max < n)
        throw py::value_error("governor n_max = " + std::to_string(gov.n_max) + ": expected >= the " + std::to_string(n) + " target samples");
    }
    const py::ssize_t n_rows = governed ? py::ssize_t(gov.n_max) : n;
    py::array_t<double> tau_log(n_rows);
    gov.tau = tau_log.mutable_data();
    auto m6 = [&] { return py::array_t<double>({n_rows, py::ssize_t(6)}); };
    auto m3 = [&] { return py::array_t<double>({n_rows, py::ssize_t(3)}); };
    py::array_t<double> t(n_rows), q = m6(), qd = m6(), th = m3(), thd = m3(), th_d = m3(), q_d = m6(), qd_d = m6(),
                        T_cmd = m6(), T = m6(), h_min(n_rows), slack(n_rows);
    py::array_t<std::int32_t> h_pair({n_rows, py::ssize_t(2)}), status(n_rows), error(n_rows),
        rows({n_rows, py::ssize_t(3)}), tracking({n_rows, py::ssize_t(3)});
    py::array_t<std::int64_t> timing({n_rows, py::ssize_t(5)});
    py::array_t<std::int32_t> mode({n_rows, py::ssize_t(2)});
    py::array_t<double> ebound({n_rows, py::ssize_t(6)});
    ControlledLoopLog log;
    log.t = t.mutable_data();
    log.q = q.mutable_data();
    log.q_dot = qd.mutable_data();
    log.theta = th.mutable_data();
    log.theta_dot = thd.mutable_data();
    log.theta_d = th_d.mutable_data();
    log.q_d = q_d.mutable_data();
    log.q_dot_d = qd_d.mutable_data();
    log.T_cmd = T_cmd.mutable_data();
    log.T = T.mutable_data();
    log.h_min = h_min.mutable_data();
    log.h_pair = h_pair.mutable_data();
    log.slack = slack.mutable_data();
    log.status = status.mutable_data();
    log.error = error.mutable_data();
    log.rows = rows.mutable_data();
    log.tracking = tracking.mutable_data();
    log.timing = timing.mutable_data();
    log.mode = mode.mutable_data();
    log.error_bound = ebound.mutable_data();
    Status st;
    {
      py::gil_scoped_release nogil;
      st = run_controlled_loop(plant, *pc.c, int(n), q_t.data(), th_t.data(), log,
                               appear_time.empty() ? nullptr : appear_time.data(), &ff, governed ? &gov : nullptr);
    }
    py::dict d;
    d["t"] = t; d["q"] = q; d["q_dot"] = qd; d["theta"] = th; d["theta_dot"] = thd; d["theta_d"] = th_d;
    d["q_d"] = q_d; d["q_dot_d"] = qd_d; d["T_cmd"] = T_cmd; d["T"] = T; d["h_min"] = h_min; d["h_pair"] = h_pair;
    d["slack"] = slack; d["status"] = status; d["error"] = error; d["rows"] = rows; d["tracking"] = tracking;
    d["timing_ns"] = timing;
    d["mode"] = mode;
    d["error_bound"] = ebound;
    d["worst_status"] = st;
    if (governed) {
      d["target_index"] = tau_log;
      d["steps"] = gov.steps;  // rows beyond are unset: the caller trims to [:steps]
    }
    return d;
  }, py::arg("plant"), py::arg("controller"), py::arg("q_t"), py::arg("theta_t"), py::arg("appear_time") = py::none(),
     py::arg("q_dot_t") = py::none(), py::arg("q_ddot_t") = py::none(), py::arg("theta_dot_t") = py::none(),
     py::arg("theta_ddot_t") = py::none(), py::arg("governor") = py::none(),
     "Plant + Controller.step at the control rate (one C++ call); dict of numpy logs. appear_time: one time "
     "per obstacle [s] before which the controller does not see it (None: all from the start). q_dot_t, "
     "q_ddot_t (n, 6), theta_dot_t, theta_ddot_t (n, 3): the targets' feed-forward (None: zero). governor: "
     "None or (error_full [m], error_stop [m], n_max): the targets' time governor (controlled_loop.hpp); then "
     "the logs have n_max rows of which the first d['steps'] are set, and d['target_index'] is tau.");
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
  bind_controlled_loop(m);
  bind_controller_timing(m);
}

}  // namespace sqam::bind
