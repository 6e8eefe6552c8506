// Bindings: what the Riccati and discretization units share: the size bounds of the bounded-size
// instantiations, the argument checks, and the solve-and-raise wrapper of the CARE and DARE solvers.
// The two Riccati solvers are instantiated in one unit (bind_riccati.cpp: they share most of their
// code), c2d and the Lyapunov equation in another (bind_discretize.cpp).
#pragma once

#include <cmath>
#include <limits>
#include <string>
#include <type_traits>

#include <hitchdyn/riccati.hpp>

#include "common.hpp"

namespace hitchdyn::py_bind::riccati_glue {

namespace py = pybind11;


inline constexpr int kMaxN = 12;  // largest state count from Python
inline constexpr int kMaxM = 4;   // largest input count from Python
using DynN = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxN, kMaxN>;
using DynB = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxN, kMaxM>;
using DynR = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxM, kMaxM>;
using DynK = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxM, kMaxN>;

// The state and input counts of (A, B), within the bounded sizes (Riccati and c2d alike).
inline void system_sizes(const py::handle& A, const py::handle& B, py::ssize_t& n, py::ssize_t& mm) {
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

inline py::dict info_dict(const RiccatiInfo& inf) {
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
inline std::string ill_conditioned_reason(const RiccatiInfo& inf, const RiccatiOptions& o, bool discrete) {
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
  if (discrete)
    return ": the gain could not be formed from the solution (R + B' X B not positive definite, or singular to "
           "about 12 digits)";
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
  if (st == Status::InvalidArgument) {
    // which input broke its bound, by the solver's own checks (the same verdicts, not a second test)
    std::string why;
    if (!Am.allFinite() || !Bm.allFinite())
      why = "A and B must be finite";
    else if (!detail::symmetric_psd<double, Eigen::Dynamic, kMaxN>(Qm))
      why = "Q must be symmetric and positive semi-definite (asymmetry and smallest eigenvalue within 1e-10 of its "
            "largest entry)";
    else if (!detail::symmetric_pd<double, Eigen::Dynamic, kMaxM>(Rm))
      why = "R must be symmetric (asymmetry within 1e-10 of its largest entry) and positive definite";
    else
      why = "Q must be symmetric positive semi-definite and R symmetric positive definite";
    raise_riccati_error(std::string(what) + ": " + why + " (InvalidArgument)", st);
  }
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

}  // namespace hitchdyn::py_bind::riccati_glue
