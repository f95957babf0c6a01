// Bindings of the dense QP solver: solve_qp (one solve, numpy in and out) and bench_qp (the
// solve loop timed in C++, so Python call overhead stays out of benchmark figures).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <sqam/dense_qp.hpp>

#include <chrono>
#include <cmath>
#include <memory>
#include <vector>

#include "arrays.hpp"
#include "bind.hpp"

namespace sqam::bind {
namespace {

using QP = DenseQP<16, 256>;

/// What Python receives: copies of the leading blocks of DenseQPResult.
struct PyQPResult {
  Status status = Status::NotInitialized;
  Eigen::VectorXd x, y, z, slack;
  DenseQPInfo info;
  std::vector<int> active_rows;
  std::vector<bool> active_relaxed;
};

[[noreturn]] void bad_shape(const char* name, const std::string& expected, const Arr& a) {
  fail("solve_qp: ", name, " must have shape ", expected, ", got ", shape_str(a));
}

/// An input of solve_qp / bench_qp (TypeError if numpy cannot read it as floats).
Arr as_array(const py::handle& obj, const char* name) { return array_of(obj, ("solve_qp: " + std::string(name)).c_str()); }

/// NaN (and +-inf unless allow_inf) refused, in solve_qp's words.
void check_finite(const Arr& a, const char* name, bool allow_inf = false) {
  const py::ssize_t i = first_bad(a, allow_inf ? Entries::NoNaN : Entries::Finite);
  if (i >= 0) fail("solve_qp: ", name, " has a non-finite entry ", a.data()[i], " at flat index ", i);
}

/// Fill a problem from numpy inputs (one problem: P (n,n), q (n,), G (m,n), h (m,)).
void fill_problem(QP::Problem& p, const double* P, const double* q, const double* G, const double* h, int n, int m,
                  const Arr* lb, const Arr* ub, const std::vector<bool>* soft, const Arr* r1, const Arr* r2) {
  p = QP::Problem{};
  p.n = n;
  p.m = m;
  bool diag = true;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      p.P(i, j) = P[i * n + j];
      if (i != j && P[i * n + j] != 0.0) diag = false;
    }
  p.diagonal_P = diag;
  for (int j = 0; j < n; ++j) p.q[j] = q[j];
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < n; ++j) p.G(i, j) = G[i * n + j];
    p.h[i] = h[i];
  }
  if (lb != nullptr || ub != nullptr) {
    p.has_bounds = true;
    for (int j = 0; j < n; ++j) {
      if (lb != nullptr) p.lb[j] = lb->data()[j];
      if (ub != nullptr) p.ub[j] = ub->data()[j];
    }
  }
  if (soft != nullptr)
    for (int i = 0; i < m; ++i) {
      p.soft[i] = (*soft)[i];
      p.rho_linear[i] = r1->size() == 1 ? r1->data()[0] : r1->data()[i];
      p.rho_quadratic[i] = r2->size() == 1 ? r2->data()[0] : r2->data()[i];
    }
}

void raise_validation(const ValidationError& e, int n) {
  if (e.ok()) return;
  std::ostringstream os;
  if (e.code == Error::NotPositiveDefinite) {
    const int j = e.index >= 0 ? e.index / std::max(n, 1) : 0;
    os << "P is not positive definite (Cholesky pivot " << j << " fails; P[" << j << ", " << j << "] = " << e.value
       << "); the solver needs a strictly convex cost";
  } else if (e.code == Error::InvalidDimension) {
    os << e.field << " = " << e.value << " exceeds the solver capacity (n <= " << QP::kNMax << ", m <= " << QP::kMMax << ")";
  } else {
    os << e.field;
    if (e.index >= 0) os << " (flat index " << e.index << ")";
    os << " = " << e.value << " is invalid (" << to_string(e.code) << ")";
  }
  fail("solve_qp: ", os.str());
}

