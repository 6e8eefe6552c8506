// hitchdyn: hitch-angle equilibria under constant steer, on the physical branch.
//
// The steady state (phi = 0, x_dot = 0) for steer delta is found by following the branch of
// steady states F(v, r, theta; s) = x_dot(v, r, 0, theta; s delta)[0:3] = 0 that starts at
// x = 0 for s = 0, by pseudo-arclength continuation in the steer amplitude s, up to s = 1.
// Following the curve (not the parameter) means the solver can pass neither onto a spurious
// root (docs/model.md#5-the-nonlinear-model-a1: roots at 50-80 degrees of hitch angle exist) nor silently past the
// fold: if the branch turns back (ds along the arc changes sign) before s = 1, there is no
// physical steady state for this steer, and the steer at the fold, s_fold * delta, is reported.
//
// Variables are scaled to comparable size: z = [v/u, r l1/u, theta, s] (all dimensionless).
#pragma once

#include <cmath>
#include <limits>

#include <Eigen/Core>
#include <Eigen/LU>

#include "hitchdyn/models.hpp"
#include "hitchdyn/status.hpp"
#include "hitchdyn/types.hpp"

namespace hitchdyn {

/// Details of an equilibrium solve.
struct EquilibriumInfo {
  Status status{Status::Ok};
  double s_reached{0.0};  ///< largest steer fraction reached on the branch
  double s_fold{0.0};     ///< steer fraction at the fold (0 when no fold was met before s = 1)
  int steps{0};           ///< continuation steps taken
};

/// Options of the continuation.
struct EquilibriumOptions {
  double theta_limit{1.4835298641951802};  ///< give up (HitchAngleLimit) beyond 85 degrees [rad]
  int max_steps{2000};
  double h_initial{0.02};   ///< first arclength step (scaled units)
  double h_max{0.1};
  double h_min{1e-10};
};

namespace detail {

template <class Model>
struct Branch {
  using T = typename Model::Scalar;
  using V4 = Eigen::Matrix<T, 4, 1>;
  using M34 = Eigen::Matrix<T, 3, 4>;
  const Model& m;
  const Input<T>& dir;
  T u, L;

  State<T> state(const V4& z) const noexcept {
    State<T> x;
    x << z[0] * u, z[1] * u / L, T(0), z[2];
    return x;
  }
  // residual F (3) and its Jacobian G (3x4) in scaled variables
  Status eval(const V4& z, Eigen::Matrix<T, 3, 1>& F, M34& G) const noexcept {
    const State<T> x = state(z);
    const Input<T> d = z[3] * dir;
    StateMatrix<T> Jx;
    InputMatrix<T> Jd;
    State<T> xd;
    Status s = m.derivatives(x, d, xd);
    if (s != Status::Ok) return s;
    s = m.jacobians(x, d, Jx, Jd);
    if (s != Status::Ok) return s;
    F = xd.template head<3>();
    G.col(0) = Jx.template block<3, 1>(0, kV) * u;
    G.col(1) = Jx.template block<3, 1>(0, kR) * (u / L);
    G.col(2) = Jx.template block<3, 1>(0, kTheta);
    G.col(3) = Jd.template topRows<3>() * dir;
    if (!F.allFinite() || !G.allFinite()) return Status::NonFinite;
    return Status::Ok;
  }
  // unit tangent of the curve at G, oriented along `prev`
  static bool tangent(const M34& G, const V4& prev, V4& t) noexcept {
    Eigen::Matrix<T, 4, 4> A;
    A.template topRows<3>() = G;
    A.row(3) = prev.transpose();
    Eigen::Matrix<T, 4, 1> rhs(T(0), T(0), T(0), T(1));
    const Eigen::PartialPivLU<Eigen::Matrix<T, 4, 4>> lu(A);
    t = lu.solve(rhs);
    const T n = t.norm();
    if (!std::isfinite(n) || !(n > T(0))) return false;
    t /= n;
    return true;
  }
};

// The continuation's state between steps: the current branch point z and its unit tangent t,
// with the tolerances and the angle limit of the solve.
template <class Model>
struct Continuation {
  using T = typename Model::Scalar;
  using V4 = Eigen::Matrix<T, 4, 1>;
  using V3 = Eigen::Matrix<T, 3, 1>;
  using M34 = Eigen::Matrix<T, 3, 4>;
  const Branch<Model>& br;
  T eps, tol, limit;
  V4 z, t;

