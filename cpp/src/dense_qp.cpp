// Explicit instantiation of the dense QP solver at the default capacities (16 variables,
// 256 rows), which the Python bindings use, and at the controller's (9 variables, 252 rows).
#include <sqam/detail/dense_qp_impl.hpp>

namespace sqam {
template class DenseQP<16, 256>;
template ValidationError validate<16, 256>(const DenseQPProblem<16, 256>&) noexcept;
template class DenseQP<9, 252>;
template ValidationError validate<9, 252>(const DenseQPProblem<9, 252>&) noexcept;
}  // namespace sqam
