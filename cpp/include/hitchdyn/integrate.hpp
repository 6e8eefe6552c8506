// hitchdyn: fixed-step RK4, allocation-free and noexcept, templated on the model.
#pragma once

#include <cmath>
#include <cstddef>
#include <limits>

#include <complex>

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
template <class Model>
[[nodiscard]] Status rk4_step(const Model& m, const typename Model::StateVector& x,
                              const typename Model::InputVector& delta, typename Model::Scalar dt,
                              typename Model::StateVector& x_next) noexcept {
  using T = typename Model::Scalar;
  using X = typename Model::StateVector;
  if (!std::isfinite(dt) || !(dt > T(0))) return Status::InvalidTimeStep;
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
/// +infinity when no mode decays; NaN (with status NonFinite) if A is not finite.
template <typename T, int N>
[[nodiscard]] Status rk4_max_step(const Eigen::Matrix<T, N, N>& A, T& h_out) noexcept {
  if (A.rows() < 1 || A.rows() != A.cols()) return Status::InvalidArgument;
  if (!A.allFinite()) return Status::NonFinite;
  Eigen::Matrix<T, N, N> Ab = A;
  Eigen::Matrix<T, N, 1> dscale(A.rows());
  detail::balance(Ab, dscale);  // badly scaled matrices: eigenvalues right to rounding
  const Eigen::EigenSolver<Eigen::Matrix<T, N, N>> es(Ab, false);
  if (es.info() != Eigen::Success) return Status::NotConverged;
  T hmax = std::numeric_limits<T>::infinity();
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
    hmax = std::min(hmax, lo);
  }
  h_out = hmax;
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

 private:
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

/// Outcome of simulate(): the status, the number of valid rows and the time of the stop.
struct SimResult {
  Status status{Status::Ok};
  std::size_t rows{0};    ///< rows 0..rows-1 of the outputs hold valid samples
  double t_stop{0.0};     ///< time of the last valid row [s]
};

/// Options of simulate().
template <typename T>
struct SimOptions {
  T theta_limit{T(kMaxHitchAngle)};  ///< stop (HitchAngleLimit) once |theta| exceeds this [rad]
};

/// RK4 on the time grid t[0..n-1] (strictly increasing), steer delta (n x 3, row-major) held
/// constant over each step (zero-order hold, the value at the step's start). Outputs are
/// caller-owned, row-major: x_out (n x 4) required; pose_out (n x 3, the vehicle's ground pose,
/// starting at pose0) and forces_out (n x 9, in the order of Forces) optional (nullptr).
///
/// All inputs are checked before the first step; on such a refusal nothing is written
/// (rows = 0). Once running, the simulation stops early when a step fails or the hitch angle
/// exceeds theta_limit: then the rows up to and including the last finite sample are valid
/// (the row that crossed theta_limit is kept, so the crossing is visible), and status says why.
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
  if (!m.ready()) { res.status = Status::InvalidParameter; return res; }
  if (n == 0 || t == nullptr || delta == nullptr || x_out == nullptr) { res.status = Status::InvalidArgument; return res; }
  if (!(opt.theta_limit > T(0)) || !(opt.theta_limit <= T(kMaxHitchAngle))) { res.status = Status::InvalidArgument; return res; }
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(t[k])) { res.status = Status::InvalidTimeStep; return res; }
    if (k > 0 && !(t[k] > t[k - 1])) { res.status = Status::InvalidTimeStep; return res; }
    for (int j = 0; j < 3; ++j) {
      const T dj = delta[3 * k + static_cast<std::size_t>(j)];
      if (!std::isfinite(dj) || !(std::abs(dj) < T(detail::kMaxSteer))) { res.status = Status::InvalidInput; return res; }
    }
  }
  if (!x0.allFinite()) { res.status = Status::InvalidState; return res; }
  if (!pose0.allFinite()) { res.status = Status::InvalidState; return res; }
  if (!(std::abs(x0[kTheta]) < opt.theta_limit)) { res.status = Status::HitchAngleLimit; return res; }

  const WithPose<Model> sys(m);
  Z z;
  z << x0, pose0;
  auto write_row = [&](std::size_t k, const Z& zk) noexcept -> Status {
    const In dk(delta[3 * k], delta[3 * k + 1], delta[3 * k + 2]);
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
    if (pose_out != nullptr)
      for (int j = 0; j < 3; ++j) pose_out[3 * k + static_cast<std::size_t>(j)] = zk[4 + j];
    return Status::Ok;
  };
  res.status = write_row(0, z);
  if (res.status != Status::Ok) return res;
  res.rows = 1;
  res.t_stop = double(t[0]);
  for (std::size_t k = 0; k + 1 < n; ++k) {
    const In dk(delta[3 * k], delta[3 * k + 1], delta[3 * k + 2]);
    Z zn;
    const Status s = rk4_step(sys, z, dk, t[k + 1] - t[k], zn);
    if (s != Status::Ok) { res.status = s; return res; }
    const Status w = write_row(k + 1, zn);
    if (w != Status::Ok) { res.status = w; return res; }
    z = zn;
    res.rows = k + 2;
    res.t_stop = double(t[k + 1]);
    if (!(std::abs(z[kTheta]) <= opt.theta_limit)) { res.status = Status::HitchAngleLimit; return res; }
  }
  return res;
}

}  // namespace hitchdyn
