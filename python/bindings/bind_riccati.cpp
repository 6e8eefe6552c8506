// Bindings: Riccati equations / LQR and zero-order hold, for any size up to 12 states and 4 inputs
// (one bounded-size instantiation of each solver serves every size).
#include <cmath>
#include <limits>
#include <string>
#include <type_traits>

#include <hitchdyn/discretize.hpp>
#include <hitchdyn/riccati.hpp>

#include "common.hpp"

namespace py = pybind11;
using namespace hitchdyn;
using namespace hitchdyn::py_bind;

namespace {

constexpr int kMaxN = 12;  // largest state count from Python
constexpr int kMaxM = 4;   // largest input count from Python
using DynN = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxN, kMaxN>;
using DynB = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxN, kMaxM>;
using DynR = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxM, kMaxM>;
using DynK = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxM, kMaxN>;

// The state and input counts of (A, B), within the bounded sizes (Riccati and c2d alike).
void system_sizes(const py::handle& A, const py::handle& B, py::ssize_t& n, py::ssize_t& mm) {
  const Array a = real_array(A, "A");  // throws TypeError itself for a non-array
  const Array b = real_array(B, "B");
  if (a.ndim() != 2) throw py::value_error("A must be a 2-D array");
  if (b.ndim() != 2) throw py::value_error("B must be a 2-D array");
  n = a.shape(0);
  mm = b.shape(1);
  if (n < 1 || n > kMaxN)
    throw py::value_error("A has " + std::to_string(n) + " states: must be between 1 and " + std::to_string(kMaxN));
  if (mm < 1 || mm > kMaxM)
    throw py::value_error("B has " + std::to_string(mm) + " inputs: must be between 1 and " + std::to_string(kMaxM));
}

py::dict info_dict(const RiccatiInfo& inf) {
  py::dict d;
  d["iterations"] = inf.iterations;
  d["refinements"] = inf.refinements;
  d["residual"] = inf.residual;
  d["residual_base"] = inf.residual_base;
  d["rcond"] = inf.rcond;
  d["margin"] = inf.margin;
  d["backward"] = inf.backward;
  d["balanced"] = inf.balanced;
  return d;
}

/// Why a solve was IllConditioned, from the diagnostics it reached: only the numbers it computed.
std::string ill_conditioned_reason(const RiccatiInfo& inf, const RiccatiOptions& o, bool discrete) {
  if (!std::isfinite(inf.rcond))
    return ": the iteration overflowed (the matrix to factor is not finite); scale the problem";
  const double rcond_min = discrete ? o.sda_rcond_min : o.rcond_min;
  if (!(inf.rcond > rcond_min))
    return ": the linear solve is singular to working precision (reciprocal condition " + num(inf.rcond) +
           ", must be > " + num(rcond_min) + ")";
  if (!std::isfinite(inf.residual)) return ": the solution is not finite";
  if (std::isinf(inf.backward))
    return ": the check of the solution overflows (its backward error is not finite); scale the problem";
  if (!(inf.residual <= o.residual_max))
    return ": relative residual " + num(inf.residual) + " of the solution, must be <= " + num(o.residual_max);
  if (discrete) return ": the gain could not be formed from the solution (R + B' X B not positive definite)";
  return ": the solution is not finite";
}

template <class S>
struct is_dare : std::false_type {};
template <class T, int N, int M, int MN, int MM>
struct is_dare<DareSolver<T, N, M, MN, MM>> : std::true_type {};

template <class Solver>
py::tuple riccati_py(const py::object& A, const py::object& B, const py::object& Q, const py::object& R,
                     int max_refinements, const char* what) {
  py::ssize_t n, mm;
  system_sizes(A, B, n, mm);
  const DynN Am = from_numpy<DynN>(A, "A", n, n);
  const DynB Bm = from_numpy<DynB>(B, "B", n, mm);
  const DynN Qm = from_numpy<DynN>(Q, "Q", n, n);
  const DynR Rm = from_numpy<DynR>(R, "R", mm, mm);
  if (max_refinements < 0 || max_refinements > 20)
    throw py::value_error("max_refinements = " + std::to_string(max_refinements) + " is invalid: must be in [0, 20]");
  Solver s;
  s.options.max_refinements = max_refinements;
  DynN X(n, n);
  DynK K(mm, n);
  RiccatiInfo inf;
  Status st;
  {
    py::gil_scoped_release nogil;
    st = s.solve(Am, Bm, Qm, Rm, X, K, &inf);
  }
  if (st == Status::InvalidArgument)
    raise_riccati_error(std::string(what) + ": Q must be symmetric positive semi-definite and R symmetric positive "
                        "definite (InvalidArgument)", st);
  if (st != Status::Ok) {
    std::string msg = std::string(what) + ": " + status_message(st) + " (" + status_name(st) + ")";
    if (st == Status::NotStabilizable) msg += ": (A, B) has an unstable mode that B cannot reach (PBH test)";
    if (st == Status::NoStabilizingSolution)
      msg += ": the Hamiltonian/symplectic spectrum touches the stability boundary (e.g. (Q, A) not detectable there)";
    if (st == Status::IllConditioned) msg += ill_conditioned_reason(inf, s.options, is_dare<Solver>::value);
    if (st == Status::NotConverged && inf.backward > 0.0)
      msg += std::string(": ") + (is_dare<Solver>::value ? "normalized residual " : "backward error ") +
             num(inf.backward) + " of the solution, must be <= " +
             num(s.options.backward_factor * double(n) * std::numeric_limits<double>::epsilon());
    raise_riccati_error(msg, st);
  }
  return py::make_tuple(to_numpy(X), to_numpy(K), info_dict(inf));
}

py::tuple c2d_py(const py::object& A, const py::object& B, double Ts) {
  py::ssize_t n, mm;
  system_sizes(A, B, n, mm);
  if (!std::isfinite(Ts) || !(Ts > 0.0)) throw py::value_error("Ts = " + num(Ts) + " s is invalid: must be > 0 s");
  const DynN Am = from_numpy<DynN>(A, "A", n, n);
  const DynB Bm = from_numpy<DynB>(B, "B", n, mm);
  DynN Ad(n, n);
  DynB Bd(n, mm);
  const Status st = c2d<double, Eigen::Dynamic, Eigen::Dynamic, kMaxN, kMaxM>(Am, Bm, Ts, Ad, Bd);
  if (st != Status::Ok) raise_status(st, "c2d");
  return py::make_tuple(to_numpy(Ad), to_numpy(Bd));
}

// X with A' X + X A + C = 0 (or the Stein equation A' X A - X + C = 0), by the core's solver; None
// when the equation is singular in double precision or the Schur form cannot be had.
py::object lyapunov_py(const py::object& A, const py::object& C, bool discrete) {
  const Array a = real_array(A, "A");
  if (a.ndim() != 2 || a.shape(0) != a.shape(1)) throw py::value_error("A must be a square 2-D array");
  const py::ssize_t n = a.shape(0);
  if (n < 1 || n > kMaxN)
    throw py::value_error("A has " + std::to_string(n) + " states: must be between 1 and " + std::to_string(kMaxN));
  const DynN Am = from_numpy<DynN>(A, "A", n, n);
  const DynN Cm = from_numpy<DynN>(C, "C", n, n);
  DynN X(n, n);
  const Status st = detail::lyapunov<double, Eigen::Dynamic, kMaxN>(Am, Cm, discrete, X);
  if (st != Status::Ok) return py::none();
  return to_numpy(X);
}

}  // namespace

