// sqam_tools._core: the pybind11 module. Each concept registers itself from its own file.
#include "bind.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() = "sqam real-time core (C++17/Eigen): superquadric kernels, proximity, model, control";
  m.attr("__version__") = SQAM_VERSION_INFO;
  sqam::bind::bind_status(m);
  sqam::bind::bind_geometry(m);
  sqam::bind::bind_qp(m);
  sqam::bind::bind_model(m);
  sqam::bind::bind_planner(m);
  sqam::bind::bind_voronoi(m);
  sqam::bind::bind_whole_body(m);  // after the planner, whose LocalPlannerSettings it takes
  sqam::bind::bind_control(m);
  sqam::bind::bind_sim(m);  // after the model and the controller, whose classes its functions take
  sqam::bind::bind_baselines(m);
}