PyQPResult to_py(const QP::Result& r, int n, int m) {
  PyQPResult o;
  o.status = r.status;
  o.x = r.x.head(n);
  o.y = r.y.head(m);
  o.z = r.z.head(n);
  o.slack = r.slack.head(m);
  o.info = r.info;
  for (int k = 0; k < r.active_set.size; ++k) {
    o.active_rows.push_back(r.active_set.rows[k]);
    o.active_relaxed.push_back(r.active_set.relaxed[k]);
  }
  return o;
}

struct Inputs {
  Arr P, q, G, h, lb, ub, r1, r2;
  bool has_lb = false, has_ub = false, has_soft = false;
  std::vector<bool> soft;
  int n = 0, m = 0;
};

/// Parse and validate inputs; `batch` allows a leading sequence axis on P, q, G, h.
Inputs parse(const py::object& P, const py::object& q, const py::object& G, const py::object& h, const py::object& lb,
             const py::object& ub, const py::object& soft, const py::object& rho_linear,
             const py::object& rho_quadratic, bool batch, py::ssize_t* count) {
  Inputs in;
  in.P = as_array(P, "P");
  in.q = as_array(q, "q");
  const int pd = batch && in.P.ndim() == 3 ? 1 : 0;
  if (in.P.ndim() != 2 + pd || in.P.shape(pd) != in.P.shape(pd + 1)) bad_shape("P", batch ? "(n, n) or (K, n, n)" : "(n, n)", in.P);
  const py::ssize_t K = pd ? in.P.shape(0) : 1;
  if (count) *count = K;
  const py::ssize_t n = in.P.shape(pd);
  if (n < 1 || n > QP::kNMax) fail("solve_qp: P has n = ", n, " variables; this solver supports 1 <= n <= ", QP::kNMax);
  const std::string nn = std::to_string(n);
  if (in.q.ndim() != 1 + pd || in.q.shape(pd) != n || (pd && in.q.shape(0) != K))
    bad_shape("q", pd ? "(K, " + nn + ")" : "(" + nn + ",)", in.q);
  if (G.is_none() != h.is_none()) fail("solve_qp: G and h must be given together (G is ", G.is_none() ? "None" : "given", ")");
  py::ssize_t m = 0;
  if (!G.is_none()) {
    in.G = as_array(G, "G");
    in.h = as_array(h, "h");
    if (in.G.ndim() != 2 + pd || in.G.shape(pd + 1) != n || (pd && in.G.shape(0) != K))
      bad_shape("G", pd ? "(K, m, " + nn + ")" : "(m, " + nn + ")", in.G);
    m = in.G.shape(pd);
    const std::string mm = std::to_string(m);
    if (in.h.ndim() != 1 + pd || in.h.shape(pd) != m || (pd && in.h.shape(0) != K))
      bad_shape("h", pd ? "(K, " + mm + ")" : "(" + mm + ",)", in.h);
    if (m > QP::kMMax) fail("solve_qp: G has m = ", m, " rows; this solver supports m <= ", QP::kMMax);
  } else {
    in.G = Arr(std::vector<py::ssize_t>{0});
    in.h = Arr(std::vector<py::ssize_t>{0});
  }
  in.n = static_cast<int>(n);
  in.m = static_cast<int>(m);
  check_finite(in.P, "P");
  check_finite(in.q, "q");
  check_finite(in.G, "G");
  check_finite(in.h, "h");
  // Symmetry: the solver reads the lower triangle; a non-symmetric P is a caller bug.
  for (py::ssize_t k = 0; k < K; ++k) {
    const double* Pk = in.P.data() + k * n * n;
    for (py::ssize_t i = 0; i < n; ++i)
      for (py::ssize_t j = 0; j < i; ++j) {
        const double a = Pk[i * n + j], b = Pk[j * n + i];
        if (std::fabs(a - b) > 1e-12 * (1.0 + std::fabs(a) + std::fabs(b)))
          fail("solve_qp: P must be symmetric; P[", i, ", ", j, "] = ", a, " but P[", j, ", ", i, "] = ", b);
      }
  }
  auto bound = [&](const py::object& o, const char* name, Arr& dst, bool& has) {
    if (o.is_none()) return;
    dst = as_array(o, name);
    if (dst.ndim() != 1 || dst.shape(0) != n) bad_shape(name, "(" + nn + ",)", dst);
    check_finite(dst, name, true);
    has = true;
  };
  bound(lb, "lb", in.lb, in.has_lb);
  bound(ub, "ub", in.ub, in.has_ub);
  if (!soft.is_none()) {
    auto s = py::array_t<bool, py::array::c_style | py::array::forcecast>::ensure(soft);
    if (!s || s.ndim() != 1 || s.shape(0) != m)
      fail("solve_qp: soft must be a boolean array of shape (", m, ",)", s ? ", got " + tuple_str(s.shape(), s.ndim()) : "");
    in.soft.assign(s.data(), s.data() + m);
    in.has_soft = true;
    auto rho = [&](const py::object& o, const char* name, Arr& dst) {
      dst = as_array(o, name);
      if (!(dst.size() == 1 || (dst.ndim() == 1 && dst.shape(0) == m)))
        bad_shape(name, "() or (" + std::to_string(m) + ",)", dst);
      for (py::ssize_t i = 0; i < dst.size(); ++i)
        if (!std::isfinite(dst.data()[i]) || dst.data()[i] < 0.0)
          fail("solve_qp: ", name, " must be finite and >= 0, got ", dst.data()[i], " at index ", i);
    };
    rho(rho_linear, "rho_linear", in.r1);
    rho(rho_quadratic, "rho_quadratic", in.r2);
  }
  return in;
}

