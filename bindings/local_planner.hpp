#pragma once
// What the bindings of the two local planners (bind_planner.cpp: PlanarPlanner over z_sys,
// bind_whole_body.cpp: WholeBodyPlanner over the 3D state) share: the potential evaluation, the
// evaluate() method, run()'s samples and the common fields of run()'s info.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>

#include <algorithm>
#include <vector>

#include "arrays.hpp"

namespace sqam::bind {

/// A potential evaluation (PotentialEval, WholeBodyEval) as a dict: W and its parts, grad, hess,
/// hess_zu (copies), min_distance, active_pairs.
template <class Eval>
py::dict potential_dict(const Eval& e) {
  py::dict d;
  d["W"] = e.W;
  d["W_px"] = e.W_px;
  d["W_tgt"] = e.W_tgt;
  d["W_post"] = e.W_post;
  d["grad"] = e.grad;
  d["hess"] = e.hess;
  d["hess_zu"] = e.hess_zu;
  d["min_distance"] = e.min_distance;
  d["active_pairs"] = e.active_pairs;
  return d;
}

/// cls.evaluate(z, u, order=2, update_proxies=True): W, d_z W, d2_zz W, d2_zu W at (z, u) of a
/// planner over NZ states and NU attracting-pose coordinates; `zname` names the state argument.
template <class Planner, class Eval, int NZ, int NU, class Cls>
void def_evaluate(Cls& cls, const char* zname, const char* doc) {
  cls.def("evaluate", [zname](Planner& p, const py::handle& z, const py::handle& u, int order, bool update) {
    if (order < 0 || order > 2) fail("order must be 0, 1 or 2, got ", order);
    Eval e;
    if (update) p.evaluate(finite_vec<NZ>(z, zname), finite_vec<NU>(u, "u"), order, e);
    else p.evaluate_frozen(finite_vec<NZ>(z, zname), finite_vec<NU>(u, "u"), order, e);
    return potential_dict(e);
  }, py::arg(zname), py::arg("u"), py::arg("order") = 2, py::arg("update_proxies") = true, doc);
}

/// run()'s first k samples as arrays s (k,), z (k, NZ), u (k, NU) from the row-major buffers.
template <int NZ, int NU>
py::tuple samples_tuple(const std::vector<double>& s, const std::vector<double>& z, const std::vector<double>& u,
                        py::ssize_t k) {
  py::array_t<double> so(k), zo({k, py::ssize_t(NZ)}), uo({k, py::ssize_t(NU)});
  std::copy(s.begin(), s.begin() + k, so.mutable_data());
  std::copy(z.begin(), z.begin() + NZ * k, zo.mutable_data());
  std::copy(u.begin(), u.begin() + NU * k, uo.mutable_data());
  return py::make_tuple(so, zo, uo);
}

/// The fields both planners' run() info has (LocalPlanInfo, WholeBodyPlanInfo), into d.
template <class Info>
void plan_info_fields(const Info& info, py::dict& d) {
  d["samples"] = info.samples;
  d["steps"] = info.steps;
  d["settle_steps"] = info.settle_steps;
  d["evaluations"] = info.evaluations;
  d["halvings"] = info.halvings;
  d["levenberg"] = info.levenberg;
  d["final_gradient"] = info.final_gradient;
  d["min_distance"] = info.min_distance;
}

}  // namespace sqam::bind
