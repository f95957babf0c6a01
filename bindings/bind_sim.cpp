// Bindings of the simulation library (sqam::sim): the plant's conditions, the plant, and the closed
// loop around it for each controller (run_dob_loop, run_safety_loop). Numpy in, dicts of numpy
// logs out; bad input raises ValueError naming the argument.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <sqam/sim/closed_loop.hpp>
#include <sqam/sim/plant.hpp>

#include <cmath>
#include <cstdint>
#include <string>
#include <tuple>
#include <vector>

#include "arrays.hpp"
#include "bind.hpp"
#include "py_controller.hpp"

namespace sqam::bind {
namespace {

using sim::LoopLog;
using sim::Plant;
using sim::PlantConditions;
using sim::PlantSettings;
using sim::PlantState;
using sim::PlantVector;

void check_step(const char* context, double dt, int substeps) {
  if (!(dt > 0.0) || substeps < 1) fail(context, ": dt must be > 0 and substeps >= 1, got dt = ", dt, ", substeps = ", substeps);
}

/// PlantConditions (and its deprecated name Scenario), PlantState and Plant.
void bind_plant(py::module_& m) {
  bind_settings<PlantConditions>(m, "PlantConditions",
                                 "The plant's conditions: model mismatch, disturbances, noise, faults (sim/plant.hpp)",
                                 [](auto& cls, py::list& names) {
                                   using T = PlantConditions;
                                   SQAM_PLANT_CONDITIONS_FIELDS(SQAM_DEF_FIELD)
                                   SQAM_PLANT_CONDITIONS_FIELDS(SQAM_NAME_FIELD)
                                 });
  bind_settings<PlantSettings>(m, "PlantSettings", "Simulated-robot properties: the robot file's plant: section (sim/plant.hpp)",
                               [](auto& cls, py::list& names) {
                                 using T = PlantSettings;
                                 SQAM_PLANT_FIELDS(SQAM_DEF_FIELD)
                                 SQAM_PLANT_FIELDS(SQAM_NAME_FIELD)
                                 cls.def("validate", [](const T& s) { raise_if(sim::validate(s), "PlantSettings"); });
                               });
  m.attr("Scenario") = m.attr("PlantConditions");  // deprecated name, for callers outside the package (nothing in it reads it)

  py::class_<PlantState>(m, "PlantState")
      .def(py::init<>())
      .def_readwrite("p", &PlantState::p)
      .def_readwrite("v", &PlantState::v)
      .def_readwrite("quat", &PlantState::quat)
      .def_readwrite("omega", &PlantState::omega)
      .def_readwrite("theta", &PlantState::theta)
      .def_readwrite("theta_dot", &PlantState::theta_dot)
      .def_readwrite("thrust", &PlantState::thrust)
      .def("to_vector", [](const PlantState& s) { return PlantVector(sim::pack(s)); })
      .def_static("from_vector", [](const py::handle& x) { return sim::unpack(finite_vec<sim::PlantIndex::size>(x, "x")); });

  py::class_<Plant>(m, "Plant", "Simulated aerial manipulator (RK4, arm reaction, motors, servos, wind)")
      .def(py::init([](const AerialManipulator& a, const PlantSettings& ps, const PlantConditions& sc) {
        Plant p;
        raise_if(p.init(a, ps, sc), "Plant");
        return p;
      }), py::arg("model"), py::arg("settings"), py::arg("conditions"))
      .def_property_readonly("settings", &Plant::settings)
      .def("reset", &Plant::reset, py::arg("state"))
      .def_property_readonly("state", &Plant::state)
      .def_property_readonly("time", &Plant::time)
      .def_property_readonly("base_mass", &Plant::base_mass)
      .def_property_readonly("base_inertia", [](const Plant& p) { return Mat3(p.base_inertia()); })
      .def("derivative", [](const Plant& p, const py::handle& x, const py::handle& T, const py::handle& th, double t) {
        return PlantVector(p.derivative(finite_vec<sim::PlantIndex::size>(x, "x"), vec<6>(T, "T_cmd"), vec<3>(th, "theta_d"), t));
      }, py::arg("x"), py::arg("T_cmd"), py::arg("theta_d"), py::arg("t"))
      .def("step", [](Plant& p, const py::handle& T, const py::handle& th, double dt, int sub) {
        check_step("Plant.step", dt, sub);
        p.step(finite_vec<6>(T, "T_cmd"), finite_vec<3>(th, "theta_d"), dt, sub);
      }, py::arg("T_cmd"), py::arg("theta_d"), py::arg("dt"), py::arg("substeps") = 1,
         "Advance by dt: classical RK4 of the rigid body, arm and servos, the rotor lag exact")
      .def("step_rk4", [](Plant& p, const py::handle& T, const py::handle& th, double dt, int sub) {
        check_step("Plant.step_rk4", dt, sub);
        p.step_rk4(finite_vec<6>(T, "T_cmd"), finite_vec<3>(th, "theta_d"), dt, sub);
      }, py::arg("T_cmd"), py::arg("theta_d"), py::arg("dt"), py::arg("substeps") = 1,
         "Advance by dt with classical RK4 of all 25 states on derivative() (accuracy reference)")
      .def("measure", [](Plant& p) {
        Vec6 q, qd;
        p.measure(q, qd);
        return py::make_tuple(q, qd);
      })
      .def("disturbance", &Plant::disturbance, py::arg("t"))
      .def("energy", &Plant::energy, py::arg("state"))
      .def("linear_momentum", &Plant::linear_momentum, py::arg("state"))
      .def("angular_momentum", &Plant::angular_momentum, py::arg("state"))
      .def("hover_thrust", [](const Plant& p, const py::handle& phi) { return Vec6(p.hover_thrust(finite_vec<3>(phi, "phi"))); }, py::arg("phi"));
}

/// The numpy columns of a LoopLog: col(key, width, field) allocates (rows) or (rows, width), puts
/// it in `dict` under `key` and points the LoopLog field at it.
struct LogColumns {
  py::ssize_t rows;
  py::dict dict;
  template <class T>
  void col(const char* key, py::ssize_t width, T*& field) {
    py::array_t<T> a = width > 0 ? py::array_t<T>({rows, width}) : py::array_t<T>(rows);
    field = a.mutable_data();
    dict[key] = a;
  }
};

/// The number of samples n of a loop's (n, width) first input, n >= 1.
py::ssize_t sample_count(const Arr& a, const char* name, py::ssize_t width) {
  if (!has_shape(a, {kAny, width}) || a.shape(0) < 1) fail(name, ": expected shape (n, ", width, ") with n >= 1, got ", shape_str(a));
  return a.shape(0);
}

/// The DOB-only closed loop (sim/closed_loop.hpp run_dob_loop).
void bind_dob_loop(py::module_& m) {
  m.def("run_dob_loop", [](Plant& plant, DobController& ctrl, const Arr& q_d, const Arr& qd_d, const Arr& th_d) {
    const py::ssize_t n = sample_count(q_d, "q_d", 6);
    check_entries(q_d, "q_d", Entries::Finite);
    check_array(qd_d, "q_dot_d", {n, 6});
    check_array(th_d, "theta_d", {n, 3});
    LogColumns L{n, {}};
    LoopLog log;
    L.col("t", 0, log.t);
    L.col("q", 6, log.q);
    L.col("q_dot", 6, log.q_dot);
    L.col("q_meas", 6, log.q_meas);
    L.col("theta", 3, log.theta);
    L.col("theta_d", 3, log.theta_d);
    L.col("T_cmd", 6, log.T_cmd);
    L.col("T", 6, log.T);
    L.col("tau", 6, log.tau);
    L.col("d_hat", 6, log.d_hat);
    L.col("d_ext", 3, log.d_ext);
    L.col("status", 0, log.status);
    L.col("error", 0, log.error);
    Status st;
    {
      py::gil_scoped_release nogil;
      st = sim::run_dob_loop(plant, ctrl, int(n), q_d.data(), qd_d.data(), th_d.data(), log);
    }
    L.dict["first_status"] = st;
    return L.dict;
  }, py::arg("plant"), py::arg("controller"), py::arg("q_d"), py::arg("q_dot_d"), py::arg("theta_d"),
     "The DOB inner loop (DobController) on the plant at the control rate, in C++ (one call); returns a dict "
     "of numpy logs.");
}

/// The safety loop's optional inputs from Python: feed-forward arrays (size 0 = None), appear
/// times and the governor.
struct SafetyOptions {
  Arr f_qd, f_qdd, f_thd, f_thdd;
  sim::SafetyFeedForward ff;
  std::vector<double> appear_time;
  sim::SafetyGovernor gov;
  bool governed = false;
};

SafetyOptions safety_options(const PyController& pc, py::ssize_t n, const py::object& appear, const py::object& q_dot_t,
                             const py::object& q_ddot_t, const py::object& th_dot_t, const py::object& th_ddot_t,
                             const py::object& governor) {
  SafetyOptions o;
  auto ff_array = [&](const py::object& v, py::ssize_t w, const char* name) -> Arr {
    if (v.is_none()) return Arr(std::vector<py::ssize_t>{0, w});
    return array_of(v, name, {n, w});
  };
  o.f_qd = ff_array(q_dot_t, 6, "q_dot_t");
  o.f_qdd = ff_array(q_ddot_t, 6, "q_ddot_t");
  o.f_thd = ff_array(th_dot_t, 3, "theta_dot_t");
  o.f_thdd = ff_array(th_ddot_t, 3, "theta_ddot_t");
  o.ff.q_dot_t = o.f_qd.size() ? o.f_qd.data() : nullptr;
  o.ff.q_ddot_t = o.f_qdd.size() ? o.f_qdd.data() : nullptr;
  o.ff.theta_dot_t = o.f_thd.size() ? o.f_thd.data() : nullptr;
  o.ff.theta_ddot_t = o.f_thdd.size() ? o.f_thdd.data() : nullptr;
  if (!appear.is_none()) {
    const Arr a = array_of(appear, "appear_time", {pc.c->num_obstacles()}, Entries::NoNaN);  // one time per obstacle; inf: never
    o.appear_time.assign(a.data(), a.data() + a.size());
  }
  o.governed = !governor.is_none();
  if (o.governed) {
    auto g = governor.cast<std::tuple<double, double, int>>();
    o.gov.error_full = std::get<0>(g);
    o.gov.error_stop = std::get<1>(g);
    o.gov.n_max = std::get<2>(g);
    if (!(o.gov.error_full >= 0.0) || !std::isfinite(o.gov.error_full))
      fail("governor error_full = ", o.gov.error_full, ": expected a finite value >= 0 [m]");
    if (!(o.gov.error_stop > o.gov.error_full) || !std::isfinite(o.gov.error_stop))
      fail("governor error_stop = ", o.gov.error_stop, ": expected finite and > error_full (", o.gov.error_full, ") [m]");
    if (o.gov.n_max < n)
      fail("governor n_max = ", o.gov.n_max, ": expected >= the ", n, " target samples");
  }
  return o;
}

/// The full controller's closed loop (sim/closed_loop.hpp run_safety_loop).
void bind_safety_loop(py::module_& m) {
  m.def("run_safety_loop", [](Plant& plant, PyController& pc, const Arr& q_t, const Arr& th_t, const py::object& appear,
                              const py::object& q_dot_t, const py::object& q_ddot_t, const py::object& th_dot_t,
                              const py::object& th_ddot_t, const py::object& governor) {
    const py::ssize_t n = sample_count(q_t, "q_t", 6);
    check_array(th_t, "theta_t", {n, 3}, Entries::Any);  // the loop reports a non-finite target as a status
    SafetyOptions o = safety_options(pc, n, appear, q_dot_t, q_ddot_t, th_dot_t, th_ddot_t, governor);
    LogColumns L{o.governed ? py::ssize_t(o.gov.n_max) : n, {}};  // governed: trimmed to [:steps] by the caller
    LoopLog log;
    L.col("t", 0, log.t);
    L.col("q", 6, log.q);
    L.col("q_dot", 6, log.q_dot);
    L.col("theta", 3, log.theta);
    L.col("theta_dot", 3, log.theta_dot);
    L.col("theta_d", 3, log.theta_d);
    L.col("q_d", 6, log.q_d);
    L.col("q_dot_d", 6, log.q_dot_d);
    L.col("T_cmd", 6, log.T_cmd);
    L.col("T", 6, log.T);
    L.col("h_min", 0, log.h_min);
    L.col("h_pair", 2, log.h_pair);
    L.col("slack", 0, log.slack);
    L.col("status", 0, log.status);
    L.col("error", 0, log.error);
    L.col("rows", 3, log.rows);
    L.col("tracking", 3, log.tracking);
    L.col("timing_ns", 5, log.timing);
    L.col("mode", 2, log.mode);
    L.col("error_bound", 6, log.error_bound);
    py::array_t<double> tau_log(L.rows);
    o.gov.tau = tau_log.mutable_data();
    Status st;
    {
      py::gil_scoped_release nogil;
      st = sim::run_safety_loop(plant, *pc.c, int(n), q_t.data(), th_t.data(), log,
                                o.appear_time.empty() ? nullptr : o.appear_time.data(), &o.ff,
                                o.governed ? &o.gov : nullptr);
    }
    L.dict["worst_status"] = st;
    if (o.governed) {
      L.dict["target_index"] = tau_log;
      L.dict["steps"] = o.gov.steps;  // rows beyond are unset: the caller trims to [:steps]
    }
    return L.dict;
  }, py::arg("plant"), py::arg("controller"), py::arg("q_t"), py::arg("theta_t"), py::arg("appear_time") = py::none(),
     py::arg("q_dot_t") = py::none(), py::arg("q_ddot_t") = py::none(), py::arg("theta_dot_t") = py::none(),
     py::arg("theta_ddot_t") = py::none(), py::arg("governor") = py::none(),
     "The full safety-critical controller (ControllerCore.step) on the plant at the control rate (one C++ call); "
     "dict of numpy logs. appear_time: one time per obstacle [s] before which the controller does not see it "
     "(None: all from the start). q_dot_t, q_ddot_t (n, 6), theta_dot_t, theta_ddot_t (n, 3): the targets' "
     "feed-forward (None: zero). governor: None or (error_full [m], error_stop [m], n_max): the targets' time "
     "governor (sim/closed_loop.hpp SafetyGovernor); then the logs have n_max rows of which the first "
     "d['steps'] are set, and d['target_index'] is tau.");
}

}  // namespace

void bind_sim(py::module_& m) {
  bind_plant(m);
  bind_dob_loop(m);
  bind_safety_loop(m);
}

}  // namespace sqam::bind