void fill_from(QP::Problem& p, const Inputs& in, py::ssize_t k) {
  const int n = in.n, m = in.m;
  fill_problem(p, in.P.data() + k * n * n, in.q.data() + k * n, in.m ? in.G.data() + k * m * n : nullptr,
               in.m ? in.h.data() + k * m : nullptr, n, m, in.has_lb ? &in.lb : nullptr, in.has_ub ? &in.ub : nullptr,
               in.has_soft ? &in.soft : nullptr, &in.r1, &in.r2);
}

DenseQPSettings settings_from(int max_iterations) {
  DenseQPSettings s;
  if (max_iterations < 1) fail("solve_qp: max_iterations must be >= 1, got ", max_iterations);
  s.max_iterations = max_iterations;
  return s;
}

void set_warm(QP::WarmStart& w, const py::object& warm, int rows_total) {
  w.size = 0;
  if (warm.is_none()) return;
  py::object rows_obj = warm, rel_obj = py::none();
  if (py::isinstance<py::tuple>(warm) && py::len(warm) == 2) {
    rows_obj = warm.cast<py::tuple>()[0];
    rel_obj = warm.cast<py::tuple>()[1];
  }
  auto rows = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(rows_obj);
  if (!rows || rows.ndim() != 1)
    fail("solve_qp: warm_start must be (rows, relaxed) or an integer array of row indices, got ", py::repr(warm).cast<std::string>());
  if (rows.shape(0) > QP::kRowsMax) fail("solve_qp: warm_start has ", rows.shape(0), " rows, more than the solver capacity ", QP::kRowsMax);
  py::array_t<bool, py::array::c_style | py::array::forcecast> rel;
  if (!rel_obj.is_none()) {
    rel = py::array_t<bool, py::array::c_style | py::array::forcecast>::ensure(rel_obj);
    if (!rel || rel.ndim() != 1 || rel.shape(0) != rows.shape(0))
      fail("solve_qp: warm_start relaxed flags must match the rows array in length (", rows.shape(0), ")");
  }
  for (py::ssize_t k = 0; k < rows.shape(0); ++k) {
    const long long i = rows.data()[k];
    if (i < 0 || i >= rows_total) fail("solve_qp: warm_start row ", i, " is out of range [0, ", rows_total, ")");
    w.rows[w.size] = static_cast<std::int16_t>(i);
    w.relaxed[w.size++] = rel_obj.is_none() ? false : rel.data()[k];
  }
}

