// hitchdyn: fixed-step RK4, allocation-free and noexcept, templated on the model.
#pragma once

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstddef>
#include <limits>
#include <type_traits>
#include <utility>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "hitchdyn/detail/balance.hpp"
#include "hitchdyn/models.hpp"
#include "hitchdyn/status.hpp"
#include "hitchdyn/types.hpp"

namespace hitchdyn {

/// One classical 4th-order Runge-Kutta step of length dt [s] with the input held constant.
/// Any model with `StateVector`, `InputVector` and `derivatives(x, delta, xdot)` works.
/// On failure x_next is untouched and the failing stage's status is returned
/// (NonFinite if the stepped state is not finite).
namespace detail {
/// Whether the model has a step of its own, laid out for its dependency graph (`m.rk4(x, d, dt, x_next)`,
/// the same results as the generic step).
template <class M, class = void>
struct has_own_rk4 : std::false_type {};
template <class M>
struct has_own_rk4<M, std::void_t<decltype(std::declval<const M&>().rk4(
                          std::declval<const typename M::StateVector&>(), std::declval<const typename M::InputVector&>(),
                          std::declval<typename M::Scalar>(), std::declval<typename M::StateVector&>()))>>
    : std::true_type {};

/// Whether the model's own step hands out its stage states' v and r (`m.rk4_stages<kShift>(x, d, dt,
/// x_next, st)`), for WithPose's step.
template <class M, class = void>
struct has_rk4_stages : std::false_type {};
template <class M>
struct has_rk4_stages<M, std::void_t<decltype(std::declval<const M&>().template rk4_stages<true>(
                             std::declval<const typename M::StateVector&>(),
                             std::declval<const typename M::InputVector&>(), std::declval<typename M::Scalar>(),
                             std::declval<typename M::StateVector&>(),
                             std::declval<StageRates<typename M::Scalar>&>()))>> : std::true_type {};
}  // namespace detail

template <class Model>
[[nodiscard]] Status rk4_step(const Model& m, const typename Model::StateVector& x,
                              const typename Model::InputVector& delta, typename Model::Scalar dt,
                              typename Model::StateVector& x_next) noexcept {
  using T = typename Model::Scalar;
  using X = typename Model::StateVector;
  if (!std::isfinite(dt) || !(dt > T(0))) return Status::InvalidTimeStep;
  if constexpr (detail::has_own_rk4<Model>::value) return m.rk4(x, delta, dt, x_next);
  X k1, k2, k3, k4;
  Status s = m.derivatives(x, delta, k1);
  if (s != Status::Ok) return s;
  const T h2 = dt / T(2);
  s = m.derivatives(X(x + h2 * k1), delta, k2);
  if (s != Status::Ok) return s;
  s = m.derivatives(X(x + h2 * k2), delta, k3);
  if (s != Status::Ok) return s;
  s = m.derivatives(X(x + dt * k3), delta, k4);
  if (s != Status::Ok) return s;
  const X out = x + (dt / T(6)) * (k1 + T(2) * (k2 + k3) + k4);
  if (!out.allFinite()) return Status::NonFinite;
  x_next = out;
  return Status::Ok;
}

/// Longest RK4 step [s] that keeps every decaying mode of A decaying: for each eigenvalue lam
/// with Re(lam) < 0, the largest h with |R(h lam)| <= 1, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24
/// (RK4's stability function), by bisection along the ray (the region lies inside |z| < 2.9).
/// +infinity when no mode decays; NaN (with status NonFinite) if A is not finite. If `pole` is
/// given it receives the eigenvalue that sets the bound (NaN when no mode decays).
template <typename T, int N>
[[nodiscard]] Status rk4_max_step(const Eigen::Matrix<T, N, N>& A, T& h_out, std::complex<T>* pole = nullptr) noexcept {
  if (A.rows() < 1 || A.rows() != A.cols()) return Status::InvalidArgument;
  if (!A.allFinite()) return Status::NonFinite;
  Eigen::Matrix<T, N, N> Ab = A;
  Eigen::Matrix<T, N, 1> dscale(A.rows());
  detail::balance(Ab, dscale);  // badly scaled matrices: eigenvalues right to rounding
  const Eigen::EigenSolver<Eigen::Matrix<T, N, N>> es(Ab, false);
  if (es.info() != Eigen::Success) return Status::NotConverged;
  T hmax = std::numeric_limits<T>::infinity();
  std::complex<T> worst(std::numeric_limits<T>::quiet_NaN(), std::numeric_limits<T>::quiet_NaN());
  for (Eigen::Index i = 0; i < A.rows(); ++i) {
    const std::complex<T> lam = es.eigenvalues()[i];
    if (!(lam.real() < T(0))) continue;
    auto gain = [&](T h) {
      const std::complex<T> z = h * lam;
      return std::abs(T(1) + z * (T(1) + z * (T(0.5) + z * (T(1) / T(6) + z / T(24)))));
    };
    // |lam| below 3 / DBL_MAX: the bound exceeds every representable step
    const T hi0 = T(3) / std::abs(lam);
    if (!std::isfinite(hi0)) continue;
    T lo = 0, hi = hi0;
    for (int k = 0; k < 60; ++k) {
      const T mid = T(0.5) * (lo + hi);
      (gain(mid) <= T(1) ? lo : hi) = mid;
    }
    if (lo < hmax) { hmax = lo; worst = lam; }
  }
  h_out = hmax;
  if (pole != nullptr) *pole = worst;
  return Status::Ok;
}

/// A model augmented with the vehicle's ground pose [X, Y, psi] (7 states), so that the pose
/// is integrated by the same RK4 stages as the dynamics:
///   X_dot = u cos(psi) - v sin(psi),  Y_dot = u sin(psi) + v cos(psi),  psi_dot = r.
template <class Model>
class WithPose {
 public:
  using Scalar = typename Model::Scalar;
  using StateVector = Eigen::Matrix<Scalar, 7, 1>;
  using InputVector = typename Model::InputVector;

