// hitchdyn: the three car-trailer models of SAE 2003-01-1321 (Deng & Kang, 2003).
//
//   LinearModel     eq. (3) with (A2)/(A3): x_dot = A x + B delta, the model at straight running.
//   NonlinearModel  eq. (A1): M(theta) q_dot = K(theta, u) q / u + E(theta) w,
//                   q = [v, r, phi], w = [delta_f, delta_r, delta_t + tan(theta)], theta_dot = phi.
//                   Nonlinear in the hitch angle only; velocity products dropped (paper's assumptions).
//   ExactModel      the fully nonlinear planar rigid-body model: exact kinematics, all centripetal
//                   terms, exact slip angles atan2(V_lat, V_long) in each wheel's frame. Not in the paper;
//                   it measures the paper's approximations. Its tyres are linear (the default) or
//                   saturating (tyre.hpp), and it takes a lateral force at the trailer's CG (a side wind).
//
// All three share one static interface (no virtuals), from detail::ModelBase (CRTP):
//   Status init(const Params<T>&, T u, Check* = nullptr)         validates once, at setup
//   Status derivatives(x, delta, xdot&) const noexcept
//   Status jacobians(x, delta, J_xdot_x&, J_xdot_delta&) const noexcept
//   Status forces(x, delta, Forces&) const noexcept
// Every call checks its point (finite, |theta| < kMaxHitchAngle, |delta_i| < pi/2) and leaves its
// outputs untouched on failure. Units: SI, angles in rad, u in m/s.
#pragma once

#include <cmath>
#include <type_traits>

#include <Eigen/Core>
#include <Eigen/LU>

#include "hitchdyn/detail/dual.hpp"
#include "hitchdyn/params.hpp"
#include "hitchdyn/status.hpp"
#include "hitchdyn/types.hpp"
#include "hitchdyn/tyre.hpp"