PyQPResult solve_qp_py(const py::object& P, const py::object& q, const py::object& G, const py::object& h,
                       const py::object& lb, const py::object& ub, const py::object& soft,
                       const py::object& rho_linear, const py::object& rho_quadratic, const py::object& warm_start,
                       int max_iterations) {
  const Inputs in = parse(P, q, G, h, lb, ub, soft, rho_linear, rho_quadratic, false, nullptr);
  auto qp = std::make_unique<QP>();
  raise_if(qp->setup(in.n, in.m, settings_from(max_iterations)), "solve_qp");
  fill_from(qp->problem(), in, 0);
  raise_validation(validate(qp->problem()), in.n);
  const int rows_total = in.m + (qp->problem().has_bounds ? 2 * in.n : 0);
  auto w = std::make_unique<QP::WarmStart>();
  set_warm(*w, warm_start, rows_total);
  auto r = std::make_unique<QP::Result>();
  qp->solve(*r, warm_start.is_none() ? nullptr : w.get());
  return to_py(*r, in.n, in.m);
}

/// Time `repeats` passes over a sequence of K problems; returns (ns per solve (repeats, K),
/// x of the last pass (K, n), status codes of the last pass (K,), iterations (repeats, K)).
py::tuple bench_qp_py(const py::object& P, const py::object& q, const py::object& G, const py::object& h,
                      int repeats, bool warm, int max_iterations) {
  py::ssize_t K = 1;
  const Inputs in = parse(P, q, G, h, py::none(), py::none(), py::none(), py::none(), py::none(), true, &K);
  if (repeats < 1) fail("bench_qp: repeats must be >= 1, got ", repeats);
  // Problems are converted up front so the timed loop only copies fixed-size data.
  std::vector<std::unique_ptr<QP::Problem>> probs;
  for (py::ssize_t k = 0; k < K; ++k) {
    probs.push_back(std::make_unique<QP::Problem>());
    fill_from(*probs.back(), in, k);
    raise_validation(validate(*probs.back()), in.n);
  }
  auto qp = std::make_unique<QP>();
  raise_if(qp->setup(in.n, in.m, settings_from(max_iterations)), "bench_qp");
  auto r = std::make_unique<QP::Result>();
  py::array_t<double> times({static_cast<py::ssize_t>(repeats), K});
  py::array_t<int> iters({static_cast<py::ssize_t>(repeats), K});
  py::array_t<double> X({K, static_cast<py::ssize_t>(in.n)});
  py::array_t<int> status(K);
  auto t = times.mutable_unchecked<2>();
  auto it = iters.mutable_unchecked<2>();
  auto x = X.mutable_unchecked<2>();
  auto st = status.mutable_unchecked<1>();
  {
    py::gil_scoped_release nogil;
    for (int rep = 0; rep < repeats; ++rep) {
      for (py::ssize_t k = 0; k < K; ++k) {
        qp->problem() = *probs[k];
        const auto t0 = std::chrono::steady_clock::now();
        if (warm) qp->solve_warm(*r);
        else qp->solve(*r);
        const auto t1 = std::chrono::steady_clock::now();
        t(rep, k) = static_cast<double>(std::chrono::duration_cast<std::chrono::nanoseconds>(t1 - t0).count());
        it(rep, k) = r->info.iterations;
        if (rep == repeats - 1) {
          for (int j = 0; j < in.n; ++j) x(k, j) = r->x[j];
          st(k) = static_cast<int>(r->status);
        }
      }
    }
  }
  return py::make_tuple(times, X, status, iters);
}

}  // namespace