  explicit WithPose(const Model& m) noexcept : m_(m) {}

  [[nodiscard]] Status derivatives(const StateVector& z, const InputVector& d, StateVector& zdot) const noexcept {
    typename Model::StateVector xd;
    const Status s = m_.derivatives(z.template head<4>(), d, xd);
    if (s != Status::Ok) return s;
    const Scalar u = m_.speed();
    const Scalar cp = std::cos(z[6]), sp = std::sin(z[6]);
    zdot.template head<4>() = xd;
    zdot[4] = u * cp - z[kV] * sp;
    zdot[5] = u * sp + z[kV] * cp;
    zdot[6] = z[kR];
    return Status::Ok;
  }

  /// One RK4 step of the 7 states, what rk4_step() runs when the model's own step hands out its
  /// stages (detail::has_rk4_stages): the vehicle's rates do not depend on the pose, so the step is
  /// the model's own step (the same bits and statuses as rk4_step(m, ...)) plus the pose's stages
  /// from the stage states' v and r, with the stage headings psi + f r_{k-1} taken as the generic
  /// step forms them. Their sin and cos come from the first stage's by the angle-addition formula
  /// (detail::sincos_shift, |f r_{k-1}| <= detail::kAngleShiftMax; libm beyond), as the nonlinear
  /// model's step forms its stage angles. NonFinite unless the 7 states are finite at the end.
  template <class M = Model, std::enable_if_t<detail::has_rk4_stages<M>::value, int> = 0>
  [[nodiscard]] Status rk4(const StateVector& z, const InputVector& d, Scalar dt, StateVector& z_next) const noexcept {
    return step<true>(z, d, dt, z_next);
  }
  /// The same step with every sin and cos from libm (the model's rk4_stages<false>): the generic
  /// step's operations in its order, so the generic step's bits and statuses (tested).
  template <class M = Model, std::enable_if_t<detail::has_rk4_stages<M>::value, int> = 0>
  [[nodiscard]] Status rk4_libm(const StateVector& z, const InputVector& d, Scalar dt,
                                StateVector& z_next) const noexcept {
    return step<false>(z, d, dt, z_next);
  }

