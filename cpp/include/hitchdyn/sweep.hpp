// hitchdyn: batch parametric sweeps of the linear model (3) and its critical speed.
//
//   Variable          what a sweep changes: the forward speed u, any field of Params by name, the
//                     trailer mass with its yaw inertia scaled in proportion (Fig. 4), or the
//                     trailer CG position b2/l2 with l2 fixed (Fig. 5).
//   modal_sweep       modal analysis of A(p(value), u(value)) at every value, tracked along the
//                     sweep by eigenvector continuity (one call for a whole sweep).
//   stability_limit   the lowest forward speed at which (3) loses stability: bracketed on a
//                     uniform speed grid, then bisected on the spectral abscissa to a relative
//                     width of 1e-10; reports whether a complex pair (snaking) or a real pole
//                     (divergence) crosses, and the crossing frequency.
//   grid_sweep        two variables on a grid: spectral abscissa, trailer-mode damping and
//                     (optionally) the critical speed at every node.
//
// Outputs are caller-owned arrays; a point whose parameters are invalid gets its status set and
// its outputs left as they were (the sweep goes on). Units: SI, speeds [m/s], frequencies [rad/s]
// unless named _hz.
#pragma once

#include <cmath>
#include <cstring>
#include <limits>

#include "hitchdyn/modal.hpp"
#include "hitchdyn/models.hpp"
#include "hitchdyn/params.hpp"
#include "hitchdyn/status.hpp"