void bind_qp(py::module_& m) {
  m.attr("QP_MAX_VARIABLES") = QP::kNMax;
  m.attr("QP_MAX_ROWS") = QP::kMMax;
  py::class_<DenseQPInfo>(m, "QPInfo", "Diagnostics of one dense QP solve")
      .def_readonly("iterations", &DenseQPInfo::iterations, "working-set changes and steps")
      .def_readonly("active_set", &DenseQPInfo::active_set, "rows in the final working set (incl. relaxed)")
      .def_readonly("max_slack", &DenseQPInfo::max_slack, "largest soft-row slack [units of h]")
      .def_readonly("solve_time_ns", &DenseQPInfo::solve_time_ns, "wall time of the C++ solve [ns]")
      .def_readonly("primal_residual", &DenseQPInfo::primal_residual, "max violation of hard rows and bounds")
      .def_readonly("dual_residual", &DenseQPInfo::dual_residual, "|Px + q + G'y + z|_inf")
      .def_readonly("complementarity", &DenseQPInfo::complementarity, "max |y_i (g_i x - h_i - s_i)|")
      .def_readonly("objective", &DenseQPInfo::objective, "cost incl. soft-row penalties")
      .def("__repr__", [](const DenseQPInfo& i) {
        std::ostringstream os;
        os << "QPInfo(iterations=" << i.iterations << ", active_set=" << i.active_set << ", max_slack=" << i.max_slack
           << ", solve_time_ns=" << i.solve_time_ns << ", primal_residual=" << i.primal_residual
           << ", dual_residual=" << i.dual_residual << ")";
        return os.str();
      });
  py::class_<PyQPResult>(m, "QPResult", "Result of solve_qp")
      .def_readonly("status", &PyQPResult::status)
      .def_readonly("x", &PyQPResult::x, "solution (n,)")
      .def_readonly("y", &PyQPResult::y, "multipliers of the rows of G (m,), >= 0")
      .def_readonly("z", &PyQPResult::z, "bound multipliers (n,): > 0 upper bound active, < 0 lower")
      .def_readonly("slack", &PyQPResult::slack, "soft-row slacks (m,), 0 for hard rows")
      .def_readonly("info", &PyQPResult::info)
      .def_property_readonly("active_set",
                             [](const PyQPResult& r) {
                               py::array_t<long long> a(static_cast<py::ssize_t>(r.active_rows.size()));
                               for (size_t k = 0; k < r.active_rows.size(); ++k) a.mutable_data()[k] = r.active_rows[k];
                               return a;
                             },
                             "working-set rows: i < m is G row i, m + j / m + n + j the upper / lower bound of x_j")
      .def_property_readonly("active_relaxed",
                             [](const PyQPResult& r) {
                               py::array_t<bool> a(static_cast<py::ssize_t>(r.active_relaxed.size()));
                               for (size_t k = 0; k < r.active_relaxed.size(); ++k) a.mutable_data()[k] = r.active_relaxed[k];
                               return a;
                             },
                             "per working-set row: relaxed soft row (multiplier >= rho_linear)");
  m.def("solve_qp", &solve_qp_py, py::arg("P"), py::arg("q"), py::arg("G") = py::none(), py::arg("h") = py::none(),
        py::arg("lb") = py::none(), py::arg("ub") = py::none(), py::arg("soft") = py::none(),
        py::arg("rho_linear") = 1e6, py::arg("rho_quadratic") = 0.0, py::arg("warm_start") = py::none(),
        py::arg("max_iterations") = 1000,
        "Dense strictly convex QP min 1/2 x'Px + q'x s.t. Gx <= h, lb <= x <= ub (dual active set).");
  m.def("bench_qp", &bench_qp_py, py::arg("P"), py::arg("q"), py::arg("G"), py::arg("h"), py::arg("repeats") = 1,
        py::arg("warm") = false, py::arg("max_iterations") = 1000,
        "Solve a sequence of K problems (leading axis optional) `repeats` times, timed in C++. "
        "Returns (ns per solve (repeats, K), x of the last pass (K, n), status codes (K,), iterations (repeats, K)).");
}

}  // namespace sqam::bind