 private:
  template <bool kShift>
  Status step(const StateVector& z, const InputVector& d, Scalar dt, StateVector& z_next) const noexcept {
    using T = Scalar;
    const typename Model::StateVector x = z.template head<4>();
    typename Model::StateVector xn;
    detail::StageRates<T> st;
    const Status s = m_.template rk4_stages<kShift>(x, d, dt, xn, st);
    if (s != Status::Ok) return s;
    const T u = m_.speed();
    const T psi = z[6];
    const T S0 = std::sin(psi), C0 = std::cos(psi);
    const T h2 = dt / T(2);
    // stage k's pose rates at the heading psi + f r_prev and the stage's v
    auto rates = [&](T f, T r_prev, T v, T& xd, T& yd) noexcept {
      const T e = f * r_prev;
      T Ss, Cs;
      if (kShift && std::abs(e) <= T(detail::kAngleShiftMax)) {
        detail::sincos_shift(S0, C0, e, Ss, Cs);
      } else {
        const T ps = psi + e;
        Cs = std::cos(ps);
        Ss = std::sin(ps);
      }
      xd = u * Cs - v * Ss;
      yd = u * Ss + v * Cs;
    };
    const T x1 = u * C0 - x[kV] * S0, y1 = u * S0 + x[kV] * C0;
    T x2, y2, x3, y3, x4, y4;
    rates(h2, x[kR], st.v[0], x2, y2);
    rates(h2, st.r[0], st.v[1], x3, y3);
    rates(dt, st.r[1], st.v[2], x4, y4);
    const T w = dt / T(6);
    StateVector out;
    out.template head<4>() = xn;
    out[4] = z[4] + w * ((x1 + T(2) * (x2 + x3)) + x4);
    out[5] = z[5] + w * ((y1 + T(2) * (y2 + y3)) + y4);
    out[6] = psi + w * ((x[kR] + T(2) * (st.r[0] + st.r[1])) + st.r[2]);
    if (!detail::all_finite(out)) return Status::NonFinite;
    z_next = out;
    return Status::Ok;
  }

  const Model& m_;
};

/// Where the trailer is on the ground, from the vehicle pose and the hitch angle:
/// trailer CG [X, Y] and heading psi + theta.
template <typename T>
Pose<T> trailer_pose(const Params<T>& p, const Pose<T>& vehicle, T theta) noexcept {
  const T psi = vehicle[2], psi2 = vehicle[2] + theta;
  Pose<T> o;
  o[0] = vehicle[0] - p.c * std::cos(psi) - p.a2 * std::cos(psi2);
  o[1] = vehicle[1] - p.c * std::sin(psi) - p.a2 * std::sin(psi2);
  o[2] = psi2;
  return o;
}

namespace detail {

/// Radius of a closed half-disc {|z| <= r, Re z <= 0} inside RK4's stability region |R(z)| <= 1: the
/// region's boundary comes nearest the origin in the left half-plane at arg z = 122.7 deg, |z| =
/// 2.6156 (tests/cpp/test_core.cpp scans it); 2.5 keeps a margin.
inline constexpr double kRk4HalfDiscRadius = 2.5;

/// The RK4 step checked along a run, cheaply. The bound h_max of rk4_max_step() for the model
/// linearized at (x, delta) is carried along and recomputed only when the point has moved enough
/// since the last linearization (any state by more than 2 % of its value plus a small absolute
/// margin, any steer by more than 2 mrad), every kEvery steps regardless, and at every step while
/// the step is within 10 % of the carried bound. Between re-linearizations the bound changes
/// little, since the Jacobian depends smoothly on the point.
template <class Model>
class StepGuard {
 public:
  using T = typename Model::Scalar;
  using X = typename Model::StateVector;  // the model's own state and input: the guard linearizes it there
  using In = typename Model::InputVector;
  static constexpr int kEvery = 200;

