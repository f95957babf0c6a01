// SQ kernels: finite differences, surface points, normals, validation.
#include <doctest/doctest.h>

#include <sqam/superquadric.hpp>

#include <cmath>

#include "test_support.hpp"

using namespace sqam;
using sqam_test::uniform;

namespace {
Superquadric3 random_sq3() {
  Superquadric3 sq;
  const double e1 = uniform(0, 1) < 0.15 ? (uniform(0, 1) < 0.5 ? kEpsMin : kEpsMax) : uniform(0.1, 2.0);
  const double e2 = uniform(0, 1) < 0.15 ? (uniform(0, 1) < 0.5 ? kEpsMin : kEpsMax) : uniform(0.1, 2.0);
  REQUIRE(sq.init({uniform(0.05, 2), uniform(0.05, 2), uniform(0.05, 2)}, e1, e2).ok());
  return sq;
}
Superquadric2 random_sq2() {
  Superquadric2 sq;
  const double e = uniform(0, 1) < 0.2 ? (uniform(0, 1) < 0.5 ? kEpsMin : kEpsMax) : uniform(0.1, 2.0);
  REQUIRE(sq.init({uniform(0.05, 2), uniform(0.05, 2)}, e).ok());
  return sq;
}
template <class V>
V random_point(const V& a, double lo, double hi) {
  V x;
  for (int k = 0; k < x.size(); ++k) x[k] = a[k] * uniform(lo, hi) * (uniform(0, 1) < 0.5 ? -1 : 1);
  return x;
}
// Relative agreement |a-b| <= tol * max(1, |b|).
inline bool close(double a, double b, double tol) { return std::fabs(a - b) <= tol * std::max(1.0, std::fabs(b)); }
}  // namespace

TEST_CASE("3D gradient and Hessian of h match central differences") {
  int checked = 0;
  for (int c = 0; c < sqam_test::g_cases; ++c) {
    const Superquadric3 sq = random_sq3();
    const Vec3 x = random_point(sq.a(), 0.2, 3.0);
    SQEval3 ev;
    sq.eval(x, ev, 2);
    REQUIRE(std::isfinite(ev.h));
    const double step = 1e-6 * x.norm();
    for (int k = 0; k < 3; ++k) {
      Vec3 xp = x, xm = x;
      xp[k] += step;
      xm[k] -= step;
      SQEval3 ep, em;
      sq.eval(xp, ep, 1);
      sq.eval(xm, em, 1);
      const double g_fd = (ep.h - em.h) / (2 * step);
      const double scale = ev.grad_h.cwiseAbs().maxCoeff() + 1.0 / x.norm();
      CHECK(std::fabs(g_fd - ev.grad_h[k]) <= 1e-5 * scale);
      const Vec3 h_fd = (ep.grad_h - em.grad_h) / (2 * step);
      const double hscale = ev.hess_h.cwiseAbs().maxCoeff() + scale / x.norm();
      for (int j = 0; j < 3; ++j) CHECK(std::fabs(h_fd[j] - ev.hess_h(j, k)) <= 1e-4 * hscale);
    }
    ++checked;
  }
  CHECK(checked == sqam_test::g_cases);
}

TEST_CASE("2D gradient and Hessian of h match central differences") {
  for (int c = 0; c < sqam_test::g_cases; ++c) {
    const Superquadric2 sq = random_sq2();
    const Vec2 x = random_point(sq.a(), 0.2, 3.0);
    SQEval2 ev;
    sq.eval(x, ev, 2);
    const double step = 1e-6 * x.norm();
    for (int k = 0; k < 2; ++k) {
      Vec2 xp = x, xm = x;
      xp[k] += step;
      xm[k] -= step;
      SQEval2 ep, em;
      sq.eval(xp, ep, 1);
      sq.eval(xm, em, 1);
      const double scale = ev.grad_h.cwiseAbs().maxCoeff() + 1.0 / x.norm();
      CHECK(std::fabs((ep.h - em.h) / (2 * step) - ev.grad_h[k]) <= 1e-5 * scale);
      const Vec2 h_fd = (ep.grad_h - em.grad_h) / (2 * step);
      const double hscale = ev.hess_h.cwiseAbs().maxCoeff() + scale / x.norm();
      for (int j = 0; j < 2; ++j) CHECK(std::fabs(h_fd[j] - ev.hess_h(j, k)) <= 1e-4 * hscale);
    }
  }
}

