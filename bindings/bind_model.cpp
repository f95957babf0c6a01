// Bindings of the aerial-manipulator model, kinematics and DOB inner loop (the plant and the
// closed loops around it: bind_sim.cpp).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <sqam/am_model.hpp>
#include <sqam/dob.hpp>
#include <sqam/kinematics.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "arrays.hpp"
#include "bind.hpp"

namespace sqam::bind {
namespace {

RobotFrame frame_of(const py::object& f) {
  if (py::isinstance<py::str>(f)) {
    const std::string s = f.cast<std::string>();
    if (s == "body") return RobotFrame::Body;
    if (s == "link1") return RobotFrame::Link1;
    if (s == "link2") return RobotFrame::Link2;
    fail("frame: expected 'body', 'link1' or 'link2', got '", s, "'");
  }
  const int k = f.cast<int>();
  if (k < 0 || k > 2) fail("frame: expected 0 (body), 1 (link1) or 2 (link2), got ", k);
  return static_cast<RobotFrame>(k);
}

AerialManipulator make_am(const AMSettings& s) {
  AerialManipulator am;
  raise_if(am.init(s), "AMSettings");
  return am;
}

// Registration in pieces, called in this order by bind_model.

/// The settings structs of config/am.yaml (one class per section) and AMSettings.
void bind_model_settings(py::module_& m) {
  bind_settings<VehicleSettings>(m, "VehicleSettings", "Multirotor settings (SI units, radians)", [](auto& cls, py::list& names) {
    using T = VehicleSettings;
    SQAM_VEHICLE_FIELDS(SQAM_DEF_FIELD)
    SQAM_VEHICLE_FIELDS(SQAM_NAME_FIELD)
  });
  bind_settings<PropellerSettings>(m, "PropellerSettings", "Propeller-disc SQs", [](auto& cls, py::list& names) {
    using T = PropellerSettings;
    SQAM_PROPELLER_FIELDS(SQAM_DEF_FIELD)
    SQAM_PROPELLER_FIELDS(SQAM_NAME_FIELD)
  });
  bind_settings<ArmSettings>(m, "ArmSettings", "3-DOF arm settings (radians)", [](auto& cls, py::list& names) {
    using T = ArmSettings;
    SQAM_ARM_FIELDS(SQAM_DEF_FIELD)
    SQAM_ARM_FIELDS(SQAM_NAME_FIELD)
  });
  bind_settings<ControllerSettings>(m, "ControllerSettings", "Inner/outer-loop gains (Table 2)", [](auto& cls, py::list& names) {
    using T = ControllerSettings;
    SQAM_CONTROLLER_FIELDS(SQAM_DEF_FIELD)
    SQAM_CONTROLLER_FIELDS(SQAM_NAME_FIELD)
  });
  bind_settings<PlannerSettings>(m, "PlannerSettings", "Planner parameters (Table 2)", [](auto& cls, py::list& names) {
    using T = PlannerSettings;
    SQAM_PLANNER_FIELDS(SQAM_DEF_FIELD)
    SQAM_PLANNER_FIELDS(SQAM_NAME_FIELD)
  });
  py::class_<AMSettings>(m, "AMSettings", "Everything config/am.yaml holds")
      .def(py::init<>())
      .def_readwrite("vehicle", &AMSettings::vehicle)
      .def_readwrite("propellers", &AMSettings::propellers)
      .def_readwrite("arm", &AMSettings::arm)
      .def_readwrite("controller", &AMSettings::controller)
      .def_readwrite("planner", &AMSettings::planner)
      .def("validate", [](const AMSettings& s) { raise_if(validate(s), "AMSettings"); });
  m.attr("AMSettings").attr("_fields") = py::make_tuple("vehicle", "propellers", "arm", "controller", "planner");
}

/// The rotation helpers (Euler angles ZYX).
void bind_rotations(py::module_& m) {
  m.def("rotation_zyx", [](const py::handle& phi) { return Mat3(rotation_zyx(finite_vec<3>(phi, "phi"))); }, py::arg("phi"));
  m.def("euler_rate_matrix", [](const py::handle& phi) { return Mat3(euler_rate_matrix(finite_vec<3>(phi, "phi"))); }, py::arg("phi"));
  m.def("euler_rate_matrix_dot", [](const py::handle& phi, const py::handle& phid) {
    return Mat3(euler_rate_matrix_dot(finite_vec<3>(phi, "phi"), finite_vec<3>(phid, "phi_dot")));
  }, py::arg("phi"), py::arg("phi_dot"));
}

/// AerialManipulatorCore: construction, the model's parameters and its dynamics (am_model.hpp).
void def_dynamics(py::class_<AerialManipulator>& cls) {
  cls.def(py::init(&make_am), py::arg("settings"))
      .def_property_readonly("settings", &AerialManipulator::settings)
      .def_property_readonly("mass", &AerialManipulator::mass)
      .def_property_readonly("inertia", [](const AerialManipulator& a) { return Mat3(a.inertia()); })
      .def_property_readonly("Xi", [](const AerialManipulator& a) { return Mat6(a.Xi()); })
      .def_property_readonly("Xi_inv", [](const AerialManipulator& a) { return Mat6(a.Xi_inv()); })
      .def("rotor_position", [](const AerialManipulator& a, int i) { return Vec3(a.rotor_position(i % 6)); })
      .def("rotor_axis", [](const AerialManipulator& a, int i) { return Vec3(a.rotor_axis(i % 6)); })
      .def("mass_matrix", [](const AerialManipulator& a, const py::handle& phi) { return Mat6(a.mass_matrix(finite_vec<3>(phi, "phi"))); }, py::arg("phi"))
      .def("coriolis", [](const AerialManipulator& a, const py::handle& phi, const py::handle& phid) {
        return Vec6(a.coriolis(finite_vec<3>(phi, "phi"), finite_vec<3>(phid, "phi_dot")));
      }, py::arg("phi"), py::arg("phi_dot"))
      .def("gravity", [](const AerialManipulator& a) { return Vec6(a.gravity()); })
      .def("allocation", [](const AerialManipulator& a, const py::handle& phi) { return Mat6(a.allocation(finite_vec<3>(phi, "phi"))); }, py::arg("phi"))
      .def("thrusts", [](const AerialManipulator& a, const py::handle& phi, const py::handle& tau) {
        Vec6 T;
        raise_error(a.thrusts(vec<3>(phi, "phi"), vec<6>(tau, "tau"), T), "thrusts");
        return T;
      }, py::arg("phi"), py::arg("tau"))
      .def("solve_mass", [](const AerialManipulator& a, const py::handle& phi, const py::handle& tau) {
        Vec6 out;
        raise_error(a.solve_mass(vec<3>(phi, "phi"), vec<6>(tau, "tau"), out), "solve_mass");
        return out;
      }, py::arg("phi"), py::arg("tau"));
}

/// AerialManipulatorCore: the kinematics (kinematics.hpp) and the planar model (planar_kinematics).
void def_kinematics(py::class_<AerialManipulator>& cls) {
  cls
      .def("body_poses", [](const AerialManipulator& a, const py::handle& q, const py::handle& th) {
        std::array<Pose3, kNumRobotSQs> P;
        robot_sq_poses(a, finite_vec<6>(q, "q"), finite_vec<3>(th, "theta"), P);
        return pose_stack(P.data(), kNumRobotSQs);
      }, py::arg("q"), py::arg("theta"))
      .def("clearance", [](const AerialManipulator& a, const py::handle& q, const py::handle& th,
                           const std::vector<std::pair<Superquadric3, py::object>>& obs, double exact_below) {
        // robot_clearance at each row of q (N, 6), theta (N, 3)
        const Rows rq = as_rows(q, 6, "q"), rt = as_rows(th, 3, "theta");
        if (rq.n != rt.n) fail("clearance: q has ", rq.n, " rows, theta ", rt.n);
        check_exact_below(exact_below, "clearance");
        std::vector<Superquadric3> S;
        std::vector<Pose3> P;
        obstacles_of(obs, "clearance: obstacles", S, P);
        ClearanceArrays out(rq.n);
        for (py::ssize_t k = 0; k < rq.n; ++k)
          out.set(k, robot_clearance(a, Eigen::Map<const Vec6>(rq.row(k, 6)), Eigen::Map<const Vec3>(rt.row(k, 3)),
                                     S.data(), P.data(), int(S.size()), exact_below));
        return out.dict();
      }, py::arg("q"), py::arg("theta"), py::arg("obstacles"), py::arg("exact_below"),
         "robot_clearance (kinematics.hpp) at each row: dict of distance (N,), pair (N, 2: robot SQ, obstacle; "
         "-1 where a culled bound is the value), point_robot / point_obstacle (N, 3), exact (N,)")
      .def("eef_pose", [](const AerialManipulator& a, const py::handle& q, const py::handle& th) {
        return pose_array(eef_pose(a, finite_vec<6>(q, "q"), finite_vec<3>(th, "theta")));
      }, py::arg("q"), py::arg("theta"))
      .def("point_jacobian", [](const AerialManipulator& a, const py::object& frame, const py::handle& r, const py::handle& q,
                                const py::handle& th, const py::handle& qd, const py::handle& thd) {
        PointKinematics pk;
        raise_error(point_kinematics(a, frame_of(frame), vec<3>(r, "r_local"), vec<6>(q, "q"), vec<3>(th, "theta"),
                                     vec<6>(qd, "q_dot"), vec<3>(thd, "theta_dot"), pk), "point_jacobian");
        return py::make_tuple(Vec3(pk.position), Mat39(pk.J), Vec3(pk.Jdot_xidot));
      }, py::arg("frame"), py::arg("r_local"), py::arg("q"), py::arg("theta"), py::arg("q_dot"), py::arg("theta_dot"))
      .def("path_rows", [](const AerialManipulator& a, const py::handle& xi, const py::handle& d1, const py::handle& d2,
                           const std::string& of) {
        // path_force_rows / path_thrust_rows (kinematics.hpp) at each row of xi, d1, d2 (N, 9)
        if (of != "force" && of != "thrust") fail("path_rows: of = '", of, "' must be 'force' or 'thrust'");
        const Rows r0 = as_rows(xi, 9, "xi"), r1 = as_rows(d1, 9, "d1"), r2 = as_rows(d2, 9, "d2");
        if (r1.n != r0.n || r2.n != r0.n)
          fail("path_rows: xi, d1, d2 have ", r0.n, ", ", r1.n, ", ", r2.n, " rows");
        py::array_t<double> A({r0.n, py::ssize_t(6)}), B({r0.n, py::ssize_t(6)}), C({r0.n, py::ssize_t(6)});
        double *pa = A.mutable_data(), *pb = B.mutable_data(), *pc = C.mutable_data();
        for (py::ssize_t k = 0; k < r0.n; ++k) {
          Vec6 ra, rb, rc;
          const Eigen::Map<const Vec9> x(r0.row(k, 9)), y(r1.row(k, 9)), z(r2.row(k, 9));
          const Error e = of == "force" ? path_force_rows(a, x, y, z, ra, rb, rc) : path_thrust_rows(a, x, y, z, ra, rb, rc);
          if (e != Error::None) raise_error(e, ("path_rows (row " + std::to_string(k) + ")").c_str());
          Eigen::Map<Vec6>(pa + 6 * k) = ra;
          Eigen::Map<Vec6>(pb + 6 * k) = rb;
          Eigen::Map<Vec6>(pc + 6 * k) = rc;
        }
        return py::make_tuple(A, B, C);
      }, py::arg("xi"), py::arg("d1"), py::arg("d2"), py::arg("of") = "thrust",
         "The timing's rows along a path (kinematics.hpp path_force_rows / path_thrust_rows): (A, B, c), each "
         "(N, 6), with the base force (of='force') or the rotor thrusts (of='thrust') = A u + B x + c")
      .def("arm_weight_wrench", [](const AerialManipulator& a, const py::handle& q, const py::handle& th) {
        KinematicsState ks;
        raise_error(kinematics_state(a, vec<6>(q, "q"), vec<3>(th, "theta"), Vec6::Zero(), Vec3::Zero(), ks),
                    "arm_weight_wrench");
        return Vec6(arm_weight_wrench(a, ks));
      }, py::arg("q"), py::arg("theta"),
         "Generalized force [N; N m, Euler-angle coordinates] holding the arm's weight (kinematics.hpp).")
      .def("planar_poses", [](const AerialManipulator& a, const py::handle& z) {
        std::array<Pose2, kNumRobotSQs> P;
        planar_poses(a, finite_vec<5>(z, "z_sys"), P);
        return pose_stack(P.data(), kNumRobotSQs);
      }, py::arg("z_sys"))
      .def("planar_eef", [](const AerialManipulator& a, const py::handle& z) { return Vec3(planar_eef(a, finite_vec<5>(z, "z_sys"))); }, py::arg("z_sys"))
      .def("planar_point_jacobian", [](const AerialManipulator& a, const py::object& frame, const py::handle& r, const py::handle& z) {
        Vec2 pos;
        Mat25 J;
        planar_point(a, frame_of(frame), finite_vec<2>(r, "r_local"), finite_vec<5>(z, "z_sys"), pos, J);
        return py::make_tuple(pos, J);
      }, py::arg("frame"), py::arg("r_local"), py::arg("z_sys"));
}

/// The DOB inner loop on its own (DobController).
void bind_dob(py::module_& m) {
  py::class_<DobOutput>(m, "DobOutput")
      .def_readonly("tau", &DobOutput::tau)
      .def_readonly("thrust", &DobOutput::thrust)
      .def_readonly("d_hat", &DobOutput::d_hat)
      .def_readonly("status", &DobOutput::status)
      .def_readonly("error", &DobOutput::error)
      .def_readonly("saturated", &DobOutput::saturated);

  py::class_<DobController>(m, "DobController", "DOB inner loop of eq. 15 (ZOH-discretized Q-filters)")
      .def(py::init([](const AerialManipulator& a) {
        DobController c;
        raise_if(c.init(a), "DobController");
        return c;
      }), py::arg("model"))
      .def("reset", [](DobController& c, const py::handle& q, const py::handle& qd, const py::object& hold) {
        if (hold.is_none()) raise_error(c.reset(vec<6>(q, "q"), vec<6>(qd, "q_dot")), "DobController.reset");
        else raise_error(c.reset(vec<6>(q, "q"), vec<6>(qd, "q_dot"), vec<6>(hold, "tau_hold")), "DobController.reset");
      }, py::arg("q"), py::arg("q_dot"), py::arg("tau_hold") = py::none(),
         "Filters at rest; with tau_hold, as after a long hold with that generalized force (warm start).")
      .def("step", [](DobController& c, const py::handle& q, const py::handle& qd, const py::handle& q_d, const py::handle& qd_d, double dt) {
        return c.step(vec<6>(q, "q"), vec<6>(qd, "q_dot"), vec<6>(q_d, "q_d"), vec<6>(qd_d, "q_dot_d"), dt);
      }, py::arg("q"), py::arg("q_dot"), py::arg("q_d"), py::arg("q_dot_d"), py::arg("dt"))
      .def_property("dob_enabled", &DobController::dob_enabled, &DobController::set_dob_enabled)
      .def_property_readonly("dt", &DobController::dt)
      .def("Phi", [](const DobController& c, int i) { return Mat2(c.Phi(i % 6)); })
      .def("Gamma", [](const DobController& c, int i) { return Vec2(c.Gamma(i % 6)); })
      .def_property_readonly("q_dob", &DobController::q_dob)
      .def_property_readonly("p_dob", &DobController::p_dob);
}

/// Timing helpers (benchmarks only; no test depends on them).
void bind_model_timing(py::module_& m) {
  m.def("bench_inner_loop", [](DobController& ctrl, int n) {
    py::array_t<double> ns(n);
    double* o = ns.mutable_data();
    Vec6 q = Vec6::Zero(), qd = Vec6::Zero(), q_d = Vec6::Zero(), qdd = Vec6::Zero();
    q[2] = 1.0;
    ctrl.reset(q, qd);
    const double dt = ctrl.dt();
    volatile double sink = 0.0;
    {
      py::gil_scoped_release nogil;
      for (int k = 0; k < n; ++k) {
        q_d[0] = 0.05 * std::sin(1e-3 * k);
        q[3] = 0.01 * std::cos(3e-3 * k);
        const auto t0 = std::chrono::steady_clock::now();
        const DobOutput out = ctrl.step(q, qd, q_d, qdd, dt);
        const auto t1 = std::chrono::steady_clock::now();
        sink = sink + out.thrust[0];
        o[k] = std::chrono::duration<double, std::nano>(t1 - t0).count();
      }
    }
    return ns;
  }, py::arg("controller"), py::arg("n"), "Per-step wall time [ns] of DobController.step (DOB + allocation).");
  m.def("bench_clock_overhead", [](int n) {
    py::array_t<double> ns(n);
    double* o = ns.mutable_data();
    for (int k = 0; k < n; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      const auto t1 = std::chrono::steady_clock::now();
      o[k] = std::chrono::duration<double, std::nano>(t1 - t0).count();
    }
    return ns;
  }, py::arg("n"));
}

}  // namespace

void bind_model(py::module_& m) {
  bind_model_settings(m);
  bind_rotations(m);
  py::class_<AerialManipulator> cls(m, "AerialManipulatorCore", "Model of eq. 1-2 and the robot geometry");
  def_dynamics(cls);
  def_kinematics(cls);
  bind_dob(m);
  bind_model_timing(m);
}

}  // namespace sqam::bind
