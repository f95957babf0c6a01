// Explicit instantiation of the dense QP solver at the default capacities (16 variables,
// 256 rows), which the Python bindings and the controller use.
#include <sqam/detail/dense_qp_impl.hpp>

namespace sqam {
template class DenseQP<16, 256>;
template ValidationError validate<16, 256>(const DenseQPProblem<16, 256>&) noexcept;
}  // namespace sqam