namespace hitchdyn {

/// How a sweep value is applied to the base parameter set.
enum class Scaling : std::int32_t {
  None = 0,          ///< set the field to the value
  InertiaWithMass,   ///< field m2 = value and Iz2 scaled by value / m2_base (Fig. 4)
  CgFraction,        ///< value = b2/l2 with l2 fixed: b2 = value l2, a2 = (1 - value) l2 (Fig. 5)
};

/// A sweep variable: a field (Field::u for the speed) and how to apply it.
struct Variable {
  Field field{Field::u};
  Scaling scaling{Scaling::None};
};

/// The field of a name as used in Params ("m1", ..., "Ct", and "u" for the speed); Field::None if unknown.
inline Field field_from_name(const char* name) noexcept {
  const Field all[] = {Field::m1, Field::Iz1, Field::a1, Field::b1, Field::c,  Field::m2, Field::Iz2,
                       Field::a2, Field::b2,  Field::Cf, Field::Cr, Field::Ct, Field::u};
  for (Field f : all)
    if (std::strcmp(field_name(f), name) == 0) return f;
  return Field::None;
}

/// Apply `value` of variable `var` to (p, u). Returns false for a variable that cannot be applied.
inline bool apply(const Variable& var, double value, Params<>& p, double& u) noexcept {
  switch (var.scaling) {
    case Scaling::InertiaWithMass:
      if (var.field != Field::m2) return false;
      p.Iz2 *= value / p.m2;
      p.m2 = value;
      return true;
    case Scaling::CgFraction: {
      const double l2 = p.l2();
      p.b2 = value * l2;
      p.a2 = l2 - p.b2;
      return true;
    }
    case Scaling::None:
    default:
      break;
  }
  switch (var.field) {
    case Field::m1: p.m1 = value; return true;
    case Field::Iz1: p.Iz1 = value; return true;
    case Field::a1: p.a1 = value; return true;
    case Field::b1: p.b1 = value; return true;
    case Field::c: p.c = value; return true;
    case Field::m2: p.m2 = value; return true;
    case Field::Iz2: p.Iz2 = value; return true;
    case Field::a2: p.a2 = value; return true;
    case Field::b2: p.b2 = value; return true;
    case Field::Cf: p.Cf = value; return true;
    case Field::Cr: p.Cr = value; return true;
    case Field::Ct: p.Ct = value; return true;
    case Field::u: u = value; return true;
    default: return false;
  }
}

/// Modal analysis of eq. (3) at (p, u), with the check of the parameters.
[[nodiscard]] inline Status modal_linear(const Params<>& p, double u, Modal<4>& out, Check* check = nullptr) noexcept {
  StateMatrix<> A;
  InputMatrix<> B;
  const Status s = linear_model(p, u, A, B, check);
  if (s != Status::Ok) return s;
  return modal(A, out);
}

/// Modal analysis of the vehicle-only bicycle model (4) at (p, u).
[[nodiscard]] inline Status modal_bicycle(const Params<>& p, double u, Modal<2>& out, Check* check = nullptr) noexcept {
  Eigen::Matrix2d A, B;
  const Status s = bicycle_model(p, u, A, B, check);
  if (s != Status::Ok) return s;
  return modal(A, out);
}

/// The modal analyses of a sweep, point by point, for the values [begin, end) (independent points:
/// separate ranges may run on separate threads). out[k], status[k] per point, not yet tracked.
template <int N>
void modal_points(const Params<>& base, double u, const Variable& var, const double* values, int begin, int end,
                  Modal<N>* out, Status* status) noexcept {
  static_assert(N == 2 || N == 4, "the bicycle model (2) or the car-trailer model (4)");
  for (int k = begin; k < end; ++k) {
    Params<> p = base;
    double uk = u;
    if (!apply(var, values[k], p, uk)) {
      status[k] = Status::InvalidArgument;
      continue;
    }
    Modal<N> m;
    Status s;
    if constexpr (N == 4) s = modal_linear(p, uk, m);
    else s = modal_bicycle(p, uk, m);
    status[k] = s;
    if (s == Status::Ok) out[k] = m;
  }
}

/// Order every valid point of a computed sweep to continue the branches of the last valid point
/// (eigenvector continuity, with the eigenvalues extrapolated linearly from the two before).
template <int N>
void track_sweep(const double* values, int n, Modal<N>* out, const Status* status) noexcept {
  int last = -1, before = -1;
  for (int k = 0; k < n; ++k) {
    if (status[k] != Status::Ok) continue;
    if (last >= 0) {
      typename Modal<N>::CVector pred = out[last].eigenvalues;
      if (before >= 0 && values[last] != values[before]) {
        const double f = (values[k] - values[last]) / (values[last] - values[before]);
        pred = out[last].eigenvalues + f * (out[last].eigenvalues - out[before].eigenvalues);
      }
      Modal<N> m = out[k];
      track(out[last], pred, m);
      out[k] = m;
    }
    before = last;
    last = k;
  }
}

/// Modal sweep of eq. (3) (N = 4) or of the bicycle model (N = 2) over `n` values of `var`
/// from (base, u). out[k], status[k] per point; with `tracking`, each point is reordered to
/// continue the branches of the last valid point.
template <int N>
void modal_sweep(const Params<>& base, double u, const Variable& var, const double* values, int n,
                 Modal<N>* out, Status* status, bool tracking = true) noexcept {
  modal_points<N>(base, u, var, values, 0, n, out, status);
  if (tracking) track_sweep<N>(values, n, out, status);
}

/// Where eq. (3) loses stability as the speed rises.
struct StabilityLimit {
  double speed{std::numeric_limits<double>::infinity()};  ///< [m/s]; inf when stable up to u_max
  bool found{false};
  bool oscillatory{false};        ///< true: a complex pair crosses (snaking); false: a real pole (divergence)
  double frequency_hz{0.0};       ///< crossing frequency |Im lambda| / (2 pi) [Hz] (0 for divergence)
  std::complex<double> eigenvalue{0.0, 0.0};  ///< the crossing eigenvalue (upper one of a pair)
};

/// Smallest accepted StabilityOptions::rel_tol: a few units of double rounding (a tighter width
/// can't be reached, and the bisection would never end).
inline constexpr double kMinStabilityRelTol = 1e-15;
/// Most bisection steps of stability_limit() (about 50 reach kMinStabilityRelTol from any grid).
inline constexpr int kMaxStabilityBisections = 200;

/// Options of stability_limit().
struct StabilityOptions {
  int grid{600};          ///< uniform bracketing intervals over [u_min, u_max]
  double rel_tol{1e-10};  ///< bisection stops at (hi - lo) <= rel_tol hi; >= kMinStabilityRelTol
};

namespace detail {

/// The search of stability_limit() with the stability test at one speed given: unstable(u, k) is
/// 1 when (3) is unstable at u (spectral abscissa >= 0), 0 when stable, -1 when the test has no
/// finite answer (NonFinite); k is the index of u on the grid (0 for kMinSpeed, in increasing
/// order), -1 for a speed of the bisection. Scans the uniform grid of opt.grid intervals over
/// [kMinSpeed, u_max] for the first unstable speed, then bisects [last stable, first unstable] to
/// a relative width of opt.rel_tol. On Ok: found and hi (the unstable end of the final bracket). The parameters and
/// the options are checked by the caller.
template <class Unstable>
[[nodiscard]] Status limit_search(double u_max, const StabilityOptions& opt, Unstable&& unstable, bool& found,
                                  double& speed) noexcept {
  const double u0 = kMinSpeed;
  double lo = u0;
  const int at_lo = unstable(u0, 0);
  if (at_lo < 0) return Status::NonFinite;
  double hi = lo;
  bool bracket = false;
  if (at_lo > 0) {
    hi = lo;
    bracket = true;
  } else {
    for (int k = 1; k <= opt.grid; ++k) {
      const double uk = u0 + (u_max - u0) * double(k) / double(opt.grid);
      const int ak = unstable(uk, k);
      if (ak < 0) return Status::NonFinite;
      if (ak > 0) {
        hi = uk;
        bracket = true;
        break;
      }
      lo = uk;
    }
    if (bracket) {
      for (int k = 0; k < kMaxStabilityBisections && hi - lo > opt.rel_tol * hi; ++k) {
        const double mid = 0.5 * (lo + hi);
        const int am = unstable(mid, -1);
        if (am < 0) return Status::NonFinite;
        if (am > 0) hi = mid;
        else lo = mid;
      }
      if (hi - lo > opt.rel_tol * hi) return Status::NotConverged;  // not reached with rel_tol in bounds
    }
  }
  found = bracket;
  speed = hi;
  return Status::Ok;
}

/// The StabilityLimit of a search that found the crossing at `speed` (the mode from modal() there).
[[nodiscard]] inline Status limit_at(const Params<>& p, double speed, StabilityLimit& o) noexcept {
  o.found = true;
  o.speed = speed;
  Modal<4> m;
  if (modal_linear(p, speed, m) != Status::Ok) return Status::NonFinite;
  int imax = 0;
  for (int i = 1; i < 4; ++i)
    if (m.eigenvalues[i].real() > m.eigenvalues[imax].real() ||
        (m.eigenvalues[i].real() == m.eigenvalues[imax].real() && m.eigenvalues[i].imag() > m.eigenvalues[imax].imag()))
      imax = i;
  const std::complex<double> l = m.eigenvalues[imax];
  o.oscillatory = !detail::is_real_pole(l) && std::abs(l.imag()) > 1e-6;
  o.eigenvalue = std::complex<double>(l.real(), std::abs(l.imag()));
  o.frequency_hz = o.oscillatory ? std::abs(l.imag()) / (2.0 * 3.14159265358979323846) : 0.0;
  return Status::Ok;
}

/// `out` from a search's result: the mode at `speed` (limit_at) where the crossing was found, else no
/// limit; `out` untouched on failure.
[[nodiscard]] inline Status limit_result(const Params<>& p, bool found, double speed, StabilityLimit& out) noexcept {
  StabilityLimit o;
  if (found) {
    const Status s = limit_at(p, speed, o);
    if (s != Status::Ok) return s;
  }
  out = o;
  return Status::Ok;
}

/// The eigenvalue test of stability_limit() at u: 1 unstable (spectral abscissa of A(u) >= 0),
/// 0 stable, -1 no finite abscissa.
inline int unstable_by_eigenvalues(const Params<>& p, double u) noexcept {
  StateMatrix<> A;
  InputMatrix<> B;
  if (linear_model(p, u, A, B) != Status::Ok) return -1;
  const double a = spectral_abscissa<4>(A);
  if (!std::isfinite(a)) return -1;
  return a >= 0.0 ? 1 : 0;
}

}  // namespace detail

/// The lowest forward speed in [kMinSpeed, u_max] at which the spectral abscissa of A(u) of
/// eq. (3) reaches 0. If (3) is already unstable at kMinSpeed, speed = kMinSpeed.
[[nodiscard]] inline Status stability_limit(const Params<>& p, double u_max, StabilityLimit& out,
                                            const StabilityOptions& opt = {}, Check* check = nullptr) noexcept {
  Check c = validate(p);
  if (c) c = validate_speed(u_max);
  if (check != nullptr) *check = c;
  if (!c) return c.status;
  if (opt.grid < 1 || !(opt.rel_tol >= kMinStabilityRelTol)) return Status::InvalidArgument;
  bool found = false;
  double speed = 0.0;
  const Status s = detail::limit_search(
      u_max, opt, [&](double u, int) noexcept { return detail::unstable_by_eigenvalues(p, u); }, found, speed);
  if (s != Status::Ok) return s;
  return detail::limit_result(p, found, speed, out);
}

/// Smallest damping ratio of the trailer-mode eigenvalues of (3) at (p, u).
[[nodiscard]] inline Status trailer_damping(const Params<>& p, double u, double& zeta, Check* check = nullptr) noexcept {
  Modal<4> m;
  const Status s = modal_linear(p, u, m, check);
  if (s != Status::Ok) return s;
  double z = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 4; ++i)
    if (m.label[i] == ModeLabel::Trailer) z = std::min(z, m.damping[i]);
  zeta = z;
  return Status::Ok;
}