  // The branch point reached from z along tangent t by a step of length hh: predictor z + hh t,
  // then Newton on [F(z); t'(z - z_pred)] = 0; its unit tangent tn, oriented along t. False if
  // Newton fails, jumps far from the predictor (another branch) or the tangent turns too much
  // in one step (a step that long could pass a fold and come back unseen).
  bool advance(T hh, V4& zc, V4& tn, int& its) const noexcept {
    const V4 zp = z + hh * t;
    zc = zp;
    bool ok = false;
    for (its = 0; its < 12; ++its) {
      V3 Fc;
      M34 Gc;
      if (br.eval(zc, Fc, Gc) != Status::Ok) break;
      Eigen::Matrix<T, 4, 4> A;
      A.template topRows<3>() = Gc;
      A.row(3) = t.transpose();
      V4 rhs;
      rhs << Fc, t.dot(zc - zp);
      const Eigen::PartialPivLU<Eigen::Matrix<T, 4, 4>> lu(A);
      const V4 dz = lu.solve(rhs);
      if (!dz.allFinite()) break;
      zc -= dz;
      if (dz.template lpNorm<Eigen::Infinity>() <= std::sqrt(eps) * T(1e-2) * (T(1) + zc.template lpNorm<Eigen::Infinity>())) {
        ok = true;
        break;
      }
    }
    if (!ok || !((zc - zp).norm() <= T(0.5) * hh)) return false;
    V3 Fn;
    M34 Gn;
    if (br.eval(zc, Fn, Gn) != Status::Ok) return false;
    if (!Branch<Model>::tangent(Gn, t, tn)) return false;
    return t.dot(tn) >= T(0.9);
  }
  // the invariant of the arc broken at a branch point: s reached 1, the angle limit passed, or
  // the branch turned back (a fold)
  bool broken(const V4& zc, const V4& tn) const noexcept {
    return zc[3] >= T(1) || std::abs(zc[2]) > limit || tn[3] <= T(0);
  }

  // Newton at fixed s = 1 from zg. Close to a fold the Jacobian is nearly singular and the
  // steps stall at a rounding floor above tol: a step that stopped shrinking is accepted there
  // if it is below the corrector's own tolerance.
  Status polish(V4 zg, V4& zs) const noexcept {
    zg[3] = T(1);
    T prev = std::numeric_limits<T>::infinity();
    for (int it = 0; it < 50; ++it) {
      V3 Fi;
      M34 Gi;
      const Status e = br.eval(zg, Fi, Gi);
      if (e != Status::Ok) return e;
      const Eigen::Matrix<T, 3, 3> J = Gi.template leftCols<3>();
      const Eigen::PartialPivLU<Eigen::Matrix<T, 3, 3>> lu(J);
      const V3 dz = lu.solve(Fi);
      if (!dz.allFinite()) return Status::SingularMatrix;
      zg.template head<3>() -= dz;
      const T dn = dz.template lpNorm<Eigen::Infinity>();
      const T zn = T(1) + zg.template head<3>().template lpNorm<Eigen::Infinity>();
      if (dn <= tol * zn || (dn > T(0.5) * prev && dn <= std::sqrt(eps) * T(1e-2) * zn)) {
        zs = zg;
        return Status::Ok;
      }
      prev = dn;
    }
    return Status::NotConverged;
  }

