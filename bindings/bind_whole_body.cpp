// Bindings of the 3D local planner (whole_body_planner.hpp): WholeBodySettings, WholeBodyPlanner.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <sqam/whole_body_planner.hpp>

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "arrays.hpp"
#include "bind.hpp"
#include "local_planner.hpp"

namespace sqam::bind {
namespace {

using Obstacles = std::vector<std::pair<Superquadric3, py::object>>;

std::unique_ptr<WholeBodyPlanner> make_whole_body(const AerialManipulator& am, const LocalPlannerSettings& st,
                                                  const WholeBodySettings& wb, const Obstacles& obstacles) {
  std::vector<Superquadric3> S;
  std::vector<Pose3> P;
  obstacles_of(obstacles, "WholeBodyPlanner: obstacle_poses", S, P);
  auto pl = std::make_unique<WholeBodyPlanner>();
  raise_if(pl->init(am, st, wb, S.data(), P.data(), static_cast<int>(S.size())), "WholeBodyPlanner");
  return pl;
}

/// The proxy pairs as the reference's tuple (robot SQs, obstacles, distances, points, normals).
py::tuple pairs_tuple(const WholeBodyPlanner& p) {
  const py::ssize_t n = p.pair_count();
  py::array_t<int> ii(n), jj(n);
  py::array_t<double> d(n), pa({n, py::ssize_t(3)}), nn({n, py::ssize_t(3)});
  for (py::ssize_t k = 0; k < n; ++k) {
    const WholeBodyProxy& q = p.pair(static_cast<int>(k));
    ii.mutable_at(k) = q.robot;
    jj.mutable_at(k) = q.obstacle;
    d.mutable_at(k) = q.distance;
    for (int c = 0; c < 3; ++c) {
      pa.mutable_at(k, c) = q.point[c];
      nn.mutable_at(k, c) = q.normal[c];
    }
  }
  return py::make_tuple(ii, jj, d, pa, nn);
}

py::tuple run_py(WholeBodyPlanner& p, const py::handle& z0, const py::handle& u_via, const py::handle& s_via,
                 int capacity) {
  const Rows U = as_rows(u_via, 4, "u_via");
  if (U.single) fail("WholeBodyPlanner.run: u_via: expected shape (N, 4), N >= 2, got one row");
  const Arr S = array_of(s_via, "s_via", {U.n});
  const Vec7 z = finite_vec<7>(z0, "z0");
  // sized only for a valid capacity: run() names a bad one
  const size_t cap = (capacity >= 2 && capacity <= kPlannerMaxSamples) ? static_cast<size_t>(capacity) : 1;
  std::vector<double> s(cap), zo(7 * cap), uo(4 * cap);
  WholeBodyPlanInfo info;
  {
    py::gil_scoped_release release;
    info = p.run(z, U.arr.data(), S.data(), static_cast<int>(U.n), capacity, s.data(), zo.data(), uo.data());
  }
  raise_if(info.input, "WholeBodyPlanner.run");
  py::dict d;
  d["status"] = std::string(to_string(info.status));
  plan_info_fields(info, d);
  d["path_samples"] = info.path_samples;
  const py::tuple out = samples_tuple<7, 4>(s, zo, uo, info.samples);
  return py::make_tuple(out[0], out[1], out[2], d);
}

}  // namespace

void bind_whole_body(py::module_& m) {
  bind_settings<WholeBodySettings>(m, "WholeBodySettings", "Settings of the 3D local planner beyond LocalPlannerSettings",
                                   [](auto& cls, py::list& names) {
                                     using T = WholeBodySettings;
                                     SQAM_WHOLE_BODY_FIELDS(SQAM_DEF_FIELD)
                                     SQAM_WHOLE_BODY_FIELDS(SQAM_NAME_FIELD)
                                     cls.def("validate", [](const T& s) { raise_if(validate(s), "WholeBodySettings"); },
                                             "Raise ValueError naming the first invalid field");
                                   });
  py::class_<WholeBodyPlanner> planner(m, "WholeBodyPlanner", "The 3D equilibrium-manifold local planner (eq. 7-10) over "
                                                               "z = [x, y, h, psi, theta1, theta2, theta3]");
  def_evaluate<WholeBodyPlanner, WholeBodyEval, 7, 4>(
      planner, "z", "W, d_z W, d2_zz W, d2_zu W at (z, u); update_proxies=False keeps the proxies as they are");
  planner
      .def(py::init(&make_whole_body), py::arg("am"), py::arg("settings"), py::arg("whole_body"), py::arg("obstacles"),
           "obstacles: [(Superquadric3, 4x4 pose)]")
      .def_property_readonly("obstacle_count", &WholeBodyPlanner::obstacle_count)
      .def_property_readonly("settings", &WholeBodyPlanner::settings)
      .def_property_readonly("whole_body", &WholeBodyPlanner::whole_body_settings)
      .def("reset", &WholeBodyPlanner::reset, "forget every warm start")
      .def_property("spatial_index", &WholeBodyPlanner::spatial_index, &WholeBodyPlanner::set_spatial_index,
                    "True (default): each proxy update visits only the obstacles the grid finds near the robot; False: "
                    "every obstacle (the same pairs in the same order; the tests' reference path)")
      .def_property_readonly("visited_obstacles", &WholeBodyPlanner::visited_obstacles,
                             "obstacles the last proxy update visited (the grid's candidates)")
      .def("pairs", &pairs_tuple, "the proxy pairs of the last update: (robot SQ, obstacle, distance, point, normal)")
      .def("motion_bound", [](const WholeBodyPlanner& p, const py::handle& dz) {
        return p.motion_bound(finite_vec<7>(dz, "dz"));
      }, py::arg("dz"))
      .def("eef", [](const WholeBodyPlanner& p, const py::handle& Z) {
        const Rows r = as_rows(Z, 7, "z");
        py::array_t<double> out({r.n, py::ssize_t(4)});
        for (py::ssize_t k = 0; k < r.n; ++k) {
          Vec4 e;
          whole_body_eef(p.model(), Eigen::Map<const Vec7>(r.row(k, 7)), e);
          for (int c = 0; c < 4; ++c) out.mutable_at(k, c) = e[c];
        }
        return out;
      }, py::arg("z"), "end-effector [x, y, z, heading] of each row of z (N, 7)")
      .def("run", &run_py, py::arg("z0"), py::arg("u_via"), py::arg("s_via"), py::arg("capacity") = kPlannerMaxSamples,
           "integrate eq. 10a-b through the via points, then settle; returns (s, z, u, info)");
}

}  // namespace sqam::bind