TEST_CASE("F and h agree with the direct formula of eq. 3 where it is representable") {
  for (int c = 0; c < sqam_test::g_cases; ++c) {
    const Superquadric3 sq = random_sq3();
    const Vec3 x = random_point(sq.a(), 0.3, 1.5);
    const Vec3& a = sq.a();
    const double e1 = sq.eps1(), e2 = sq.eps2();
    const double F = std::pow(std::pow(std::fabs(x[0] / a[0]), 2 / e2) + std::pow(std::fabs(x[1] / a[1]), 2 / e2), e2 / e1) +
                     std::pow(std::fabs(x[2] / a[2]), 2 / e1) - 1.0;
    const double Gd = std::pow(std::pow(std::fabs(x[0] / a[0]), 2 / e2) + std::pow(std::fabs(x[1] / a[1]), 2 / e2), e2 / e1) +
                      std::pow(std::fabs(x[2] / a[2]), 2 / e1);
    SQEval3 ev;
    sq.eval(x, ev, 0);
    CHECK(close(ev.F, F, 1e-11));
    INFO("x=", x.transpose(), " a=", a.transpose(), " e=", e1, " ", e2, " G=", ev.G, " Gd=", Gd);
    CHECK(std::fabs(ev.G - Gd) <= 1e-11 * Gd);  // relative in G
  }
}

TEST_CASE("surface points satisfy F = 0, normals are unit and outward, gamma round-trips") {
  for (int c = 0; c < sqam_test::g_cases; ++c) {
    const Superquadric3 sq = random_sq3();
    const Vec2 g(uniform(-M_PI / 2, M_PI / 2), uniform(-M_PI, M_PI));
    const Vec3 p = sq.surface(g);
    SQEval3 ev;
    sq.eval(p, ev, 1);
    CHECK(std::fabs(ev.F) <= 1e-10);
    const Vec3 n = sq.normal(p);
    CHECK(std::fabs(n.norm() - 1.0) <= 1e-12);
    SQEval3 out;
    sq.eval(p + 1e-6 * sq.a().minCoeff() * n, out, 0);
    CHECK(out.F > 0.0);
    const Vec3 d = random_point(sq.a(), 0.01, 5.0);
    const Vec3 r = sq.surface_radial(d);
    sq.eval(r, ev, 0);
    CHECK(std::fabs(ev.F) <= 1e-10);
    const Vec3 back = sq.surface(sq.gamma_of(p));
    CHECK((back - p).norm() <= 1e-9 * sq.a().maxCoeff());
  }
}

TEST_CASE("surface Jacobian matches central differences") {
  for (int c = 0; c < sqam_test::g_cases / 4; ++c) {
    const Superquadric3 sq = random_sq3();
    const Vec2 g(uniform(-1.4, 1.4), uniform(-3.0, 3.0));
    const Eigen::Matrix<double, 3, 2> J = sq.surface_derivative(g);
    for (int k = 0; k < 2; ++k) {
      Vec2 gp = g, gm = g;
      gp[k] += 1e-7;
      gm[k] -= 1e-7;
      const Vec3 fd = (sq.surface(gp) - sq.surface(gm)) / 2e-7;
      // signed powers with eps < 1 are steep near the axes: compare relative to the column
      CHECK((fd - J.col(k)).norm() <= 1e-4 * (1.0 + J.col(k).norm()));
    }
  }
}

TEST_CASE("finite everywhere: centre, axes, far points, range ends") {
  for (double e1 : {kEpsMin, 0.5, 1.0, kEpsMax})
    for (double e2 : {kEpsMin, 1.0, kEpsMax}) {
      Superquadric3 sq;
      REQUIRE(sq.init({0.3, 0.2, 0.1}, e1, e2).ok());
      for (const Vec3& x : {Vec3(0, 0, 0), Vec3(0.1, 0, 0), Vec3(0, 0, 0.05), Vec3(1e-200, 0, 1e-300),
                            Vec3(1e6, 0, 0), Vec3(1e6, -1e6, 1e6), Vec3(0, 1e-12, 0)}) {
        SQEval3 ev;
        sq.eval(x, ev, 2);
        CHECK(std::isfinite(ev.h));
        CHECK(std::isfinite(ev.F));
        CHECK(all_finite(ev.grad_h));
        CHECK(all_finite(ev.hess_h));
      }
    }
}

