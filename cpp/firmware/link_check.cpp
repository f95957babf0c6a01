// Bare-metal link check (docs/firmware.md): init a Controller with the default model, give it
// one obstacle, reset at hover and run one step. Linked against newlib-nano with the nosys
// stubs, so every symbol the real-time core needs must resolve on the target. The controller
// has static storage: the size of the `g_controller` symbol (nm -S) is sizeof(Controller) there.
#include <sqam/controller.hpp>

namespace {
sqam::Controller g_controller;
sqam::ControlInput g_in;
sqam::ControlOutput g_out;
}  // namespace

int main() {
  if (!g_controller.init(sqam::AMSettings{}).ok()) return 1;
  sqam::Obstacle box;
  if (!box.shape.init(sqam::Vec3(0.3, 0.3, 0.3), 0.2, 0.2).ok()) return 2;
  box.pose.t = sqam::Vec3(2.0, 0.0, 1.0);
  if (!g_controller.set_obstacles(&box, 1).ok()) return 3;
  g_in.q << 0.0, 0.0, 1.0, 0.0, 0.0, 0.0;
  g_in.q_t = g_in.q;
  if (g_controller.reset(g_in.q, g_in.q_dot, g_in.theta, g_in.theta_dot) != sqam::Error::None) return 4;
  return g_controller.step(g_in, g_out) == sqam::Status::Solved ? 0 : 5;
}
