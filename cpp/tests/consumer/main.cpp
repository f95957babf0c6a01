// A downstream program linked against the installed sqam: evaluates an SQ and prints the version.
#include <sqam/superquadric.hpp>
#include <sqam/version.hpp>

#include <cstdio>

int main() {
  sqam::Superquadric3 sq;
  if (sq.init({0.3, 0.2, 0.1}, 0.5, 1.0).code != sqam::Error::None) return 1;
  sqam::SQEval3 ev;
  sq.eval({0.3, 0.0, 0.0}, ev, 0);
  std::printf("sqam %s F=%.3g\n", SQAM_VERSION_STRING, ev.F);
  return (ev.F < 1e-12 && ev.F > -1e-12) ? 0 : 2;
}