  /// Ok if dt lies within the bound at (x, d); StepTooLong if not; a linearization failure's
  /// status otherwise (the model refuses the point).
  [[nodiscard]] Status check(const Model& m, const X& x, const In& d, T dt) noexcept {
    const double h = double(dt);
    if (!valid_ || since_ >= kEvery || h > 0.9 * h_ || moved(x, d)) {
      const Status s = refresh(m, x, d, h);
      if (s != Status::Ok) return s;
    } else {
      ++since_;
    }
    return h > h_ ? Status::StepTooLong : Status::Ok;
  }
  double h_max() const noexcept { return h_; }
  std::complex<double> pole() const noexcept { return pole_; }

 private:
  // the bound in double precision whatever T is (float, or a counting type in the benchmarks).
  // First a cheap sufficient bound: every eigenvalue of J lies within ||D^-1 J D||_inf of 0 (D the
  // balancing), and RK4's stability region holds the closed left half-disc of radius
  // kRk4HalfDiscRadius, so a step with h ||D^-1 J D||_inf <= that radius keeps every decaying mode
  // decaying; it carries the bound radius / norm (a lower bound of rk4_max_step()'s). Only a step
  // beyond it pays for the eigenvalues.
  Status refresh(const Model& m, const X& x, const In& d, double dt) noexcept {
    StateMatrix<T> J;
    InputMatrix<T> Jd;
    Status s = m.jacobians(x, d, J, Jd);
    if (s != Status::Ok) return s;
    const Eigen::Matrix4d Jn = J.template cast<double>();
    if (!Jn.allFinite()) return Status::NonFinite;
    Eigen::Matrix4d Jb = Jn;
    Eigen::Vector4d dscale;
    detail::balance(Jb, dscale);
    const double norm = Jb.cwiseAbs().rowwise().sum().maxCoeff();
    double h = 0;
    std::complex<double> lam(std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN());
    if (std::isfinite(norm) && dt * norm <= kRk4HalfDiscRadius) {
      h = norm > 0.0 ? kRk4HalfDiscRadius / norm : std::numeric_limits<double>::infinity();
    } else {
      s = rk4_max_step(Jn, h, &lam);
      if (s != Status::Ok) return s;
    }
    h_ = h;
    pole_ = lam;
    xc_ = x;
    dc_ = d;
    since_ = 0;
    valid_ = true;
    return Status::Ok;
  }
  bool moved(const X& x, const In& d) const noexcept {
    static constexpr double abs_tol[4] = {0.02, 0.005, 0.005, 0.005};  // m/s, rad/s, rad/s, rad
    for (int i = 0; i < 4; ++i)
      if (!(std::abs(x[i] - xc_[i]) <= T(0.02) * std::abs(xc_[i]) + T(abs_tol[i]))) return true;
    for (int i = 0; i < 3; ++i)
      if (!(std::abs(d[i] - dc_[i]) <= T(0.002))) return true;
    return false;
  }

