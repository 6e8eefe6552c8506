// hitchdyn Python bindings: shared conversion and error helpers (the Python edge only:
// here bad input becomes ValueError / TypeError whose message names the argument and the bound).
#pragma once

#include <cmath>
#include <initializer_list>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

#include <pybind11/complex.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <hitchdyn/models.hpp>
#include <hitchdyn/params.hpp>
#include <hitchdyn/status.hpp>
#include <hitchdyn/types.hpp>

#include "errors.hpp"

namespace hitchdyn::py_bind {

namespace py = pybind11;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline const char* field_unit(Field f) {
  switch (f) {
    case Field::m1: case Field::m2: return "kg";
    case Field::Iz1: case Field::Iz2: return "kg m^2";
    case Field::a1: case Field::b1: case Field::c: case Field::a2: case Field::b2: case Field::L2: return "m";
    case Field::Cf: case Field::Cr: case Field::Ct: return "N/rad";
    case Field::u: return "m/s";
    default: return "";
  }
}

inline std::string num(double x) {
  std::ostringstream os;
  os.precision(12);
  os << x;
  return os.str();
}

/// The bound a failed check broke, in words: "> 0 kg", "finite", "> -3.2 m (= -a2)", "finite and >= 0.5 m/s".
inline std::string bound_words(const Check& c) {
  const std::string unit = field_unit(c.field);
  if (c.field == Field::u) return "finite and >= " + num(c.bound) + " m/s";
  if (!c.finite) return "finite";
  if (c.field == Field::b2) return "> " + num(c.bound) + " m (= -a2)";
  return (c.inclusive ? ">= " : "> ") + num(c.bound) + (unit.empty() ? "" : " " + unit);
}

/// "m2 = -5 kg is invalid: must be > 0 kg"
inline std::string describe(const Check& c) {
  std::string name = field_name(c.field);
  const std::string unit = field_unit(c.field);
  std::string msg = name + " = " + num(c.value) + (unit.empty() ? "" : " " + unit) + " is invalid: ";
  if (c.field == Field::u) return msg + "the forward speed must be " + bound_words(c) + " (the lowest speed accepted)";
  if (!c.finite) return msg + "must be finite";
  if (c.field == Field::b2) return msg + "l2 = a2 + b2 must be > 0, so b2 must be " + bound_words(c);
  return msg + "must be " + bound_words(c);
}

/// A failed check as a hitchdyn.ParameterError naming the field, its value and the bound.
[[noreturn]] inline void raise_check(const Check& c, const std::string& prefix = "") {
  raise_parameter_error(prefix + describe(c), field_name(c.field), py::float_(c.value), bound_words(c));
}

inline void require(const Check& c) {
  if (!c) raise_check(c);
}

inline double speed_arg(double u) {
  require(validate_speed(u));
  return u;
}

/// A Status as a ValueError naming what failed.
[[noreturn]] inline void raise_status(Status s, const std::string& what) {
  throw py::value_error(what + ": " + status_message(s) + " (" + status_name(s) + ")");
}

/// obj as a float64 array if it holds real numbers (bool, integer or floating dtype), else
/// TypeError naming `name`: complex values (whose imaginary part a cast would drop), strings
/// (which a cast would parse) and objects are refused.
inline Array real_array(const py::handle& obj, const char* name) {
  Array a;
  try {
    const py::array raw = py::array::ensure(obj);
    if (raw) {
      const char k = raw.dtype().kind();
      if (k != 'b' && k != 'i' && k != 'u' && k != 'f')
        throw py::type_error(std::string(name) + " must be an array of real numbers, got dtype " +
                             std::string(py::str(raw.dtype())));
      a = Array::ensure(raw);
    }
  } catch (const py::error_already_set&) {
    a = Array();
  }
  if (!a) throw py::type_error(std::string(name) + " must be an array of numbers");
  return a;
}

/// A float64 array of exactly `shape` (-1: any length), its values not checked (per-lane or per-case
/// data whose bad values become a status), else a ParameterError naming `name` and the shape.
inline Array shaped_array(const py::handle& obj, const char* name, std::initializer_list<py::ssize_t> shape) {
  const Array a = real_array(obj, name);
  bool ok = a.ndim() == static_cast<py::ssize_t>(shape.size());
  if (ok) {
    int i = 0;
    for (py::ssize_t n : shape) {
      if (n >= 0 && a.shape(i) != n) ok = false;
      ++i;
    }
  }
  if (!ok) {
    std::string want = "(";
    int i = 0;
    for (py::ssize_t n : shape) want += (i++ ? ", " : "") + (n < 0 ? std::string("N") : std::to_string(n));
    want += shape.size() == 1 ? ",)" : ")";
    std::string got = "(";
    for (py::ssize_t k = 0; k < a.ndim(); ++k) got += (k ? ", " : "") + std::to_string(a.shape(k));
    got += a.ndim() == 1 ? ",)" : ")";
    raise_parameter_error(std::string(name) + " must have shape " + want + ", got " + got, name, py::str(got),
                          "shape " + want);
  }
  return a;
}

/// A float64 array of exactly `shape`, finite, else a ValueError naming `name`.
inline Array as_array(const py::handle& obj, const char* name, std::initializer_list<py::ssize_t> shape) {
  const Array a = shaped_array(obj, name, shape);
  const double* d = a.data();
  for (py::ssize_t k = 0; k < a.size(); ++k)
    if (!std::isfinite(d[k])) throw py::value_error(std::string(name) + " must be finite, got " + num(d[k]) + " at index " + std::to_string(k));
  return a;
}

inline State<> as_state(const py::handle& obj, const char* name) {
  const Array a = as_array(obj, name, {4});
  State<> x(a.data()[0], a.data()[1], a.data()[2], a.data()[3]);
  if (!(std::abs(x[kTheta]) < kMaxHitchAngle))
    raise_parameter_error(std::string(name) + "[3] (theta) = " + num(x[kTheta]) + " rad is invalid: |theta| must be < " +
                              num(kMaxHitchAngle) + " rad (89.9 deg)",
                          std::string(name) + "[3]", py::float_(x[kTheta]), "|theta| < " + num(kMaxHitchAngle) + " rad");
  return x;
}

inline Input<> as_input(const py::handle& obj, const char* name) {
  const Array a = as_array(obj, name, {3});
  Input<> d(a.data()[0], a.data()[1], a.data()[2]);
  for (int i = 0; i < 3; ++i)
    if (!(std::abs(d[i]) < detail::kMaxSteer))
      raise_parameter_error(std::string(name) + "[" + std::to_string(i) + "] = " + num(d[i]) +
                                " rad is invalid: |steer| must be < pi/2 rad",
                            std::string(name) + "[" + std::to_string(i) + "]", py::float_(d[i]), "|steer| < pi/2 rad");
  return d;
}

inline ModelKind model_kind(const std::string& s) {
  if (s == "linear") return ModelKind::Linear;
  if (s == "nonlinear") return ModelKind::Nonlinear;
  if (s == "exact") return ModelKind::Exact;
  throw py::value_error("model = '" + s + "' is invalid: must be one of 'linear', 'nonlinear', 'exact'");
}

/// Raise for a failed model setup: the parameter check if it failed, else the status.
[[noreturn]] inline void raise_setup(Status s, const Check& c,
                                     const char* what = "model setup (parameters valid but too extreme for double precision)") {
  if (!c) raise_check(c);
  raise_status(s, what);
}

// ---- the numpy converter pair: every matrix crosses the edge through these two -------------------

/// A matrix or vector as a new float64 array (C order): shape (rows,) for a column vector of
/// fixed width 1, else (rows, cols).
template <class Derived>
py::array_t<double> to_numpy(const Eigen::MatrixBase<Derived>& m) {
  const py::ssize_t rows = m.rows(), cols = m.cols();
  py::array_t<double> a(Derived::ColsAtCompileTime == 1 ? std::vector<py::ssize_t>{rows}
                                                        : std::vector<py::ssize_t>{rows, cols});
  double* d = a.mutable_data();
  for (py::ssize_t i = 0; i < rows; ++i)
    for (py::ssize_t j = 0; j < cols; ++j) d[i * cols + j] = m(i, j);
  return a;
}

/// obj as a matrix of type Mt with `rows` x `cols` entries (-1: any), checked as as_array does
/// (real, that shape, finite; else TypeError / ValueError naming `name`).
template <class Mt>
Mt from_numpy(const py::handle& obj, const char* name, py::ssize_t rows, py::ssize_t cols) {
  const Array a = as_array(obj, name, {rows, cols});
  Mt out;
  out.resize(a.shape(0), a.shape(1));
  const py::ssize_t nc = a.shape(1);
  for (py::ssize_t i = 0; i < a.shape(0); ++i)
    for (py::ssize_t j = 0; j < nc; ++j) out(i, j) = a.data()[i * nc + j];
  return out;
}

/// A setup call of the core for (p, u): the speed checked first (ValueError naming u and its
/// bound), then f(Check*) run; a refused parameter set is raised by its check, any other failure
/// by its status, named `what`.
template <class F>
void call_setup(double u, F&& f, const char* what = "model setup (parameters valid but too extreme for double precision)") {
  speed_arg(u);
  Check c;
  const Status s = f(&c);
  if (s != Status::Ok) raise_setup(s, c, what);
}

/// Build the model of `kind` for (p, u) and call f(model). Parameters are validated by init.
template <class F>
auto with_model(ModelKind kind, const Params<>& p, double u, F&& f) {
  auto run = [&](auto m) {
    call_setup(u, [&](Check* c) { return m.init(p, u, c); });
    return f(m);
  };
  switch (kind) {
    case ModelKind::Linear: return run(LinearModel<>{});
    case ModelKind::Nonlinear: return run(NonlinearModel<>{});
    case ModelKind::Exact: default: return run(ExactModel<>{});
  }
}

/// The first `rows` rows of each named output array of a run, in a dict.
inline py::dict first_rows(std::size_t rows, std::initializer_list<std::pair<const char*, py::array>> arrays) {
  const py::slice keep(0, static_cast<py::ssize_t>(rows), 1);
  py::dict out;
  for (const auto& kv : arrays) out[kv.first] = kv.second[keep];
  return out;
}

/// How a run ended, for a simulate() and a closed-loop run alike (SimResult, ClosedLoopResult): the
/// rows, the time of the last row (from the start), whether it is a crossing row, and the step
/// bound and pole of a StepTooLong stop.
template <class Result>
void put_stop(py::dict& out, const Result& r) {
  out["rows"] = r.rows;
  out["t_stop"] = r.t_stop;
  out["crossing_row"] = r.crossing_row;
  out["h_max"] = r.h_max;
  out["pole"] = r.pole;
}

/// What a closed-loop run reports beside its rows: the plant's status, the ticks and warnings, and
/// how it ended (put_stop).
template <class Result>
void put_loop_summary(py::dict& out, const Result& r) {
  out["plant_status"] = r.plant_status;
  out["ticks"] = r.ticks;
  out["warnings"] = r.warnings;
  put_stop(out, r);
}

}  // namespace hitchdyn::py_bind
