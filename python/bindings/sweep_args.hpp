// Bindings: the arguments of the sweeps (bind_analysis.cpp, bind_sweep_poles.cpp): the variable by
// name, every value checked before a batch runs, a 1-D array of values.
#pragma once

#include <string>
#include <vector>

#include <hitchdyn/sweep.hpp>

#include "common.hpp"

namespace hitchdyn::py_bind {

inline Variable variable(const std::string& name, bool scale_inertia, const char* arg) {
  Variable v;
  if (name == "b2/l2") {
    if (scale_inertia) throw py::value_error(std::string(arg) + ": scale_inertia applies to 'm2' only");
    v.field = Field::b2;
    v.scaling = Scaling::CgFraction;
    return v;
  }
  v.field = field_from_name(name.c_str());
  if (v.field == Field::None)
    throw py::value_error(std::string(arg) + " = '" + name +
                          "' is invalid: must be 'u', 'b2/l2' or a parameter field (m1, Iz1, a1, b1, c, m2, Iz2, "
                          "a2, b2, Cf, Cr, Ct)");
  if (scale_inertia) {
    if (v.field != Field::m2) throw py::value_error(std::string(arg) + ": scale_inertia applies to 'm2' only, got '" + name + "'");
    v.scaling = Scaling::InertiaWithMass;
  }
  return v;
}

/// Check every value of a sweep before the batch runs: the parameter set (and speed) it makes must be valid.
inline void check_values(const Params<>& base, double u, const Variable& var, const std::vector<double>& vals,
                  const char* arg) {
  for (std::size_t k = 0; k < vals.size(); ++k) {
    Params<> p = base;
    double uk = u;
    apply(var, vals[k], p, uk);
    Check c = validate(p);
    if (c) c = validate_speed(uk);
    if (!c) raise_check(c, std::string(arg) + "[" + std::to_string(k) + "] = " + num(vals[k]) + ": ");
  }
}

inline std::vector<double> vector_arg(const py::object& obj, const char* name) {
  const Array a = as_array(obj, name, {-1});
  if (a.shape(0) < 1) throw py::value_error(std::string(name) + " must have at least one value");
  return std::vector<double>(a.data(), a.data() + a.shape(0));
}

/// The checks of a two-variable grid before its batch: the variables set different fields, u_max (when
/// the critical speed is asked for), and every node a valid set (ParameterError naming the node).
inline void check_grid(const Params<>& p, double u, const std::string& name1, const Variable& v1,
                       const std::vector<double>& a, const std::string& name2, const Variable& v2,
                       const std::vector<double>& b, bool critical, double u_max) {
  // the fields each variable writes: they must not overlap, or one would overwrite the other
  auto writes = [](const Variable& v, Field f) {
    if (v.scaling == Scaling::InertiaWithMass) return f == Field::m2 || f == Field::Iz2;
    if (v.scaling == Scaling::CgFraction) return f == Field::a2 || f == Field::b2;
    return f == v.field;
  };
  const Field all[] = {Field::m1, Field::Iz1, Field::a1, Field::b1, Field::c,  Field::m2, Field::Iz2,
                       Field::a2, Field::b2,  Field::Cf, Field::Cr, Field::Ct, Field::u};
  for (Field f : all)
    if (writes(v1, f) && writes(v2, f))
      throw py::value_error("name1 = '" + name1 + "' and name2 = '" + name2 + "' both set " + field_name(f) +
                            ": the two variables of a grid must set different fields");
  if (critical && (!std::isfinite(u_max) || u_max < kMinSpeed))
    throw py::value_error("u_max = " + num(u_max) + " m/s is invalid: must be finite and >= " + num(kMinSpeed) + " m/s");
  // every node must be a valid set: check the whole grid before the batch
  for (std::size_t i = 0; i < a.size(); ++i)
    for (std::size_t j = 0; j < b.size(); ++j) {
      Params<> q = p;
      double uk = u;
      apply(v1, a[i], q, uk);
      apply(v2, b[j], q, uk);
      Check c = validate(q);
      if (c) c = validate_speed(uk);
      if (!c)
        raise_check(c, "grid node (values1[" + std::to_string(i) + "] = " + num(a[i]) + ", values2[" + std::to_string(j) +
                           "] = " + num(b[j]) + "): ");
    }
}


/// A two-variable grid's arguments, read and checked in one place (speed, the two variables, their
/// values, check_grid()).
struct GridArgs {
  Variable v1, v2;
  std::vector<double> a, b;
  py::ssize_t n1{0}, n2{0};
};

inline GridArgs grid_args(const Params<>& p, double u, const std::string& name1, const py::object& values1,
                          bool scale_inertia1, const std::string& name2, const py::object& values2,
                          bool scale_inertia2, bool critical, double u_max) {
  speed_arg(u);
  GridArgs g{variable(name1, scale_inertia1, "name1"), variable(name2, scale_inertia2, "name2"),
             vector_arg(values1, "values1"), vector_arg(values2, "values2")};
  check_grid(p, u, name1, g.v1, g.a, name2, g.v2, g.b, critical, u_max);
  g.n1 = static_cast<py::ssize_t>(g.a.size());
  g.n2 = static_cast<py::ssize_t>(g.b.size());
  return g;
}

/// A grid's statuses (n1 x n2, row-major) as an int array.
inline py::array_t<int> status_grid(const std::vector<Status>& st, py::ssize_t n1, py::ssize_t n2) {
  py::array_t<int> status({n1, n2});
  for (std::size_t k = 0; k < st.size(); ++k) status.mutable_data()[k] = static_cast<int>(st[k]);
  return status;
}

}  // namespace hitchdyn::py_bind