namespace hitchdyn {

/// Which model: used by the Python layer and the C interface to pick an instantiation.
enum class ModelKind : std::int32_t { Linear = 0, Nonlinear = 1, Exact = 2 };

namespace detail {

inline constexpr double kMaxSteer = 1.5707963267948966;  // |delta_i| < pi/2 [rad]

/// Whether every entry of a fixed-size vector is finite: Eigen's allFinite() by a scalar test per
/// entry (the same answer; Eigen's form, a comparison of x - x with itself, is an out-of-line call
/// in the step's path).
template <class V>
inline bool all_finite(const V& v) noexcept {
  for (Eigen::Index i = 0; i < v.size(); ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

template <typename T>
Status check_point(const State<T>& x, const Input<T>& d) noexcept {
  if (!all_finite(x)) return Status::InvalidState;
  if (!all_finite(d)) return Status::InvalidInput;
  if (!(std::abs(x[kTheta]) < T(kMaxHitchAngle))) return Status::HitchAngleLimit;
  for (int i = 0; i < kNumInputs; ++i)
    if (!(std::abs(d[i]) < T(kMaxSteer))) return Status::InvalidInput;
  return Status::Ok;
}

template <typename T>
bool finite(const Forces<T>& f) noexcept {
  const T v[] = {f.alpha_f, f.alpha_r, f.alpha_t, f.Fyf, f.Fyr, f.Fyt, f.Fxh, f.Fyh, f.ay};
  for (const T& x : v)
    if (!std::isfinite(x)) return false;
  return true;
}

template <typename T>
Status setup(const Params<T>& p, T u, Check* check) noexcept {
  Check c = validate(p);
  if (c) c = validate_speed(u);
  if (check != nullptr) *check = c;
  return c.status;
}

/// M(theta), K(theta, u)/u and E(theta) of (A1), with the paper's misprints corrected, at C = cos(theta).
template <typename T>
void paper_matrices(const Params<T>& p, T u, T C, Eigen::Matrix<T, 3, 3>& M, Eigen::Matrix<T, 3, 3>& Ku,
                    Eigen::Matrix<T, 3, 3>& E) noexcept {
  const T l2 = p.l2();
  const T m2a2 = p.m2 * p.a2;
  const T J2 = p.Iz2 + m2a2 * p.a2;  // trailer inertia about the hitch
  M << p.m1 + p.m2, -p.m2 * p.c - m2a2 * C, -m2a2 * C,
       p.m1 * p.c, p.Iz1, T(0),
       -m2a2 * C, J2 + m2a2 * p.c * C, J2;
  const T iu = T(1) / u;
  Ku(0, 0) = -(p.Cf + p.Cr + p.Ct * C) * iu;
  Ku(0, 1) = (-p.a1 * p.Cf + p.b1 * p.Cr + (p.c * C + l2) * p.Ct) * iu - (p.m1 + p.m2) * u;
  Ku(0, 2) = l2 * p.Ct * iu;
  Ku(1, 0) = (-(p.a1 + p.c) * p.Cf + (p.b1 - p.c) * p.Cr) * iu;
  Ku(1, 1) = (-p.a1 * (p.a1 + p.c) * p.Cf + p.b1 * (p.c - p.b1) * p.Cr) * iu - p.m1 * p.c * u;
  Ku(1, 2) = T(0);
  Ku(2, 0) = l2 * p.Ct * iu;
  Ku(2, 1) = -l2 * (p.c * C + l2) * p.Ct / C * iu + m2a2 * u * C;
  Ku(2, 2) = -l2 * l2 * p.Ct / C * iu;
  E << p.Cf, p.Cr, p.Ct * C,
       (p.a1 + p.c) * p.Cf, (p.c - p.b1) * p.Cr, T(0),
       T(0), T(0), -l2 * p.Ct;
}

/// The forces of the paper's two models from the rates xd at (x, delta): the axles' slip angles
/// at small angles, tyre forces F = -C alpha, the lateral acceleration ay = v_dot + u r and the
/// hitch force of eq. (1), Fyh = m1 ay - Fyf - Fyr. The trailer slip alpha_t is the model's own;
/// Fxh is left to the model.
template <typename T>
void paper_forces(const Params<T>& p, T u, const State<T>& x, const Input<T>& d, const State<T>& xd, T alpha_t,
                  Forces<T>& o) noexcept {
  o.alpha_f = (x[kV] + p.a1 * x[kR]) / u - d[kDeltaF];
  o.alpha_r = (x[kV] - p.b1 * x[kR]) / u - d[kDeltaR];
  o.alpha_t = alpha_t;
  o.Fyf = -p.Cf * o.alpha_f;
  o.Fyr = -p.Cr * o.alpha_r;
  o.Fyt = -p.Ct * o.alpha_t;
  o.ay = xd[kV] + u * x[kR];
  o.Fyh = p.m1 * o.ay - o.Fyf - o.Fyr;
}

/// The largest increment |e| [rad] for which sincos_shift() is used; beyond it the stage angle
/// takes libm (2^-6: a step of 1 ms at a hitch rate of 15 rad/s).
inline constexpr double kAngleShiftMax = 0.015625;

/// sin and cos of theta + e from s = sin(theta), c = cos(theta), for |e| <= kAngleShiftMax, by the
/// angle-addition formula: sin(theta + e) = s + (c sin e + s (cos e - 1)), cos(theta + e) =
/// c - (s sin e - c (cos e - 1)), with sin e and cos e - 1 from their Taylor polynomials to e^7 and
/// e^6. The polynomials' remainders are below |e|^9 / 9! and e^8 / 8! (1.6e-22 and 8.8e-20 at
/// |e| = 2^-6); the corrections are of size |e| and rounded at that size, so each result is within
/// the libm errors of s and c plus half an ulp of sin(theta + e) (and a few eps |e|) of the value
/// at the exact sum theta + e: within 2 eps absolute. Against libm at the rounded angle fl(theta + e)
/// add that rounding (half an ulp of theta) and libm's own error: within 4 eps absolute (tested,
/// tests/cpp/test_core.cpp).
template <typename T>
inline void sincos_shift(T s, T c, T e, T& s_out, T& c_out) noexcept {
  const T e2 = e * e;
  const T se = e + (e * e2) * (T(-1.0 / 6) + e2 * (T(1.0 / 120) + e2 * T(-1.0 / 5040)));  // sin e
  const T cm = e2 * (T(-0.5) + e2 * (T(1.0 / 24) + e2 * T(-1.0 / 720)));                 // cos e - 1
  s_out = s + (c * se + s * cm);
  c_out = c - (s * se - c * cm);
}

/// The stage inputs of an RK4 step that the vehicle's ground pose needs (WithPose): the lateral
/// speed v and yaw rate r of the stage states of stages 2, 3 and 4 (stage 1's are the step's x).
template <typename T>
struct StageRates {
  T v[3];
  T r[3];
};

template <typename T>
class LinearModel;
template <typename T>
class NonlinearModel;
template <typename T>
class ExactModel;

/// The scalar type of each model, for ModelBase (the model is still incomplete where its base is
/// instantiated).
template <class Model>
struct ModelTraits;
template <template <typename> class Model, typename T>
struct ModelTraits<Model<T>> {
  using Scalar = T;
};

struct ModelAccess;
struct BatchAccess;  // batch.hpp: reads NonlinearModel's coefficients
struct NonlinearStageAccess;  // below: NonlinearModel's rates at a given sin and cos of the angle

/// What the three models share (CRTP): the typedefs, the parameters and speed, the ready flag,
/// and the public calls with their guard. Each call checks that init() succeeded and that its
/// point is valid, lets the model compute into locals (Derived::rhs, jacobians_at, forces_at),
/// refuses a non-finite result and only then writes the caller's output.
/// Derived provides `Status build(const Params<T>&, T u) noexcept` (its speed- and
/// parameter-only data for a validated (p, u), committed with commit() only when finite).
template <class Derived>
class ModelBase {
 public:
  using Scalar = typename ModelTraits<Derived>::Scalar;
  using T = Scalar;
  static constexpr int kStates = kNumStates;
  static constexpr int kInputs = kNumInputs;
  using StateVector = State<T>;
  using InputVector = Input<T>;

  /// Validates (p, u) once, then sets the model up. On failure the model is left as it was.
  [[nodiscard]] Status init(const Params<T>& p, T u, Check* check = nullptr) noexcept {
    const Status s = setup(p, u, check);
    if (s != Status::Ok) return s;
    return derived().build(p, u);
  }

  [[nodiscard]] Status derivatives(const State<T>& x, const Input<T>& d, State<T>& xdot) const noexcept {
    const Status s = guard(x, d);
    if (s != Status::Ok) return s;
    State<T> out;
    derived().rhs(x, d, out);
    if (!out.allFinite()) return Status::NonFinite;
    xdot = out;
    return Status::Ok;
  }

  [[nodiscard]] Status jacobians(const State<T>& x, const Input<T>& d, StateMatrix<T>& J_xdot_x,
                                 InputMatrix<T>& J_xdot_delta) const noexcept {
    const Status s = guard(x, d);
    if (s != Status::Ok) return s;
    StateMatrix<T> Jx;
    InputMatrix<T> Jd;
    derived().jacobians_at(x, d, Jx, Jd);
    if (!Jx.allFinite() || !Jd.allFinite()) return Status::NonFinite;
    J_xdot_x = Jx;
    J_xdot_delta = Jd;
    return Status::Ok;
  }

  [[nodiscard]] Status forces(const State<T>& x, const Input<T>& d, Forces<T>& f) const noexcept {
    Status s = guard(x, d);
    if (s != Status::Ok) return s;
    Forces<T> o;
    s = derived().forces_at(x, d, o);
    if (s != Status::Ok) return s;
    if (!finite(o)) return Status::NonFinite;
    f = o;
    return Status::Ok;
  }

  const Params<T>& params() const noexcept { return p_; }
  T speed() const noexcept { return u_; }
  bool ready() const noexcept { return ready_; }

 protected:
  const Derived& derived() const noexcept { return static_cast<const Derived&>(*this); }
  Derived& derived() noexcept { return static_cast<Derived&>(*this); }

  Status guard(const State<T>& x, const Input<T>& d) const noexcept {
    if (!ready_) return Status::InvalidParameter;
    return check_point(x, d);
  }

  /// forces_at of the paper's two models: the rates at (x, d), then detail::paper_forces with the
  /// model's own trailer slip `trailer_slip(p, u)` and longitudinal hitch force `hitch_fx(xd, o)`.
  template <class Slip, class HitchFx>
  Status paper_model_forces(const State<T>& x, const Input<T>& d, Forces<T>& o, Slip trailer_slip,
                            HitchFx hitch_fx) const noexcept {
    State<T> xd;
    derived().rhs(x, d, xd);
    if (!xd.allFinite()) return Status::NonFinite;
    detail::paper_forces(p_, u_, x, d, xd, trailer_slip(p_, u_), o);
    o.Fxh = hitch_fx(xd, o);
    return Status::Ok;
  }

  void commit(const Params<T>& p, T u) noexcept {
    p_ = p;
    u_ = u;
    ready_ = true;
  }

  Params<T> p_{};
  T u_{0};
  bool ready_{false};

 private:
  // the C interface sets a model up again from a (p, u) that init() has accepted before
  friend struct ModelAccess;
  Status init_validated(const Params<T>& p, T u) noexcept { return derived().build(p, u); }
};

}  // namespace detail

// ---------------------------------------------------------------------------------------------
/// Eq. (3): the linear model at straight running, A = A1^{-1} Kt, B = A1^{-1} Bt ((A2), (A3)).
template <typename T = double>
class LinearModel : public detail::ModelBase<LinearModel<T>> {
 public:
  const StateMatrix<T>& A() const noexcept { return A_; }
  const InputMatrix<T>& B() const noexcept { return B_; }

 private:
  friend class detail::ModelBase<LinearModel<T>>;

  Status build(const Params<T>& p, T u) noexcept {
    Eigen::Matrix<T, 3, 3> M, Ku, E;
    detail::paper_matrices(p, u, T(1), M, Ku, E);
    const Eigen::Matrix<T, 3, 3> Mi = M.inverse();
    StateMatrix<T> A = StateMatrix<T>::Zero();
    InputMatrix<T> B = InputMatrix<T>::Zero();
    A.template topLeftCorner<3, 3>() = Mi * Ku;
    // theta column: d/dtheta of E w through w3 = delta_t + tan(theta): E(:,2) at theta = 0 (k14, k34)
    A.template block<3, 1>(0, 3) = Mi * E.col(2);
    A(3, 2) = T(1);
    B.template topRows<3>() = Mi * E;
    // parameters valid but too extreme for the scalar type: refuse, keep the previous state
    if (!A.allFinite() || !B.allFinite()) return Status::NonFinite;
    A_ = A;
    B_ = B;
    this->commit(p, u);
    return Status::Ok;
  }

  void rhs(const State<T>& x, const Input<T>& d, State<T>& xdot) const noexcept { xdot = A_ * x + B_ * d; }

  void jacobians_at(const State<T>&, const Input<T>&, StateMatrix<T>& Jx, InputMatrix<T>& Jd) const noexcept {
    Jx = A_;
    Jd = B_;
  }

  /// Tyre slip angles and forces with small angles; the hitch force from eq. (1),
  /// its longitudinal part is second order and reported as 0.
  Status forces_at(const State<T>& x, const Input<T>& d, Forces<T>& o) const noexcept {
    return this->paper_model_forces(
        x, d, o,
        [&](const Params<T>& p, T u) {
          return (x[kV] - p.c * x[kR] - p.l2() * (x[kR] + x[kPhi])) / u - x[kTheta] - d[kDeltaT];
        },
        [](const State<T>&, const Forces<T>&) { return T(0); });
  }

  StateMatrix<T> A_{StateMatrix<T>::Zero()};
  InputMatrix<T> B_{InputMatrix<T>::Zero()};
};

// ---------------------------------------------------------------------------------------------
/// Eq. (A1): the paper's nonlinear model, nonlinear in the hitch angle theta.
template <typename T = double>
class NonlinearModel : public detail::ModelBase<NonlinearModel<T>> {
 private:
  friend class detail::ModelBase<NonlinearModel<T>>;
  friend struct detail::BatchAccess;
  friend struct detail::NonlinearStageAccess;

  Status build(const Params<T>& p, T u) noexcept {
    Coefficients k;
    k.set(p, u);
    if (!k.finite()) return Status::NonFinite;  // valid, but too extreme for the scalar type
    k_ = k;
    this->commit(p, u);
    return Status::Ok;
  }

  /// x_dot of (A1). The 3x3 solve M(theta) q_dot = K q / u + E w uses the structure of M (row 2
  /// has no phi_dot term; eliminating phi_dot between rows 1 and 3 leaves a scalar pivot
  /// D = m1 + h (1 + c^2 m1 / Iz1) > 0 with h = m2 (Iz2 + m2 a2^2 sin^2) / (Iz2 + m2 a2^2), a sum of
  /// positive terms, so nothing cancels in it); the speed-only coefficients are computed at init.
  /// One sin, one cos, one division; jacobians_at() applies the same solve to its columns.
  void rhs(const State<T>& x, const Input<T>& d, State<T>& xdot) const noexcept {
    T qd0, qd1, qd2;
    rates(x[kV], x[kR], x[kPhi], std::cos(x[kTheta]), std::sin(x[kTheta]), d, qd0, qd1, qd2);
    xdot = State<T>(qd0, qd1, qd2, x[kPhi]);
  }

 public:
  /// One RK4 step of (A1), what rk4_step() runs for this model, laid out for the step's dependency
  /// graph: the stage updates are scalar and each stage's angle comes first (theta_dot = phi, so
  /// stage 2's angle needs x only and stage k + 1's needs stage k's phi, not the stage's last
  /// result). The stage angles are theta + e with e = f phi_k small: their sin and cos come from
  /// the first stage's by the angle-addition formula (detail::sincos_shift, |e| <= 2^-6), so the
  /// step makes one libm sincos instead of four; a larger increment takes libm. The input is
  /// checked once (it is the same for the four stages); each stage state is checked as
  /// derivatives() checks it, so the statuses are those of the generic step. The values differ
  /// from rk4_libm() (the generic step's bits) by the rounding of the stage sines and cosines:
  /// at most 4 eps absolute in each (tests/cpp/test_core.cpp, with the stage rates' bound).
  [[nodiscard]] Status rk4(const State<T>& x, const Input<T>& d, T dt, State<T>& x_next) const noexcept {
    return rk4_impl<true, false>(x, d, dt, x_next, nullptr);
  }

  /// The same step with every stage's sin and cos from libm: the generic step's operations in its
  /// order (the same bits and the same statuses), the reference rk4() is tested and timed against.
  [[nodiscard]] Status rk4_libm(const State<T>& x, const Input<T>& d, T dt, State<T>& x_next) const noexcept {
    return rk4_impl<false, false>(x, d, dt, x_next, nullptr);
  }

  /// rk4() (kShift) or rk4_libm() (the same bits and statuses) that also hands out the stage states'
  /// v and r (stages 2-4), for the pose's stages (WithPose::rk4). `st` is written only on success.
  template <bool kShift = true>
  [[nodiscard]] Status rk4_stages(const State<T>& x, const Input<T>& d, T dt, State<T>& x_next,
                                  detail::StageRates<T>& st) const noexcept {
    return rk4_impl<kShift, true>(x, d, dt, x_next, &st);
  }

 private:
  template <bool kShift, bool kStages>
  Status rk4_impl(const State<T>& x, const Input<T>& d, T dt, State<T>& x_next,
                  detail::StageRates<T>* stages) const noexcept {
    if (!std::isfinite(dt) || !(dt > T(0))) return Status::InvalidTimeStep;
    const Status s0 = this->guard(x, d);
    if (s0 != Status::Ok) return s0;
    const T h2 = dt / T(2);
    const T v = x[kV], r = x[kR], ph = x[kPhi], th = x[kTheta];
    const T C0 = std::cos(th), S0 = std::sin(th);
    T a0, a1, a2;
    rates(v, r, ph, C0, S0, d, a0, a1, a2);
    if (!finite3(a0, a1, a2)) return Status::NonFinite;
    // a stage at x + f k (k = [q, phi_k], the previous stage's rates): its state, its checks and its
    // rates, the angle first (it needs phi_k only)
    detail::StageRates<T> got{};  // the stage states' v and r (kStages), handed out on success
    auto stage = [&](int i, T f, T q0, T q1, T q2, T phk, T& phs, T& o0, T& o1, T& o2) noexcept {
      const T e = f * phk;
      const T ths = th + e;
      const T vs = v + f * q0, rs = r + f * q1;
      phs = ph + f * q2;
      if constexpr (kStages) {
        got.v[i] = vs;
        got.r[i] = rs;
      } else {
        (void)i;
      }
      const Status st = stage_check(vs, rs, phs, ths);
      if (st != Status::Ok) return st;
      T Cs, Ss;
      if (kShift && std::abs(e) <= T(detail::kAngleShiftMax)) {
        detail::sincos_shift(S0, C0, e, Ss, Cs);
      } else {
        Cs = std::cos(ths);
        Ss = std::sin(ths);
      }
      rates(vs, rs, phs, Cs, Ss, d, o0, o1, o2);
      return finite3(o0, o1, o2) ? Status::Ok : Status::NonFinite;
    };
    T ph2 = 0, b0 = 0, b1 = 0, b2 = 0;  // stage 2 at x + h/2 k1 (k1 = [a, phi])
    Status s = stage(0, h2, a0, a1, a2, ph, ph2, b0, b1, b2);
    if (s != Status::Ok) return s;
    T ph3 = 0, c0 = 0, c1 = 0, c2 = 0;  // stage 3 at x + h/2 k2 (k2 = [b, phi2])
    s = stage(1, h2, b0, b1, b2, ph2, ph3, c0, c1, c2);
    if (s != Status::Ok) return s;
    T ph4 = 0, e0 = 0, e1 = 0, e2 = 0;  // stage 4 at x + h k3 (k3 = [c, phi3])
    s = stage(2, dt, c0, c1, c2, ph3, ph4, e0, e1, e2);
    if (s != Status::Ok) return s;
    // x + dt/6 (k1 + 2 (k2 + k3) + k4), k4 = [e, phi4]
    const T w = dt / T(6);
    const State<T> out(v + w * ((a0 + T(2) * (b0 + c0)) + e0), r + w * ((a1 + T(2) * (b1 + c1)) + e1),
                       ph + w * ((a2 + T(2) * (b2 + c2)) + e2), th + w * ((ph + T(2) * (ph2 + ph3)) + ph4));
    if (!detail::all_finite(out)) return Status::NonFinite;
    x_next = out;
    if constexpr (kStages) {
      *stages = got;
    } else {
      (void)stages;
    }
    return Status::Ok;
  }

  static bool finite3(T a, T b, T c) noexcept { return std::isfinite(a) && std::isfinite(b) && std::isfinite(c); }

  // a stage state's checks, as check_point() makes them (the input passed them at the first stage)
  static Status stage_check(T v, T r, T ph, T th) noexcept {
    if (!(finite3(v, r, ph) && std::isfinite(th))) return Status::InvalidState;
    if (!(std::abs(th) < T(kMaxHitchAngle))) return Status::HitchAngleLimit;
    return Status::Ok;
  }

  /// The rates [v_dot, r_dot, phi_dot] of (A1) at (v, r, phi) and the angle's cos C and sin S.
  void rates(T v, T r, T ph, T C, T S, const Input<T>& d, T& qd0_out, T& qd1_out, T& qd2_out) const noexcept {
    const Coefficients& k = k_;
    // structured solve: the pivot D = D0 + D1 sin^2(theta), both parts positive
    const T S2 = S * S;
    const T D = k.D0 + k.D1 * S2;
    // one division gives both 1/C and 1/D (the division's latency is most of a stage's)
    const T inv = T(1) / (C * D);
    const T iC = D * inv, iD = C * inv;
    const T kC = k.m2a2 * C;
    // right-hand side K(theta) q / u + E(theta) w (w3 = delta_t + tan(theta)); the terms in 1/cos(theta)
    // gathered and added last, as they wait for the division
    const T f0 = (k.k11 + k.k11c * C) * v + (k.k12 + k.k12c * C) * r + k.k13 * ph + k.Cf * d[kDeltaF] +
                 k.Cr * d[kDeltaR] + k.Ct * (C * d[kDeltaT] + S);
    const T f1 = k.k21 * v + k.k22 * r + k.e21 * d[kDeltaF] + k.e22 * d[kDeltaR];
    const T f2 = ((k.k31 * v + (k.k32 + k.mau * C) * r) + k.e33 * d[kDeltaT]) + iC * (k.k33 * (r + ph) + k.e33 * S);
    const T qd0 = ((f0 + (k.hI0 + k.hI1 * S2) * f1) + kC * k.iJ2 * f2) * iD;
    const T qd1 = (f1 - k.m1c * qd0) * k.iIz1;
    const T qd2 = (f2 + kC * qd0 - (k.J2 + kC * k.c) * qd1) * k.iJ2;
    qd0_out = qd0;
    qd1_out = qd1;
    qd2_out = qd2;
  }

  /// Analytic Jacobians of derivatives() (at any state, not only at rest), by the structured solve
  /// of rates() applied to each column: J_x = M^{-1} [K/u, g], J_delta = M^{-1} E, with the theta
  /// column g = dK/dtheta q/u + d(E w)/dtheta - dM/dtheta q_dot (w3 = delta_t + tan(theta)).
  /// One sin, one cos, one division; the entries of K/u, E and g from the coefficients of init().
  void jacobians_at(const State<T>& x, const Input<T>& d, StateMatrix<T>& Jx, InputMatrix<T>& Jd) const noexcept {
    const Coefficients& k = k_;
    const T C = std::cos(x[kTheta]), S = std::sin(x[kTheta]);
    const T v = x[kV], r = x[kR], ph = x[kPhi];
    const T kC = k.m2a2 * C;
    const T S2 = S * S;
    const T D = k.D0 + k.D1 * S2;  // the pivot, as rates() forms it
    const T inv = T(1) / (C * D);
    const T iC = D * inv, iD = C * inv;
    const T kCJ = kC * k.iJ2;             // row 3's weight in row 1's elimination
    const T hI = k.hI0 + k.hI1 * S2;      // row 2's
    const T a32 = k.J2 + kC * k.c;        // M(2, 1)
    // M^{-1} (y0, y1, y2), as rates() solves it
    auto solve = [&](T y0, T y1, T y2, T& z0, T& z1, T& z2) noexcept {
      z0 = ((y0 + hI * y1) + kCJ * y2) * iD;
      z1 = (y1 - k.m1c * z0) * k.iIz1;
      z2 = (y2 + kC * z0 - a32 * z1) * k.iJ2;
    };
    // the same with y1 = 0 or y2 = 0 (the zero terms dropped: the same values)
    auto solve_y1zero = [&](T y0, T y2, T& z0, T& z1, T& z2) noexcept {
      z0 = (y0 + kCJ * y2) * iD;
      z1 = -(k.m1c * z0) * k.iIz1;
      z2 = (y2 + kC * z0 - a32 * z1) * k.iJ2;
    };
    auto solve_y2zero = [&](T y0, T y1, T& z0, T& z1, T& z2) noexcept {
      z0 = (y0 + hI * y1) * iD;
      z1 = (y1 - k.m1c * z0) * k.iIz1;
      z2 = (kC * z0 - a32 * z1) * k.iJ2;
    };
    // the entries of K/u and E at theta that are not constant
    const T K00 = k.k11 + k.k11c * C, K01 = k.k12 + k.k12c * C;
    const T K22 = k.k33 * iC, K21 = k.k32 + K22 + k.mau * C;
    const T E02 = k.Ct * C;
    // the rates at x (for dM/dtheta q_dot), as rates() forms them
    const T tw = d[kDeltaT] + S * iC;
    const T f0 = K00 * v + K01 * r + k.k13 * ph + k.Cf * d[kDeltaF] + k.Cr * d[kDeltaR] + k.Ct * (C * d[kDeltaT] + S);
    const T f1 = k.k21 * v + k.k22 * r + k.e21 * d[kDeltaF] + k.e22 * d[kDeltaR];
    const T f2 = k.k31 * v + K21 * r + K22 * ph + k.e33 * tw;
    T q0, q1, q2;
    solve(f0, f1, f2, q0, q1, q2);
    // g: d/dtheta of f, minus dM/dtheta q_dot (d iC/dtheta = S iC^2, d tan/dtheta = iC^2)
    const T m2a2S = k.m2a2 * S;
    const T iC2 = iC * iC;
    const T g0 = -(k.k11c * S) * v - (k.k12c * S) * r + k.Ct * (C - S * d[kDeltaT]) - m2a2S * (q1 + q2);
    const T g2 = (K22 * S * iC - k.mau * S) * r + K22 * S * iC * ph + k.e33 * iC2 - m2a2S * (q0 - k.c * q1);
    T z0, z1, z2;
    Jx.setZero();
    Jd.setZero();
    solve(K00, k.k21, k.k31, z0, z1, z2);
    Jx(0, 0) = z0; Jx(1, 0) = z1; Jx(2, 0) = z2;
    solve(K01, k.k22, K21, z0, z1, z2);
    Jx(0, 1) = z0; Jx(1, 1) = z1; Jx(2, 1) = z2;
    solve_y1zero(k.k13, K22, z0, z1, z2);
    Jx(0, 2) = z0; Jx(1, 2) = z1; Jx(2, 2) = z2;
    solve_y1zero(g0, g2, z0, z1, z2);
    Jx(0, 3) = z0; Jx(1, 3) = z1; Jx(2, 3) = z2;
    Jx(3, 2) = T(1);
    solve_y2zero(k.Cf, k.e21, z0, z1, z2);
    Jd(0, 0) = z0; Jd(1, 0) = z1; Jd(2, 0) = z2;
    solve_y2zero(k.Cr, k.e22, z0, z1, z2);
    Jd(0, 1) = z0; Jd(1, 1) = z1; Jd(2, 1) = z2;
    solve_y1zero(E02, k.e33, z0, z1, z2);
    Jd(0, 2) = z0; Jd(1, 2) = z1; Jd(2, 2) = z2;
  }

  /// Slip angles as the paper uses them, forces F = -C alpha, the hitch force from eqs. (1) and (2)
  /// (restored). The values of paper_model_forces() with one sin and cos of theta: the rates from them
  /// as rhs() forms its own (the same bits), and sin(theta + delta_t) theta's own at delta_t = +-0
  /// (sin(theta) + delta_t: the sign of a zero as sin(theta + delta_t) gives it, for either zero).
  Status forces_at(const State<T>& x, const Input<T>& d, Forces<T>& o) const noexcept {
    const Params<T>& p = this->p_;
    const T u = this->u_;
    const T C = std::cos(x[kTheta]), S = std::sin(x[kTheta]);
    T qd0, qd1, qd2;
    rates(x[kV], x[kR], x[kPhi], C, S, d, qd0, qd1, qd2);
    const State<T> xd(qd0, qd1, qd2, x[kPhi]);
    if (!detail::all_finite(xd)) return Status::NonFinite;
    const T alpha_t = (x[kV] - p.c * x[kR]) / u - p.l2() * (x[kR] + x[kPhi]) / (u * C) - S / C - d[kDeltaT];
    detail::paper_forces(p, u, x, d, xd, alpha_t, o);
    const T sg = d[kDeltaT] == T(0) ? S + d[kDeltaT] : std::sin(x[kTheta] + d[kDeltaT]);
    o.Fxh = -o.Fyt * sg - p.m2 * p.a2 * (xd[kR] + xd[kPhi]) * S;
    return Status::Ok;
  }

  // the speed- and parameter-only coefficients of derivatives(): the entries of K/u and E of (A1),
  // split into their parts constant, proportional to cos(theta) and to 1/cos(theta), named by the
  // paper's 1-based row and column (kij: entry (i, j) of K/u, kijc: its cos(theta) part, eij: entry
  // (i, j) of E)
  struct Coefficients {
    T k11{0}, k11c{0}, k12{0}, k12c{0}, k13{0}, k21{0}, k22{0}, k31{0}, k32{0}, k33{0}, mau{0};
    T Cf{0}, Cr{0}, Ct{0}, e21{0}, e22{0}, e33{0};
    T m1{0}, m2{0}, Iz2{0}, a2{0}, c{0}, m2a2{0}, m1c{0}, J2{0}, iJ2{0}, iIz1{0}, hfac{0};
    // the pivot D = D0 + D1 sin^2 = m1 + h hfac and row 2's weight c h / Iz1 = hI0 + hI1 sin^2, with
    // h = m2 (Iz2 + m2 a2^2 sin^2) / J2
    T D0{0}, D1{0}, hI0{0}, hI1{0};
    void set(const Params<T>& p, T u) noexcept {
      const T iu = T(1) / u, l2 = p.l2();
      k11 = -(p.Cf + p.Cr) * iu;
      k11c = -p.Ct * iu;
      k12 = (-p.a1 * p.Cf + p.b1 * p.Cr + l2 * p.Ct) * iu - (p.m1 + p.m2) * u;
      k12c = p.c * p.Ct * iu;
      k13 = l2 * p.Ct * iu;
      k21 = (-(p.a1 + p.c) * p.Cf + (p.b1 - p.c) * p.Cr) * iu;
      k22 = (-p.a1 * (p.a1 + p.c) * p.Cf + p.b1 * (p.c - p.b1) * p.Cr) * iu - p.m1 * p.c * u;
      k31 = l2 * p.Ct * iu;
      k32 = -l2 * p.c * p.Ct * iu;
      k33 = -l2 * l2 * p.Ct * iu;
      mau = p.m2 * p.a2 * u;
      Cf = p.Cf;
      Cr = p.Cr;
      Ct = p.Ct;
      e21 = (p.a1 + p.c) * p.Cf;
      e22 = (p.c - p.b1) * p.Cr;
      e33 = -l2 * p.Ct;
      m1 = p.m1;
      m2 = p.m2;
      Iz2 = p.Iz2;
      a2 = p.a2;
      c = p.c;
      m2a2 = p.m2 * p.a2;
      m1c = p.m1 * p.c;
      J2 = p.Iz2 + m2a2 * p.a2;
      iJ2 = T(1) / J2;
      iIz1 = T(1) / p.Iz1;
      hfac = T(1) + p.c * p.c * p.m1 * iIz1;
      const T h0 = p.m2 * p.Iz2 * iJ2, h1 = p.m2 * m2a2 * p.a2 * iJ2;
      D0 = p.m1 + h0 * hfac;
      D1 = h1 * hfac;
      hI0 = p.c * h0 * iIz1;
      hI1 = p.c * h1 * iIz1;
    }
    bool finite() const noexcept {
      const T all[] = {k11, k11c, k12, k12c, k13, k21, k22, k31, k32, k33, mau, e21, e22, e33,
                       m2a2, m1c, J2, iJ2, iIz1, hfac, D0, D1, hI0, hI1};
      for (const T& t : all)
        if (!std::isfinite(t)) return false;
      return true;
    }
  };

  Coefficients k_{};
};

namespace detail {
/// The rates [v_dot, r_dot, phi_dot] of a set-up NonlinearModel at (v, r, phi) from a given cos C and
/// sin S of the hitch angle, as its RK4 step forms each stage's: the tests bound the effect of the
/// step's stage sines and cosines (sincos_shift) on them.
struct NonlinearStageAccess {
  template <typename T>
  static void rates(const hitchdyn::NonlinearModel<T>& m, T v, T r, T ph, T C, T S, const Input<T>& d, T out[3]) noexcept {
    m.rates(v, r, ph, C, S, d, out[0], out[1], out[2]);
  }
};
}  // namespace detail

// ---------------------------------------------------------------------------------------------
namespace detail {

/// The input's sines and cosines, the same at every RK4 stage (the input is held over the step).
template <typename S>
struct ExactInputTrig {
  S cf, sf, cr, sr, ct;  // cos and sin of delta_f and delta_r, cos(delta_t)
  S dt;                  // delta_t
};

template <typename S>
ExactInputTrig<S> exact_input_trig(const S* d) noexcept {
  using std::cos;
  using std::sin;
  return ExactInputTrig<S>{cos(d[0]), sin(d[0]), cos(d[1]), sin(d[1]), cos(d[2]), d[2]};
}

/// The exact planar model's right-hand side, generic in the scalar S (plain or dual).
/// Unknowns [v_dot, r_dot, w2_dot] (w2 = r + phi, the trailer yaw rate) after eliminating the
/// hitch force (Fxh, Fyh) on the vehicle:
///   vehicle:  m1 (v_dot + u r) = Fy1 + Fyh,   Iz1 r_dot = Mz1 - c Fyh
///   trailer:  m2 a_x = Ftx - Fxh,  m2 a_y = Fty - Fyh,  Iz2 w2_dot = -b2 cos(delta_t) Ft - a2 (C Fyh - S Fxh)
///   a_x = -v r + c r^2 + a2 w2_dot S + a2 w2^2 C,  a_y = v_dot + u r - c r_dot - a2 w2_dot C + a2 w2^2 S
/// `tyres` (nullptr or not saturating: the linear tyre F = -C alpha) gives each axle's force from its
/// slip; `side_force` Fw [N] acts at the trailer's CG normal to its axis (+ left), (-Fw S, Fw C) in
/// vehicle axes: it adds to the trailer's force balance (Ftx, Fty above), not to its yaw about the CG.
/// exact_rhs_at() takes the input's trigonometry formed once (exact_input_trig()). For a plain scalar
/// and delta_t = 0 the trailer wheel's angle theta + delta_t is theta itself, so its sin and cos are
/// the hitch angle's (sin(theta) + 0 for the sign of a zero, as sin(theta + 0) gives it): the same
/// bits without the second sincos.
template <typename S, typename T>
void exact_rhs_at(const Params<T>& p, T u, const S* x, const ExactInputTrig<S>& in, S* xdot, S* out_forces,
                  const TyreSet<T>* tyres = nullptr, T side_force = T(0)) noexcept {
  using std::atan2;
  using std::cos;
  using std::sin;
  const S& v = x[0];
  const S& r = x[1];
  const S& ph = x[2];
  const S& th = x[3];
  const S w2 = r + ph;
  const S C = cos(th), Sn = sin(th);
  const T l2 = p.l2();
  // front and rear axles: wheel-frame velocities, exact slip, force normal to the wheel
  const S& cf = in.cf;
  const S& sf = in.sf;
  const S& cr = in.cr;
  const S& sr = in.sr;
  const S vyf = v + p.a1 * r, vyr = v - p.b1 * r;
  const S alpha_f = atan2(vyf * cf - u * sf, u * cf + vyf * sf);
  const S alpha_r = atan2(vyr * cr - u * sr, u * cr + vyr * sr);
  const bool sat = tyres != nullptr && tyres->saturating;
  const S Ff = sat ? magic_force(tyres->front, alpha_f) : S(-p.Cf * alpha_f);
  const S Fr = sat ? magic_force(tyres->rear, alpha_r) : S(-p.Cr * alpha_r);
  const S Fy1 = Ff * cf + Fr * cr;              // body-y force of the vehicle's tyres
  const S Mz1 = p.a1 * Ff * cf - p.b1 * Fr * cr;  // their yaw moment about the CG
  // trailer axle velocity in vehicle axes, then in the trailer wheel's frame (angle theta + delta_t)
  const S vx_t = u + l2 * w2 * Sn;
  const S vy_t = v - p.c * r - l2 * w2 * C;
  S cg, sg;
  if constexpr (std::is_same_v<S, T>) {
    if (in.dt == T(0)) {
      cg = C;
      sg = Sn + T(0);
    } else {
      const S g = th + in.dt;
      cg = cos(g);
      sg = sin(g);
    }
  } else {
    const S g = th + in.dt;
    cg = cos(g);
    sg = sin(g);
  }
  const S alpha_t = atan2(-vx_t * sg + vy_t * cg, vx_t * cg + vy_t * sg);
  const S Ft = sat ? magic_force(tyres->trailer, alpha_t) : S(-p.Ct * alpha_t);
  S Ftx = -Ft * sg, Fty = Ft * cg;
  if (side_force != T(0)) {  // the side wind joins the trailer axle's force in the balance
    Ftx = Ftx - side_force * Sn;
    Fty = Fty + side_force * C;
  }
  const S ax_rest = -v * r + p.c * r * r + p.a2 * w2 * w2 * C;  // a_x without the w2_dot term
  const T m12 = p.m1 + p.m2;
  // 3x3 system  Mx [v_dot, r_dot, w2_dot] = rhs
  const S M00 = S(p.c * p.m1), M01 = S(p.Iz1), M02 = S(T(0));
  const S M10 = S(m12), M11 = S(-p.m2 * p.c), M12 = -p.m2 * p.a2 * C;
  const S M20 = p.a2 * p.m1 * C, M21 = S(T(0)), M22 = p.Iz2 + p.m2 * p.a2 * p.a2 * Sn * Sn;
  const S b0 = Mz1 + p.c * Fy1 - p.c * p.m1 * u * r;
  const S b1 = Fty + Fy1 - m12 * u * r - p.m2 * p.a2 * w2 * w2 * Sn;
  const S b2 = -p.b2 * in.ct * Ft - p.a2 * C * (p.m1 * u * r - Fy1) + p.a2 * Sn * (Ftx - p.m2 * ax_rest);
  // Cramer's rule (generic in S; the matrix is a non-singular combination of a mass matrix)
  const S c00 = M11 * M22 - M12 * M21, c01 = M12 * M20 - M10 * M22, c02 = M10 * M21 - M11 * M20;
  const S det = M00 * c00 + M01 * c01 + M02 * c02;
  const S vd = (b0 * c00 + M01 * (M12 * b2 - b1 * M22) + M02 * (b1 * M21 - M11 * b2)) / det;
  const S rd = (M00 * (b1 * M22 - M12 * b2) + b0 * c01 + M02 * (M10 * b2 - b1 * M20)) / det;
  const S wd = (M00 * (M11 * b2 - b1 * M21) + M01 * (b1 * M20 - M10 * b2) + b0 * c02) / det;
  xdot[0] = vd;
  xdot[1] = rd;
  xdot[2] = wd - rd;
  xdot[3] = ph;
  if (out_forces != nullptr) {
    const S ay = vd + u * r;
    const S Fyh = p.m1 * ay - Fy1;
    const S Fxh = Ftx - p.m2 * (ax_rest + p.a2 * wd * Sn);
    out_forces[0] = alpha_f; out_forces[1] = alpha_r; out_forces[2] = alpha_t;
    out_forces[3] = Ff; out_forces[4] = Fr; out_forces[5] = Ft;
    out_forces[6] = Fxh; out_forces[7] = Fyh; out_forces[8] = ay;
  }
}

template <typename S, typename T>
void exact_rhs(const Params<T>& p, T u, const S* x, const S* d, S* xdot, S* out_forces,
               const TyreSet<T>* tyres = nullptr, T side_force = T(0)) noexcept {
  exact_rhs_at<S, T>(p, u, x, exact_input_trig(d), xdot, out_forces, tyres, side_force);
}

}  // namespace detail

/// The fully nonlinear planar model (not in the paper). Its Jacobians are exact to rounding,
/// by forward-mode differentiation of the same code (detail::Dual).
template <typename T = double>
class ExactModel : public detail::ModelBase<ExactModel<T>> {
 private:
  friend class detail::ModelBase<ExactModel<T>>;

  using Base = detail::ModelBase<ExactModel<T>>;

 public:
  using Base::init;
  /// init() with a tyre option (tyre.hpp): the parameters checked as by init(), then the option
  /// (InvalidArgument), then the saturating tyre's axle loads (InvalidParameter if an axle is
  /// lifted). On failure the model is left as it was. init(p, u) keeps the option set last.
  [[nodiscard]] Status init(const Params<T>& p, T u, const TyreOptions<T>& tyre, Check* check = nullptr) noexcept {
    const Status s = detail::setup(p, u, check);
    if (s != Status::Ok) return s;
    if (validate(tyre) != Status::Ok) return Status::InvalidArgument;
    return build_with(p, u, tyre);
  }
  /// The lateral force Fw [N] at the trailer's CG, normal to its axis, + left (a side wind), held
  /// until set again; 0 at construction. InvalidInput (and Fw unchanged) unless finite.
  [[nodiscard]] Status set_side_force(T Fw) noexcept {
    if (!std::isfinite(Fw)) return Status::InvalidInput;
    side_force_ = Fw;
    return Status::Ok;
  }
  T side_force() const noexcept { return side_force_; }
  const TyreOptions<T>& tyre() const noexcept { return topt_; }

  /// One RK4 step, what rk4_step() runs for this model: the generic step's operations in its order
  /// (the same bits and statuses), with the input's sines and cosines formed once for the four
  /// stages (detail::exact_input_trig) and scalar stage updates, each stage's angle first. The input
  /// is checked once; each stage state as derivatives() checks it.
  [[nodiscard]] Status rk4(const State<T>& x, const Input<T>& d, T dt, State<T>& x_next) const noexcept {
    return rk4_impl<false>(x, d, dt, x_next, nullptr);
  }

  /// rk4() that also hands out the stage states' v and r (stages 2-4), for the pose's stages
  /// (WithPose::rk4); `st` is written only on success. The step is the generic step's bits whatever
  /// kShift is (the flag is the nonlinear model's, which has a step with libm and one without).
  template <bool kShift = true>
  [[nodiscard]] Status rk4_stages(const State<T>& x, const Input<T>& d, T dt, State<T>& x_next,
                                  detail::StageRates<T>& st) const noexcept {
    return rk4_impl<true>(x, d, dt, x_next, &st);
  }

 private:
  template <bool kStages>
  Status rk4_impl(const State<T>& x, const Input<T>& d, T dt, State<T>& x_next,
                  detail::StageRates<T>* stages) const noexcept {
    if (!std::isfinite(dt) || !(dt > T(0))) return Status::InvalidTimeStep;
    const Status s0 = this->guard(x, d);
    if (s0 != Status::Ok) return s0;
    const detail::ExactInputTrig<T> in = detail::exact_input_trig(d.data());
    const T h2 = dt / T(2);
    T k1[4], k2[4], k3[4], k4[4];
    if (!stage_rhs(x.data(), in, k1)) return Status::NonFinite;
    detail::StageRates<T> got{};  // the stage states' v and r (kStages), handed out on success
    // the stage state x + f k, the angle first; its checks, then its rates
    auto stage = [&](int i, T f, const T* kp, T* ko) noexcept {
      T xs[4];
      xs[3] = x[kTheta] + f * kp[3];
      xs[0] = x[kV] + f * kp[0];
      xs[1] = x[kR] + f * kp[1];
      xs[2] = x[kPhi] + f * kp[2];
      if constexpr (kStages) {
        got.v[i] = xs[0];
        got.r[i] = xs[1];
      } else {
        (void)i;
      }
      if (!(std::isfinite(xs[0]) && std::isfinite(xs[1]) && std::isfinite(xs[2]) && std::isfinite(xs[3])))
        return Status::InvalidState;
      if (!(std::abs(xs[3]) < T(kMaxHitchAngle))) return Status::HitchAngleLimit;
      return stage_rhs(xs, in, ko) ? Status::Ok : Status::NonFinite;
    };
    Status s = stage(0, h2, k1, k2);
    if (s != Status::Ok) return s;
    s = stage(1, h2, k2, k3);
    if (s != Status::Ok) return s;
    s = stage(2, dt, k3, k4);
    if (s != Status::Ok) return s;
    const T w = dt / T(6);
    State<T> out;
    for (int i = 0; i < 4; ++i) out[i] = x[i] + w * ((k1[i] + T(2) * (k2[i] + k3[i])) + k4[i]);
    if (!detail::all_finite(out)) return Status::NonFinite;
    x_next = out;
    if constexpr (kStages) {
      *stages = got;
    } else {
      (void)stages;
    }
    return Status::Ok;
  }

  Status build(const Params<T>& p, T u) noexcept { return build_with(p, u, topt_); }
  Status build_with(const Params<T>& p, T u, const TyreOptions<T>& tyre) noexcept {
    detail::TyreSet<T> ts;
    const Status s = detail::make_tyres(p, tyre, ts);
    if (s != Status::Ok) return s;
    tyres_ = ts;
    topt_ = tyre;
    this->commit(p, u);
    return Status::Ok;
  }

  // one stage's rates into ko; false unless all finite (derivatives() refuses those with NonFinite)
  bool stage_rhs(const T* xs, const detail::ExactInputTrig<T>& in, T* ko) const noexcept {
    detail::exact_rhs_at<T, T>(this->p_, this->u_, xs, in, ko, nullptr, &tyres_, side_force_);
    return std::isfinite(ko[0]) && std::isfinite(ko[1]) && std::isfinite(ko[2]) && std::isfinite(ko[3]);
  }

  void rhs(const State<T>& x, const Input<T>& d, State<T>& xdot) const noexcept {
    T out[4];
    detail::exact_rhs<T, T>(this->p_, this->u_, x.data(), d.data(), out, nullptr, &tyres_, side_force_);
    xdot = State<T>(out[0], out[1], out[2], out[3]);
  }

  void jacobians_at(const State<T>& x, const Input<T>& d, StateMatrix<T>& Jx, InputMatrix<T>& Jd) const noexcept {
    using D = detail::Dual<T, 7>;
    D xs[4], ds[3], out[4];
    for (int i = 0; i < 4; ++i) xs[i] = D::variable(x[i], i);
    for (int i = 0; i < 3; ++i) ds[i] = D::variable(d[i], 4 + i);
    detail::exact_rhs<D, T>(this->p_, this->u_, xs, ds, out, nullptr, &tyres_, side_force_);
    for (int i = 0; i < 4; ++i) {
      for (int j = 0; j < 4; ++j) Jx(i, j) = out[i].d[static_cast<std::size_t>(j)];
      for (int j = 0; j < 3; ++j) Jd(i, j) = out[i].d[static_cast<std::size_t>(4 + j)];
    }
  }

  Status forces_at(const State<T>& x, const Input<T>& d, Forces<T>& o) const noexcept {
    T out[4], fo[9];
    detail::exact_rhs<T, T>(this->p_, this->u_, x.data(), d.data(), out, fo, &tyres_, side_force_);
    o = Forces<T>{fo[0], fo[1], fo[2], fo[3], fo[4], fo[5], fo[6], fo[7], fo[8]};
    return Status::Ok;
  }

  detail::TyreSet<T> tyres_{};
  TyreOptions<T> topt_{};
  T side_force_{0};
};

/// Eq. (3) in one call: A (4x4) and B (4x3) at speed u. Outputs untouched on failure.
template <typename T>
[[nodiscard]] Status linear_model(const Params<T>& p, T u, StateMatrix<T>& A, InputMatrix<T>& B,
                                  Check* check = nullptr) noexcept {
  LinearModel<T> m;
  const Status s = m.init(p, u, check);
  if (s != Status::Ok) return s;
  A = m.A();
  B = m.B();
  return Status::Ok;
}

namespace detail {

/// Eq. (4)'s matrices for a (p, u) validated before: NonFinite (outputs untouched) when they are
/// not finite in the scalar type.
template <typename T>
[[nodiscard]] Status bicycle_matrices(const Params<T>& p, T u, Eigen::Matrix<T, 2, 2>& A,
                                      Eigen::Matrix<T, 2, 2>& B) noexcept {
  const T k = -p.a1 * p.Cf + p.b1 * p.Cr;
  Eigen::Matrix<T, 2, 2> Ao, Bo;
  Ao << -(p.Cf + p.Cr) / (p.m1 * u), k / (p.m1 * u) - u,
        k / (p.Iz1 * u), -(p.a1 * p.a1 * p.Cf + p.b1 * p.b1 * p.Cr) / (p.Iz1 * u);
  Bo << p.Cf / p.m1, p.Cr / p.m1,
        p.a1 * p.Cf / p.Iz1, -p.b1 * p.Cr / p.Iz1;
  // valid, but too extreme for the scalar type: refuse, outputs untouched
  if (!Ao.allFinite() || !Bo.allFinite()) return Status::NonFinite;
  A = Ao;
  B = Bo;
  return Status::Ok;
}

}  // namespace detail

/// The 2-DOF vehicle-only (bicycle) model of eq. (4): states [v, r],
/// inputs [delta_f, delta_r]. Trailer fields of p are ignored (validated all the same).
template <typename T>
[[nodiscard]] Status bicycle_model(const Params<T>& p, T u, Eigen::Matrix<T, 2, 2>& A, Eigen::Matrix<T, 2, 2>& B,
                                   Check* check = nullptr) noexcept {
  const Status s = detail::setup(p, u, check);
  if (s != Status::Ok) return s;
  return detail::bicycle_matrices(p, u, A, B);
}

}  // namespace hitchdyn
