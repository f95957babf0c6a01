// Bindings of the equilibrium-manifold local planner (planar_planner.hpp).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <sqam/planar_planner.hpp>

#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "arrays.hpp"
#include "bind.hpp"
#include "local_planner.hpp"

namespace sqam::bind {
namespace {

std::unique_ptr<PlanarPlanner> make_planner(const AerialManipulator& am, const LocalPlannerSettings& st,
                                            const py::handle& shapes, const py::handle& poses) {
  const PlanarObstacles o = planar_obstacles(shapes, poses, std::numeric_limits<int>::max(), "PlanarPlanner");
  auto pl = std::make_unique<PlanarPlanner>();
  raise_if(pl->init(am, st, o.shapes.data(), o.poses.data(), o.count()), "PlanarPlanner");
  return pl;
}

/// The proxy pairs of the last evaluation as (8, m[, 2]) arrays.
py::dict pairs_dict(const PlanarPlanner& p) {
  const int m = p.obstacle_count();
  py::array_t<bool> active({kNumRobotSQs, m});
  py::array_t<double> dist({kNumRobotSQs, m}), pr({kNumRobotSQs, m, 2}), pj({kNumRobotSQs, m, 2}),
      n({kNumRobotSQs, m, 2}), rl({kNumRobotSQs, m, 2}), gr({kNumRobotSQs, m}), go({kNumRobotSQs, m});
  auto g1 = gr.mutable_unchecked<2>(), g2 = go.mutable_unchecked<2>();
  auto a = active.mutable_unchecked<2>();
  auto d = dist.mutable_unchecked<2>();
  auto o1 = pr.mutable_unchecked<3>(), o2 = pj.mutable_unchecked<3>(), o3 = n.mutable_unchecked<3>(), o4 = rl.mutable_unchecked<3>();
  for (int i = 0; i < kNumRobotSQs; ++i)
    for (int j = 0; j < m; ++j) {
      const ProxyPair& q = p.pair(i, j);
      a(i, j) = q.active;
      d(i, j) = q.distance;
      g1(i, j) = q.gamma_robot;
      g2(i, j) = q.gamma_obstacle;
      for (int c = 0; c < 2; ++c) {
        o1(i, j, c) = q.p_robot[c];
        o2(i, j, c) = q.p_obstacle[c];
        o3(i, j, c) = q.normal[c];
        o4(i, j, c) = q.r_local[c];
      }
    }
  py::dict out;
  out["active"] = active;
  out["distance"] = dist;
  out["p_robot"] = pr;
  out["p_obstacle"] = pj;
  out["normal"] = n;
  out["r_local"] = rl;
  out["gamma_robot"] = gr;
  out["gamma_obstacle"] = go;
  return out;
}

/// PlanarPlanner.run: eq. 10a-b through the via points, then settle; (s, z, u, info).
py::tuple run_py(PlanarPlanner& p, const py::handle& z0, const py::handle& u_via, const py::handle& s_via, int capacity) {
  const Arr U = array_of(u_via, "u_via", {kAny, 3});
  const int n = static_cast<int>(U.shape(0));
  const Arr S = array_of(s_via, "s_via", {n});
  if (n < 2 || n > kPlannerMaxVia) fail("run: need 2..", kPlannerMaxVia, " via points, got ", n);
  if (capacity < 2 || capacity > kPlannerMaxSamples) fail("run: capacity must be in [2, ", kPlannerMaxSamples, "], got ", capacity);
  std::vector<double> s(capacity), z(5 * capacity), u(3 * capacity);
  const Vec5 z_start = finite_vec<5>(z0, "z0");
  const auto t0 = std::chrono::steady_clock::now();
  LocalPlanInfo info;
  {
    py::gil_scoped_release release;
    info = p.run(z_start, U.data(), S.data(), n, capacity, s.data(), z.data(), u.data());
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (info.status == Status::InvalidInput) fail("PlanarPlanner.run: invalid input (s_via must be non-decreasing, all finite)");
  py::dict d;
  d["status"] = info.status;
  plan_info_fields(info, d);
  d["proxy_substeps"] = info.proxy_substeps;
  d["proxy_capped"] = info.proxy_capped;
  d["stalled"] = info.stalled;
  d["solve_time_s"] = secs;
  const py::tuple out = samples_tuple<5, 3>(s, z, u, info.samples);
  return py::make_tuple(out[0], out[1], out[2], d);
}

}  // namespace

void bind_planner(py::module_& m) {
  m.attr("PLANNER_MAX_VIA") = kPlannerMaxVia;
  m.attr("PLANNER_MAX_SAMPLES") = kPlannerMaxSamples;

  bind_settings<LocalPlannerSettings>(m, "LocalPlannerSettings", "Settings of the equilibrium-manifold local planner",
                                      [](auto& cls, py::list& names) {
                                        using T = LocalPlannerSettings;
                                        SQAM_LOCAL_PLANNER_FIELDS(SQAM_DEF_FIELD)
                                        SQAM_LOCAL_PLANNER_FIELDS(SQAM_NAME_FIELD)
                                        cls.def("validate", [](const T& s) { raise_if(validate(s), "LocalPlannerSettings"); },
                                                "Raise ValueError naming the first invalid field (as config/am.yaml spells it)");
                                      });

  m.def("proxy_stiffness", [](const LocalPlannerSettings& s, double e) {
    double k, dk, ddk;
    proxy_stiffness(s, e, k, dk, ddk);
    return py::make_tuple(k, dk, ddk);
  }, py::arg("settings"), py::arg("e"), "k(e), k'(e), k''(e) of the proxy springs");

  py::class_<PlanarPlanner> planner(m, "PlanarPlanner", "Equilibrium-manifold local planner (eq. 9-10) over z_sys");
  def_evaluate<PlanarPlanner, PotentialEval, 5, 3>(
      planner, "z_sys", "W, d_z W, d2_zz W, d2_zu W at (z, u); update_proxies=False keeps the proxies frozen");
  planner
      .def(py::init(&make_planner), py::arg("am"), py::arg("settings"), py::arg("obstacle_shapes"), py::arg("obstacle_poses"))
      .def_property_readonly("obstacle_count", &PlanarPlanner::obstacle_count)
      .def_property_readonly("settings", &PlanarPlanner::settings)
      .def("reset", &PlanarPlanner::reset)
      .def_property("spatial_index", &PlanarPlanner::spatial_index, &PlanarPlanner::set_spatial_index,
                    "True (default): each proxy update visits only the obstacles the grid finds near the robot; False: "
                    "every obstacle (the same pairs and sums; the tests' reference path)")
      .def_property_readonly("visited_obstacles", &PlanarPlanner::visited_obstacles,
                             "obstacles the last proxy update visited (the grid's candidates)")
      .def("pairs", &pairs_dict, "the proxy pairs of the last evaluation (8 x m); gamma_*: the proxy parameters of eq. 10c (proxy_flow)")
      .def("init_proxies", [](PlanarPlanner& p, const py::handle& z) { p.init_proxies(finite_vec<5>(z, "z_sys")); },
           py::arg("z_sys"), "proxy_flow: every pair's proxies at its closest points at z (run() does this at z0)")
      .def("flow_proxies", [](PlanarPlanner& p, const py::handle& z, double ds) {
        if (!std::isfinite(ds) || ds < 0.0) fail("flow_proxies: ds = ", ds, " must be finite and >= 0");
        if (!p.settings().proxy_flow) fail("flow_proxies: the settings have proxy_flow = False");
        int capped = 0;
        const int n = p.flow_proxies(finite_vec<5>(z, "z_sys"), ds, capped);
        return py::make_tuple(n, capped);
      }, py::arg("z_sys"), py::arg("ds"), "eq. 10c over ds at z held; returns (sub-steps, pairs cut short)")
      .def("run", &run_py, py::arg("z0"), py::arg("u_via"), py::arg("s_via"), py::arg("capacity") = kPlannerMaxSamples,
         "integrate eq. 10a-b through the via points, then settle; returns (s, z, u, info)");
}

}  // namespace sqam::bind
