#pragma once
// The bound safety-critical controller (_core.ControllerCore), shared by bind_control.cpp (the class)
// and bind_sim.cpp (the safety loop that flies it).
#include <sqam/controller.hpp>

#include <memory>

namespace sqam::bind {

/// The controller plus the obstacle list, owned on the heap (the object is ~200 kB).
struct PyController {
  std::unique_ptr<Controller> c = std::make_unique<Controller>();
};

}  // namespace sqam::bind