  X xc_{X::Zero()};
  In dc_{In::Zero()};
  double h_{0};
  std::complex<double> pole_{};
  int since_{0};
  bool valid_{false};
};

/// A step from z (input d, length dt) that could not be completed because an RK4 stage (or its
/// end) passed the model's hitch-angle limit: the fraction s in (0, 1) of the step at which |theta|
/// reaches `limit`, and the state there (|theta| within rounding of `limit`, on the near side).
/// Found in rounds: each bisects for the longest single RK4 step from the current state that stays
/// within `limit` and advances by it, so the crossing is approached by shorter and shorter steps
/// (near the model's own limit a long step's stages overshoot where a short step's do not).
/// s = 0 when the rounds stop short of `limit` (no step makes progress, or the steps from a point
/// stay inside it): there is then no state at the crossing to report.
template <class Sys, class Z>
void hitch_crossing(const Sys& sys, const Z& z, const typename Sys::InputVector& d, typename Sys::Scalar dt,
                    typename Sys::Scalar limit, typename Sys::Scalar& s_out, Z& z_out) noexcept {
  using T = typename Sys::Scalar;
  const T reached = limit - T(1024) * std::numeric_limits<T>::epsilon() * limit;  // 1024 ulp of the limit
  T s = 0;
  Z zc = z;
  s_out = T(0);
  for (int round = 0; round < 32; ++round) {
    T lo = 0, hi = T(1) - s;
    Z zlo = zc;
    for (int it = 0; it < 60; ++it) {
      const T mid = T(0.5) * (lo + hi);
      Z zm;
      if (rk4_step(sys, zc, d, mid * dt, zm) == Status::Ok && std::abs(zm[kTheta]) <= limit &&
          std::abs(zm[kTheta]) < T(kMaxHitchAngle)) {
        lo = mid;
        zlo = zm;
      } else {
        hi = mid;
      }
    }
    if (!(lo > T(0))) return;
    s += lo;
    zc = zlo;
    if (std::abs(zc[kTheta]) >= reached) {
      s_out = s;
      z_out = zc;
      return;
    }
  }
}

/// The checks of simulate() before the first step, in its order: the model ready, the arguments,
/// the time grid (finite, strictly increasing; dt_max gets its longest step), the steer, the
/// initial state and pose, and |theta0| below theta_limit.
template <class Model>
[[nodiscard]] Status check_sim_args(const Model& m, const typename Model::StateVector& x0,
                                    const Pose<typename Model::Scalar>& pose0, const typename Model::Scalar* t,
                                    std::size_t n, const typename Model::Scalar* delta,
                                    const typename Model::Scalar* x_out, typename Model::Scalar theta_limit,
                                    typename Model::Scalar& dt_max) noexcept {
  using T = typename Model::Scalar;
  if (!m.ready()) return Status::InvalidParameter;
  if (n == 0 || t == nullptr || delta == nullptr || x_out == nullptr) return Status::InvalidArgument;
  if (!(theta_limit > T(0)) || !(theta_limit <= T(kMaxHitchAngle))) return Status::InvalidArgument;
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(t[k])) return Status::InvalidTimeStep;
    if (k > 0 && !(t[k] > t[k - 1])) return Status::InvalidTimeStep;
    if (k > 0) dt_max = std::max(dt_max, T(t[k] - t[k - 1]));
    for (int j = 0; j < 3; ++j) {
      const T dj = delta[3 * k + static_cast<std::size_t>(j)];
      if (!std::isfinite(dj) || !(std::abs(dj) < T(kMaxSteer))) return Status::InvalidInput;
    }
  }
  if (!x0.allFinite()) return Status::InvalidState;
  if (!pose0.allFinite()) return Status::InvalidState;
  if (!(std::abs(x0[kTheta]) < theta_limit)) return Status::HitchAngleLimit;
  return Status::Ok;
}

/// Row k of simulate()'s outputs from the state-and-pose zk (or the state alone, without pose_out)
/// at steer dk: the forces first (their failure leaves the row unwritten), then the state and the pose.
template <class Model, class Z>
[[nodiscard]] Status write_sim_row(const Model& m, std::size_t k, const Z& zk, const typename Model::InputVector& dk,
                                   typename Model::Scalar* x_out, typename Model::Scalar* pose_out,
                                   typename Model::Scalar* forces_out) noexcept {
  using T = typename Model::Scalar;
  if (forces_out != nullptr) {
    Forces<T> f;
    const Status s = m.forces(zk.template head<4>(), dk, f);
    if (s != Status::Ok) return s;
    T* fo = forces_out + 9 * k;
    fo[0] = f.alpha_f; fo[1] = f.alpha_r; fo[2] = f.alpha_t;
    fo[3] = f.Fyf; fo[4] = f.Fyr; fo[5] = f.Fyt;
    fo[6] = f.Fxh; fo[7] = f.Fyh; fo[8] = f.ay;
  }
  for (int j = 0; j < 4; ++j) x_out[4 * k + static_cast<std::size_t>(j)] = zk[j];
  if constexpr (Z::RowsAtCompileTime == 7) {  // the pose is in zk when the run integrates it
    if (pose_out != nullptr)
      for (int j = 0; j < 3; ++j) pose_out[3 * k + static_cast<std::size_t>(j)] = zk[4 + j];
  }
  return Status::Ok;
}

}  // namespace detail

