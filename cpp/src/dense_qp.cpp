// Explicit instantiations of the dense QP solver: the default capacities (16 variables, 256
// rows; the Python bindings and the tests) and the controller's (9 variables, 12 thrust rows +
// 240 barrier rows), per-row penalties (the tests compare it with the default capacities) and
// shared penalties (the controller's ControlQP).
#include <sqam/detail/dense_qp_impl.hpp>

namespace sqam {
template class DenseQP<16, 256>;
template ValidationError validate<16, 256>(const DenseQPProblem<16, 256>&) noexcept;
template class DenseQP<9, 252>;
template ValidationError validate<9, 252>(const DenseQPProblem<9, 252>&) noexcept;
template class DenseQP<9, 252, 1>;
template ValidationError validate<9, 252, 1>(const DenseQPProblem<9, 252, 1>&) noexcept;
}  // namespace sqam