namespace detail {
/// A grid node's critical speed up to u_max [m/s] into crit[k] (inf when stable), its status into
/// status[k]; nothing when crit is nullptr.
inline void node_critical_speed(const Params<>& p, double u_max, double* crit, Status* status, int k) noexcept {
  if (crit == nullptr) return;
  StabilityLimit lim;
  const Status s = stability_limit(p, u_max, lim);
  status[k] = s;
  if (s == Status::Ok) crit[k] = lim.speed;
}
}  // namespace detail

/// A two-variable grid: node (i, j) = values1[i], values2[j] (row-major, n1 x n2). Per node:
/// spectral abscissa [1/s], trailer-mode damping ratio, and, when crit != nullptr, the critical
/// speed up to u_max [m/s] (inf when stable). A node with invalid parameters gets NaN and its status.
inline void grid_sweep(const Params<>& base, double u, const Variable& var1, const double* values1, int n1,
                       const Variable& var2, const double* values2, int n2, double* abscissa, double* zeta_trailer,
                       double* crit, double u_max, Status* status) noexcept {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int i = 0; i < n1; ++i)
    for (int j = 0; j < n2; ++j) {
      const int k = i * n2 + j;
      abscissa[k] = zeta_trailer[k] = nan;
      if (crit != nullptr) crit[k] = nan;
      Params<> p = base;
      double uk = u;
      if (!apply(var1, values1[i], p, uk) || !apply(var2, values2[j], p, uk)) {
        status[k] = Status::InvalidArgument;
        continue;
      }
      Modal<4> m;
      Status s = modal_linear(p, uk, m);
      status[k] = s;
      if (s != Status::Ok) continue;
      double a = -std::numeric_limits<double>::infinity(), z = std::numeric_limits<double>::infinity();
      for (int q = 0; q < 4; ++q) {
        a = std::max(a, m.eigenvalues[q].real());
        if (m.label[q] == ModeLabel::Trailer) z = std::min(z, m.damping[q]);
      }
      abscissa[k] = a;
      zeta_trailer[k] = z;
      detail::node_critical_speed(p, u_max, crit, status, k);
    }
}

}  // namespace hitchdyn
