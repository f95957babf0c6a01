#pragma once
/// \file detail/levenberg.hpp
/// The Newton-type direction of the local planners (planar_planner.cpp, whole_body_planner.cpp):
/// (H + mu I) v = rhs through H's eigen-decomposition, with mu = mu_min - lambda_min when the
/// smallest eigenvalue lambda_min is below mu_min (the Levenberg shift), else mu = 0.

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

namespace sqam::detail {

/// v = (H + mu I)^-1 rhs (H symmetric: its lower triangle is read); `shifted` says whether the
/// shift was needed. False when the decomposition fails or v is not finite.
template <int N>
bool levenberg_direction(const Eigen::Matrix<double, N, N>& H, const Eigen::Matrix<double, N, 1>& rhs, double mu_min,
                         Eigen::Matrix<double, N, 1>& v, bool& shifted) noexcept {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, N, N>> es(H);
  shifted = false;
  if (es.info() != Eigen::Success) return false;
  Eigen::Matrix<double, N, 1> lam = es.eigenvalues();
  shifted = lam[0] < mu_min;
  if (shifted) lam.array() += mu_min - lam[0];
  v.noalias() = es.eigenvectors() * (es.eigenvectors().transpose() * rhs).cwiseQuotient(lam);
  return v.allFinite();
}

}  // namespace sqam::detail