void bind_riccati(py::module_& m) {
  m.def("care", &riccati_py<CareSolver<double, Eigen::Dynamic, Eigen::Dynamic, kMaxN, kMaxM>>, py::arg("A"), py::arg("B"),
        py::arg("Q"), py::arg("R"), py::arg("max_refinements") = 3, py::arg("what") = "care",
        "Continuous algebraic Riccati equation: (X, K = R^-1 B' X, info). Up to 12 states and 4 inputs.");
  m.def("dare", &riccati_py<DareSolver<double, Eigen::Dynamic, Eigen::Dynamic, kMaxN, kMaxM>>, py::arg("A"), py::arg("B"),
        py::arg("Q"), py::arg("R"), py::arg("max_refinements") = 3, py::arg("what") = "dare",
        "Discrete algebraic Riccati equation: (X, K = (R + B' X B)^-1 B' X A, info). Up to 12 states, 4 inputs.");
  m.def("lyapunov", &lyapunov_py, py::arg("A"), py::arg("C"), py::arg("discrete") = false,
        "X with A' X + X A + C = 0 (discrete: A' X A - X + C = 0), or None when singular. Up to 12 states.");
  m.def("c2d", &c2d_py, py::arg("A"), py::arg("B"), py::arg("Ts"),
        "Zero-order-hold discretization (Ad, Bd) by the matrix exponential.");
}