  // The step of length h from z to zc broke the invariant: the outcome of the solve. The first
  // point where it breaks is bracketed by bisection on the step length, [lo, hi] keeping
  // "unbroken at lo, broken at hi" (lo = 0 is z); what breaks there decides. x_out is written
  // only with Ok; inf gets s_reached (and s_fold at a fold).
  Status settle(T h, const V4& zc, State<T>& x_out, EquilibriumInfo& inf) const noexcept {
    int its = 0;
    T lo = T(0), hi = h;
    V4 zlo = z, zhi = zc;
    for (int k = 0; k < 200 && hi - lo > std::sqrt(eps) * h; ++k) {
      const T mid = T(0.5) * (lo + hi);
      V4 zm, tm;
      if (!advance(mid, zm, tm, its)) return Status::NotConverged;
      if (broken(zm, tm)) {
        hi = mid;
        zhi = zm;
      } else {
        lo = mid;
        zlo = zm;
      }
    }
    if (zhi[3] >= T(1)) {
      // s = 1 first: land on it from the bracket; the root must lie within the bracket
      V4 zs;
      const Status ps = polish(zhi, zs);
      if (ps != Status::Ok) return ps == Status::SingularMatrix ? Status::NotConverged : ps;
      const T near = T(2) * (zhi - zlo).norm() + std::sqrt(eps) * (T(1) + zhi.norm());
      if (!((zs - zhi).norm() <= near)) return Status::NotConverged;
      if (std::abs(zs[2]) > limit) {
        inf.s_reached = double(zlo[3]);
        return Status::HitchAngleLimit;
      }
      inf.s_reached = 1.0;
      x_out = br.state(zs);
      return Status::Ok;
    }
    if (std::abs(zhi[2]) > limit) {
      inf.s_reached = double(zlo[3]);
      return Status::HitchAngleLimit;
    }
    // the fold: s is largest there, and the bracket is narrow enough for s to be flat across it
    inf.s_fold = double(std::max(zlo[3], zhi[3]));
    inf.s_reached = inf.s_fold;
    return Status::NoEquilibrium;
  }
};

}  // namespace detail

/// The equilibrium of `m` for constant steer `delta` [rad] on the physical branch. x_out gets
/// [v, r, 0, theta]. Status NoEquilibrium at a fold (info->s_fold tells where), HitchAngleLimit
/// if the branch reaches opt.theta_limit first, NotConverged if the continuation stalls.
/// x_out is untouched on failure.
///
/// Each accepted step keeps the invariant: the arc from x = 0 to the current point z has
/// 0 <= s < 1, |theta| <= theta_limit and ds/d(arc) > 0 (no fold yet). A step whose end breaks
/// any of the three (s >= 1, |theta| > theta_limit, or the tangent's s turned back) is not
/// taken as it is: the first point on that step's arc where one of them breaks is bracketed by
/// bisection on the step length, and what breaks there decides the outcome. So s = 1 reached
/// before the fold gives the steady state (Newton at exactly s = 1 from the bracketed point,
/// accepted only if it stays within the bracket: the root on this branch, never the far root
/// past the fold); a fold first gives NoEquilibrium with s_fold the fold's own steer fraction
/// (s is largest there); the angle limit first gives HitchAngleLimit. A steady state at s = 1
/// within the limit is returned even if the arc beyond it leaves the limit.
template <class Model>
[[nodiscard]] Status equilibrium(const Model& m, const Input<typename Model::Scalar>& delta,
                                 State<typename Model::Scalar>& x_out, EquilibriumInfo* info = nullptr,
                                 EquilibriumOptions opt = {}) noexcept {
  using T = typename Model::Scalar;
  using V4 = Eigen::Matrix<T, 4, 1>;
  using V3 = Eigen::Matrix<T, 3, 1>;
  using M34 = Eigen::Matrix<T, 3, 4>;
  EquilibriumInfo inf;
  auto finish = [&](Status s) noexcept {
    inf.status = s;
    if (info != nullptr) *info = inf;
    return s;
  };
  if (!m.ready()) return finish(Status::InvalidParameter);
  if (!delta.allFinite()) return finish(Status::InvalidInput);
  for (int i = 0; i < 3; ++i)
    if (!(std::abs(delta[i]) < T(detail::kMaxSteer))) return finish(Status::InvalidInput);
  if (!(opt.theta_limit > 0.0) || !(opt.theta_limit <= kMaxHitchAngle) || opt.max_steps < 1)
    return finish(Status::InvalidArgument);
  if (delta.isZero(T(0))) {
    x_out.setZero();
    inf.s_reached = 1.0;
    return finish(Status::Ok);
  }
  const T eps = Eigen::NumTraits<T>::epsilon();
  const T tol = T(64) * eps;
  const T limit = T(opt.theta_limit);
  const detail::Branch<Model> br{m, delta, m.speed(), m.params().l1()};

  V3 F;
  M34 G;
  detail::Continuation<Model> c{br, eps, tol, limit, V4::Zero(), V4::Zero()};
  Status s = br.eval(c.z, F, G);
  if (s != Status::Ok) return finish(s);
  if (!detail::Branch<Model>::tangent(G, V4(T(0), T(0), T(0), T(1)), c.t)) return finish(Status::SingularMatrix);
  if (c.t[3] < T(0)) c.t = -c.t;
  T h = T(opt.h_initial);

  for (int step = 0; step < opt.max_steps; ++step) {
    inf.steps = step + 1;
    V4 zc, tn;
    int its = 0;
    if (!c.advance(h, zc, tn, its)) {
      h /= T(2);
      if (h < T(opt.h_min)) return finish(Status::NotConverged);
      continue;
    }
    if (!c.broken(zc, tn)) {
      c.z = zc;
      c.t = tn;
      inf.s_reached = double(c.z[3]);
      if (its <= 3) h = std::min(h * T(1.6), T(opt.h_max));
      continue;
    }
    // the invariant breaks within this step: its first breaking point decides
    return finish(c.settle(h, zc, x_out, inf));
  }
  return finish(Status::NotConverged);
}

}  // namespace hitchdyn