/// Outcome of simulate(): the status, the number of valid rows and the time of the stop.
struct SimResult {
  Status status{Status::Ok};
  std::size_t rows{0};    ///< rows 0..rows-1 of the outputs hold valid samples
  double t_stop{0.0};     ///< time of the last valid row [s]
  bool crossing_row{false};  ///< the last row is the hitch-angle crossing inside a step, at t_stop (off the grid)
  /// With StepTooLong: the RK4 step bound [s] at the point where the check refused, and the
  /// model's pole [1/s] that sets it.
  double h_max{std::numeric_limits<double>::infinity()};
  std::complex<double> pole{std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()};
};

/// Options of simulate().
template <typename T>
struct SimOptions {
  T theta_limit{T(kMaxHitchAngle)};  ///< stop (HitchAngleLimit) once |theta| exceeds this [rad]
};

namespace detail {

/// simulate()'s rows after the checks: steps of `sys` (the model with its pose, WithPose, or the
/// model alone, its states z then the model's) from z, rows written by write_sim_row (pose_out
/// nullptr when sys is the model alone). res gets rows, t_stop, crossing_row and the status, and
/// the carried bound when the guard refuses a step.
template <class Sys, class Model, class Z>
void simulate_steps(const Sys& sys, const Model& m, Z& z, const typename Model::Scalar* t, std::size_t n,
                    const typename Model::Scalar* delta, typename Model::Scalar* x_out,
                    typename Model::Scalar* pose_out, typename Model::Scalar* forces_out,
                    const SimOptions<typename Model::Scalar>& opt, StepGuard<Model>& guard, SimResult& res) noexcept {
  using T = typename Model::Scalar;
  using In = typename Model::InputVector;
  auto write_row = [&](std::size_t k, const Z& zk, const In& dk) noexcept {
    return write_sim_row(m, k, zk, dk, x_out, pose_out, forces_out);
  };
  auto row_input = [&](std::size_t k) noexcept { return In(delta[3 * k], delta[3 * k + 1], delta[3 * k + 2]); };
  res.status = write_row(0, z, row_input(0));
  if (res.status != Status::Ok) return;
  res.rows = 1;
  res.t_stop = double(t[0]);
  for (std::size_t k = 0; k + 1 < n; ++k) {
    const In dk = row_input(k);
    const T dt = t[k + 1] - t[k];
    if (k > 0) {
      const Status g = guard.check(m, z.template head<4>(), dk, dt);
      if (g != Status::Ok) {
        res.status = g;
        res.h_max = guard.h_max();
        res.pole = guard.pole();
        return;
      }
    }
    Z zn;
    const Status s = rk4_step(sys, z, dk, dt, zn);
    if (s == Status::HitchAngleLimit || (s == Status::Ok && !(std::abs(zn[kTheta]) < T(kMaxHitchAngle)))) {
      // a stage, or the step's end, passed the model's own limit (where not even the forces can be
      // had): the crossing lies inside this step
      T frac = 0;
      Z zc;
      hitch_crossing(sys, z, dk, dt, opt.theta_limit, frac, zc);
      if (frac > T(0) && write_row(k + 1, zc, dk) == Status::Ok) {
        res.rows = k + 2;
        res.t_stop = double(t[k] + frac * dt);
        res.crossing_row = true;
      }
      res.status = Status::HitchAngleLimit;
      return;
    }
    if (s != Status::Ok) { res.status = s; return; }
    const Status w = write_row(k + 1, zn, row_input(k + 1));
    if (w != Status::Ok) { res.status = w; return; }
    z = zn;
    res.rows = k + 2;
    res.t_stop = double(t[k + 1]);
    if (!(std::abs(z[kTheta]) <= opt.theta_limit)) { res.status = Status::HitchAngleLimit; return; }
  }
}

}  // namespace detail

