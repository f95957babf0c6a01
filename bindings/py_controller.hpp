#pragma once
// The bound safety-critical controller (_core.ControllerCore), shared by bind_control.cpp (the class)
// and bind_sim.cpp (the safety loop that flies it).
#include <sqam/controller.hpp>

#include <memory>
#include <vector>

namespace sqam::bind {

/// The controller, owned on the heap (the object is ~64 kB), and the caller-owned storage of its
/// scene (Controller::set_scene keeps pointers into these arrays: they live as long as the
/// controller uses them, i.e. until the next set_obstacles / set_scene).
struct PyController {
  std::unique_ptr<Controller> c = std::make_unique<Controller>();
  std::vector<Superquadric3> scene_shapes;
  std::vector<Pose3> scene_poses;
  std::vector<SceneBound> scene_bounds;
  /// The caller's obstacle count: the scene's in scene mode, else the slots set.
  int obstacle_count() const { return c->scene_mode() ? c->scene().count : c->num_obstacles(); }
};

}  // namespace sqam::bind