TEST_CASE("invalid shapes are rejected with the field and value") {
  Superquadric3 sq;
  ValidationError e = sq.init({0.3, -0.2, 0.1}, 1.0, 1.0);
  CHECK(e.code == Error::InvalidSemiAxis);
  CHECK(e.index == 1);
  CHECK(e.value == -0.2);
  e = sq.init({0.3, 0.2, 0.1}, 0.05, 1.0);
  CHECK(e.code == Error::InvalidExponent);
  CHECK(e.index == 0);
  e = sq.init({0.3, 0.2, 0.1}, 1.0, std::nan(""));
  CHECK(e.code == Error::InvalidExponent);
  CHECK(e.index == 1);
  e = sq.init({0.3, 0.2, 0.0}, 1.0, 1.0);
  CHECK(e.code == Error::InvalidSemiAxis);
  Superquadric2 s2;
  CHECK(s2.init({1, 1}, 2.5).code == Error::InvalidExponent);
  CHECK(s2.init({1, INFINITY}, 1.0).code == Error::InvalidSemiAxis);
  Pose3 p;
  p.R(0, 0) = 2.0;
  CHECK(validate_pose(p).code == Error::InvalidPose);
  p.R.setIdentity();
  p.t[1] = NAN;
  CHECK(validate_pose(p).code == Error::NonFiniteInput);
}

// The two kernel paths (superquadric.cpp): the power path (terms by repeated squaring or
// exp(p ln u), h = ln G) serves points with moderate max_k |x_k|/a_k; far points take the log
// path. Homogeneity (h(l x) = h(x) + (2/eps1) ln l, grad h(l x) = grad h(x) / l,
// hess h(l x) = hess h(x) / l^2) relates a point on one path to its scaled copy on the other.
TEST_CASE("3D power path and log path agree through homogeneity") {
  const double lambda = 1e17;  // |x|/a > 1e16: beyond the power-path range for every exponent
  int checked = 0;
  for (int c = 0; c < sqam_test::g_cases; ++c) {
    Superquadric3 sq;
    // integer 2/eps for both exponents (eps = 2/n, n = 1..20), or eps1 = eps2: the power path
    const double e1 = 2.0 / std::floor(uniform(1, 21)), e2 = uniform(0, 1) < 0.3 ? e1 : 2.0 / std::floor(uniform(1, 21));
    REQUIRE(sq.init({uniform(0.05, 2), uniform(0.05, 2), uniform(0.05, 2)}, e1, e2).ok());
    const Vec3 x = random_point(sq.a(), 0.05, 2.0);
    SQEval3 near, far;
    sq.eval(x, near, 2);
    sq.eval(lambda * x, far, 2);
    const double p1 = 2.0 / e1;
    CHECK(std::fabs((far.h - p1 * std::log(lambda)) - near.h) <= 1e-12 * (1.0 + std::fabs(far.h)));
    CHECK((far.grad_h * lambda - near.grad_h).norm() <= 1e-12 * near.grad_h.norm());
    CHECK((far.hess_h * (lambda * lambda) - near.hess_h).cwiseAbs().maxCoeff() <=
          1e-11 * near.hess_h.cwiseAbs().maxCoeff());
    ++checked;
  }
  CHECK(checked == sqam_test::g_cases);
}

TEST_CASE("3D Hessian on the z = 0 plane for eps1 = 2 has no cancellation") {
  // h = ln(A^(eps2/2) + |z|/a3) with eps1 = 2: for z != 0, d2h/dz2 = -(1/(a3 G))^2 exactly. On the
  // plane the kernel floors |z|/a3 at 1e-100; the z-z entry multiplies (s1 p1 - 1) by 1/z^2, so
  // s1 p1 - 1 = -s2 must not be formed as 1 - s1 (which gave 0 or ~1e84 instead).
  for (double e2 : {0.1, 0.6, 1.0, 2.0}) {
    Superquadric3 sq;
    REQUIRE(sq.init({0.3, 0.2, 0.5}, 2.0, e2).ok());
    for (const Vec3& x : {Vec3(0.1, -0.25, 0.0), Vec3(-0.7, 0.05, 0.0), Vec3(0.02, 0.01, 1e-12)}) {
      SQEval3 ev;
      sq.eval(x, ev, 2);
      const double expected = -1.0 / (0.5 * 0.5 * ev.G * ev.G);
      CHECK(std::fabs(ev.hess_h(2, 2) - expected) <= 1e-12 * std::fabs(expected));
    }
  }
}