/// RK4 on the time grid t[0..n-1] (strictly increasing), steer delta (n x 3, row-major) held
/// constant over each step (zero-order hold, the value at the step's start). Outputs are
/// caller-owned, row-major: x_out (n x 4) required; pose_out (n x 3, the vehicle's ground pose,
/// starting at pose0) and forces_out (n x 9, in the order of Forces) optional (nullptr). The
/// states are the model's own steps (rk4_step(m, ...)) whether or not the pose is asked for; with
/// pose_out the pose is stepped with them (WithPose), without it the pose is not integrated.
///
/// All inputs are checked before the first step; on such a refusal nothing is written
/// (rows = 0). That includes the step: the longest step of the grid against RK4's stability
/// bound for the model linearized at (x0, delta[0]) (StepTooLong, with h_max and pole).
/// Once running, the simulation stops early when a step fails, when the step leaves RK4's
/// stability region at the current point (StepTooLong: the bound is carried along and the model
/// re-linearized when the state or steer has moved enough, see detail::StepGuard), or when the
/// hitch angle passes theta_limit. Then the rows up to and including the last finite sample are
/// valid and status says why. A crossing of theta_limit is always visible in the last row: if
/// the step's end passes it (within the model's own limit), that row is kept; if the step cannot
/// be completed because one of its RK4 stages, or its end, passed the model's own limit, the last
/// row is the state at the crossing inside that step (|theta| = theta_limit to rounding), at time t_stop between t[rows-2] and t[rows-1]
/// (crossing_row = true), reached by RK4 sub-steps inside that step (detail::hitch_crossing).
/// If even sub-steps do not reach theta_limit, there is no state at the crossing to report: the
/// run then ends with HitchAngleLimit at the sample before (crossing_row = false).
template <class Model>
[[nodiscard]] SimResult simulate(const Model& m, const typename Model::StateVector& x0,
                                 const Pose<typename Model::Scalar>& pose0, const typename Model::Scalar* t,
                                 std::size_t n, const typename Model::Scalar* delta,
                                 typename Model::Scalar* x_out, typename Model::Scalar* pose_out,
                                 typename Model::Scalar* forces_out,
                                 SimOptions<typename Model::Scalar> opt = {}) noexcept {
  using T = typename Model::Scalar;
  using Z = Eigen::Matrix<T, 7, 1>;
  using In = typename Model::InputVector;
  SimResult res;
  T dt_max = 0;
  res.status = detail::check_sim_args(m, x0, pose0, t, n, delta, x_out, opt.theta_limit, dt_max);
  if (res.status != Status::Ok) return res;
  detail::StepGuard<Model> guard;
  auto note_bound = [&]() noexcept {
    res.h_max = guard.h_max();
    res.pole = guard.pole();
  };
  if (n > 1) {
    const In d0(delta[0], delta[1], delta[2]);
    const Status s = guard.check(m, x0, d0, dt_max);
    if (s != Status::Ok) { res.status = s; note_bound(); return res; }
  }

  if (pose_out != nullptr) {
    Z z;
    z << x0, pose0;
    detail::simulate_steps(WithPose<Model>(m), m, z, t, n, delta, x_out, pose_out, forces_out, opt, guard, res);
  } else {
    // without pose_out the pose is not integrated: the model's own step, the same states (the
    // vehicle's rates do not depend on the pose)
    typename Model::StateVector x = x0;
    detail::simulate_steps(m, m, x, t, n, delta, x_out, nullptr, forces_out, opt, guard, res);
  }
  return res;
}

}  // namespace hitchdyn
