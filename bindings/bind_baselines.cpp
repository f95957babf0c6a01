// Bindings of the whole-body 2D collision check used by the benchmark baselines
// (planar_collision.hpp): RRT*'s state validity and MPPI's collision cost.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <sqam/planar_collision.hpp>

#include <array>
#include <limits>
#include <memory>

#include "arrays.hpp"
#include "bind.hpp"

namespace sqam::bind {
namespace {

std::unique_ptr<PlanarCollisionChecker> make_checker(const AerialManipulator& am, const py::handle& shapes,
                                                     const py::handle& poses) {
  const PlanarObstacles o = planar_obstacles(shapes, poses, std::numeric_limits<int>::max(), "PlanarCollisionChecker");
  auto c = std::make_unique<PlanarCollisionChecker>();
  raise_if(c->init(am, o.shapes.data(), o.poses.data(), o.count()), "PlanarCollisionChecker");
  return c;
}

}  // namespace

void bind_baselines(py::module_& m) {
  py::class_<PlanarCollisionChecker>(m, "PlanarCollisionChecker",
                                     "Whole-body 2D SQ collision check over z_sys (benchmark baselines)")
      .def(py::init(&make_checker), py::arg("am"), py::arg("obstacle_shapes"), py::arg("obstacle_poses"))
      .def_property_readonly("obstacle_count", &PlanarCollisionChecker::obstacle_count)
      .def("min_distance", [](const PlanarCollisionChecker& c, const py::handle& z, double cutoff) {
        return c.min_distance(finite_vec<5>(z, "z_sys"), cutoff);
      }, py::arg("z_sys"), py::arg("cutoff") = 1e300,
         "smallest signed robot-obstacle distance [m]; exact when <= cutoff, else a lower bound above it")
      .def("min_distances", [](const PlanarCollisionChecker& c, const py::handle& z, double cutoff) {
        const Arr a = array_of(z, "z_sys", {kAny, 5});
        const py::ssize_t n = a.shape(0);
        py::array_t<double> out(n);
        double* o = out.mutable_data();
        {
          py::gil_scoped_release nogil;
          for (py::ssize_t k = 0; k < n; ++k) o[k] = c.min_distance(Eigen::Map<const Vec5>(a.data() + 5 * k), cutoff);
        }
        return out;
      }, py::arg("z_sys"), py::arg("cutoff") = 1e300, "min_distance of each row of z_sys (N, 5)")
      .def("is_free", [](const PlanarCollisionChecker& c, const py::handle& z, double clearance) {
        return c.is_free(finite_vec<5>(z, "z_sys"), clearance);
      }, py::arg("z_sys"), py::arg("clearance") = 0.0)
      .def("segment_free", [](const PlanarCollisionChecker& c, const py::handle& za, const py::handle& zb,
                              double clearance, double max_point_step) {
        return c.segment_free(finite_vec<5>(za, "z_a"), finite_vec<5>(zb, "z_b"), clearance, max_point_step);
      }, py::arg("z_a"), py::arg("z_b"), py::arg("clearance") = 0.0, py::arg("max_point_step") = 0.01,
         "straight z_sys segment free at checks <= max_point_step [m] of robot-point motion apart")
      .def("check_motion", [](const PlanarCollisionChecker& c, const std::array<double, 5>& za,
                              const std::array<double, 5>& zb, double clearance, double xy_step, double yaw_step,
                              double joint_step) {
        // sequences of 5 floats (tuples are the cheapest: RRT*'s motion validator calls this once per motion)
        const MotionCheck r = c.check_motion(Eigen::Map<const Vec5>(za.data()), Eigen::Map<const Vec5>(zb.data()), clearance,
                                             MotionResolution{xy_step, yaw_step, joint_step});
        raise_if(r.error, "PlanarCollisionChecker.check_motion");
        return py::make_tuple(r.free, r.checks);
      }, py::arg("z_a"), py::arg("z_b"), py::arg("clearance") = 0.0, py::arg("xy_step") = 0.005,
         py::arg("yaw_step") = 0.005, py::arg("joint_step") = 0.005,
         "OMPL discrete-motion-validator semantics in C++: (free, states checked) of the straight z_a -> z_b; "
         "n = max(ceil(|dxy| / xy_step), ceil(|dpsi| / yaw_step), ceil(|dtheta| / joint_step)) segments, the end "
         "state and the n - 1 interior states k / n checked (the start is assumed valid), psi along the shorter arc")
      .def("point_motion_bound", [](const PlanarCollisionChecker& c, const py::handle& dz) {
        return c.point_motion_bound(finite_vec<5>(dz, "dz"));
      }, py::arg("dz"));
}

}  // namespace sqam::bind
