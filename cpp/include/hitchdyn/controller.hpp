// hitchdyn: the real-time rear-steer stability controller (SAE 2003-01-1321, eqs. 8-12) and the
// closed-loop simulation.
//
// Each tick (sample time Ts [s]) the controller takes the measured state x = [v, r, phi, theta],
// the driver's front steer delta_f [rad] and the speed u [m/s], and returns the rear steer
//     delta_r = K_ff(u) delta_f + K_ref(u) x_ref - K_x(u) x                                  [rad]
// where x_ref = [v_d, r_d] is the reference vehicle of eq. (5), advanced by its exact zero-order-
// hold discretization at the current speed, and the gains are interpolated linearly in u over a
// gain schedule designed offline (hitchdyn.design_schedule). The command is clamped to
// |delta_r| <= max_angle and |delta_r - previous| <= max_rate Ts.
//
// Safe fallback. A non-finite measurement or steer, or a speed outside the schedule, gives the
// fallback command: zero rear steer, approached at the rate limit from the previous command.
// Zero rear steer is the ordinary front-steered car-trailer combination that the driver already
// controls; a gain designed for another speed, or applied to a corrupt measurement, can add
// energy to the trailer mode, while delta_r = 0 adds none, and the rate limit keeps the change
// smooth. While the speed is valid and delta_f finite the reference keeps running, so the
// controller picks up without a jump once the measurement is good again; otherwise the reference
// holds its state. The command is never non-finite.
//
// tick() is noexcept and does not allocate (tests/cpp/test_control.cpp proves it).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <complex>
#include <limits>

#include <Eigen/Core>

#include "hitchdyn/integrate.hpp"
#include "hitchdyn/models.hpp"
#include "hitchdyn/params.hpp"
#include "hitchdyn/reference_model.hpp"
#include "hitchdyn/discretize.hpp"
#include "hitchdyn/status.hpp"
#include "hitchdyn/types.hpp"

namespace hitchdyn {

inline constexpr int kMaxSchedule = 64;  ///< most speeds in a gain schedule

/// One point of a gain schedule: the gains of delta_r = K_ff delta_f + K_ref x_ref - K_x x at u.
template <typename T = double>
struct GainPoint {
  T u{0};                                                      ///< design speed [m/s]
  Eigen::Matrix<T, 1, 4> Kx{Eigen::Matrix<T, 1, 4>::Zero()};   ///< state gain [rad per state unit]
  Eigen::Matrix<T, 1, 2> Kref{Eigen::Matrix<T, 1, 2>::Zero()}; ///< reference-state gain
  T Kff{0};                                                    ///< feedforward from delta_f [rad/rad]
};

// ---- the rear-steer actuator of the closed-loop simulation -------------------------------------
//
// Default time constant. A first-order lag with time constant tau has its -3 dB bandwidth at
// 1 / (2 pi tau). "Integrated Control of Active Vehicle Chassis Control Systems" (doctoral thesis,
// section 5.4.4 "Actuator model", on active rear steering) models the rear-steer actuator as a
// second-order lag with damping ratio 0.7 and states that a bandwidth of about 15 Hz is required
// for acceptable performance; the default tau gives a first-order lag with that bandwidth,
// 1 / (2 pi 15 Hz) = 10.6 ms. No measured time constant of a production electro-mechanical unit
// was found, so this is the required figure, not a measured one: a slower unit (a few Hz, tau of
// 30-50 ms) is a plausible case to check too.
inline constexpr double kActuatorTau = 1.0 / (2.0 * 3.14159265358979323846 * 15.0);  ///< [s]
// Default angle limit: 5 deg. Production rear-axle steering travels 1.5-2.8 deg (Porsche 911:
// up to 2.8 deg counter-phase, 1.5 deg in phase) up to about 10 deg on large cars (ZF AKC class
// systems); 5 deg lies in that range and above the in-phase angles a stability function uses.
inline constexpr double kActuatorMaxAngle = 5.0 * 3.14159265358979323846 / 180.0;     ///< [rad]
// Default rate limit: 30 deg/s, an assumption (no published rate was found): it sweeps the
// +-5 deg range in a third of a second, "tens of degrees per second" for an electric motor
// driving a spindle through a high reduction.
inline constexpr double kActuatorMaxRate = 30.0 * 3.14159265358979323846 / 180.0;     ///< [rad/s]

/// Limits and sample time of the controller.
template <typename T = double>
struct ControllerLimits {
  T Ts{T(0.001)};        ///< sample time [s]
  T max_angle{T(kActuatorMaxAngle)};  ///< |delta_r| limit [rad] (default: the actuator's)
  T max_rate{T(kActuatorMaxRate)};    ///< |d delta_r / dt| limit [rad/s] (default: the actuator's)
};

/// What a controller setup refused, for the Python edge and the C interface.
struct ControllerCheck {
  /// The setting refused (the C interface's hd_controller_item has the same values).
  enum class Item : std::int32_t {
    None = 0,
    Size = 1,      ///< the schedule length n
    Speed = 2,     ///< a schedule speed: below kMinSpeed, or not strictly increasing
    Gain = 3,      ///< a gain of a schedule point is not finite
    Ts = 4,        ///< the sample time
    MaxAngle = 5,  ///< the angle limit
    MaxRate = 6,   ///< the rate limit
    Params = 7,    ///< the parameter set: see params
    Reference = 8, ///< a schedule speed where the reference vehicle (eq. 5) is not stable
  };
  Status status{Status::Ok};
  int index{-1};            ///< schedule index concerned (-1: none)
  Item which{Item::None};   ///< the setting refused
  double value{0.0};        ///< its value (the length for Size)
  Check params{};           ///< the parameter check, for Item::Params

  /// Records a refusal (its status, the setting, the schedule index and the value) and returns s.
  Status refuse(Status s, Item w, int idx, double v) noexcept {
    status = s; which = w; index = idx; value = v;
    return s;
  }
};

/// A schedule's speeds, by index (`u_at(i)` for i in [0, n)): 1 to kMaxSchedule of them, each a
/// valid speed (finite, >= kMinSpeed), strictly increasing. On failure c says which (Item::Size or
/// Item::Speed) and why.
template <class SpeedAt>
[[nodiscard]] Status check_schedule_speeds(int n, SpeedAt u_at, ControllerCheck& c) noexcept {
  using Item = ControllerCheck::Item;
  if (n < 1 || n > kMaxSchedule) return c.refuse(Status::InvalidArgument, Item::Size, -1, double(n));
  for (int i = 0; i < n; ++i) {
    const auto u = u_at(i);
    if (!validate_speed(u)) return c.refuse(Status::InvalidSpeed, Item::Speed, i, double(u));
    if (i > 0 && !(u > u_at(i - 1))) return c.refuse(Status::InvalidArgument, Item::Speed, i, double(u));
  }
  return Status::Ok;
}

template <typename T = double>
class Controller {
 public:
  using Scalar = T;

  /// Set up: validates everything once (parameters, schedule strictly increasing in u, all gains
  /// finite, Ts > 0, 0 < max_angle < pi/2, max_rate > 0), then resets. On failure the controller
  /// is left as it was.
  [[nodiscard]] Status init(const Params<T>& p, const GainPoint<T>* schedule, int n, const ControllerLimits<T>& lim,
                            ControllerCheck* check = nullptr) noexcept {
    ControllerCheck c;
    const Status s = check_setup(p, schedule, n, lim, c);
    if (check != nullptr) *check = c;
    if (s != Status::Ok) return s;
    p_ = p;
    for (int i = 0; i < n; ++i) sched_[i] = schedule[i];
    n_ = n;
    lim_ = lim;
    ready_ = true;
    reset();
    return Status::Ok;
  }

  /// Reference state to zero, previous command to zero.
  void reset() noexcept {
    xref_.setZero();
    last_ = T(0);
    cached_u_ = T(-1);
  }

  /// One sample: measured state x, driver front steer delta_f [rad], speed u [m/s]; writes the
  /// rear-steer command delta_r [rad] (always finite). Returns Ok, CommandSaturated (the command
  /// was clamped), FallbackMeasurement (x or delta_f not finite) or FallbackSpeed (u outside the
  /// schedule or not finite); InvalidParameter if init() never succeeded (delta_r = 0 then).
  /// The reference vehicle is stable over the whole schedule: init() checks it at the schedule's
  /// speeds, and its stability can only be lost with rising speed (det A of eq. (5) falls with u).
  [[nodiscard]] Status tick(const State<T>& x, T delta_f, T u, T& delta_r) noexcept {
    if (!ready_) { delta_r = T(0); return Status::InvalidParameter; }
    Status st = Status::Ok;
    const bool speed_ok = std::isfinite(u) && u >= sched_[0].u && u <= sched_[n_ - 1].u;
    const bool steer_ok = std::isfinite(delta_f);
    const bool meas_ok = steer_ok && x.allFinite();
    T target = T(0);
    if (!speed_ok) {
      st = Status::FallbackSpeed;
    } else {
      if (!discretize(u)) {
        st = Status::FallbackSpeed;
      } else {
        GainPoint<T> g;
        interpolate(u, g);
        if (meas_ok) {
          target = g.Kff * delta_f + g.Kref.dot(xref_) - g.Kx.dot(x);
          if (!std::isfinite(target)) { target = T(0); st = Status::FallbackMeasurement; }
        } else {
          st = Status::FallbackMeasurement;
        }
        if (steer_ok) {
          const Eigen::Matrix<T, 2, 1> xn = Ad_ * xref_ + Bd_ * delta_f;
          if (xn.allFinite()) xref_ = xn;
        }
      }
    }
    // angle and rate limits (the fallback target is rate-limited too, so it never jumps)
    const T step = lim_.max_rate * lim_.Ts;
    const T lo = std::max(-lim_.max_angle, last_ - step);
    const T hi = std::min(lim_.max_angle, last_ + step);
    const T cmd = std::min(std::max(target, lo), hi);
    if (cmd != target && st == Status::Ok) st = Status::CommandSaturated;
    last_ = std::isfinite(cmd) ? cmd : T(0);
    delta_r = last_;
    return st;
  }

  /// Gains interpolated at u (clamped to the schedule's ends).
  void interpolate(T u, GainPoint<T>& g) const noexcept {
    if (n_ == 1 || u <= sched_[0].u) { g = sched_[0]; g.u = u; return; }
    if (u >= sched_[n_ - 1].u) { g = sched_[n_ - 1]; g.u = u; return; }
    int i = 0;
    while (i + 2 < n_ && sched_[i + 1].u < u) ++i;
    const GainPoint<T>& a = sched_[i];
    const GainPoint<T>& b = sched_[i + 1];
    const T w = (u - a.u) / (b.u - a.u);
    g.u = u;
    g.Kx = (T(1) - w) * a.Kx + w * b.Kx;
    g.Kref = (T(1) - w) * a.Kref + w * b.Kref;
    g.Kff = (T(1) - w) * a.Kff + w * b.Kff;
  }

  const Eigen::Matrix<T, 2, 1>& reference_state() const noexcept { return xref_; }
  T last_command() const noexcept { return last_; }
  const ControllerLimits<T>& limits() const noexcept { return lim_; }
  int schedule_size() const noexcept { return n_; }
  const GainPoint<T>& schedule(int i) const noexcept { return sched_[i]; }
  const Params<T>& params() const noexcept { return p_; }
  bool ready() const noexcept { return ready_; }
  /// The discretized reference at the last speed used: x_ref[k+1] = Ad x_ref[k] + Bd delta_f[k].
  const Eigen::Matrix<T, 2, 2>& reference_Ad() const noexcept { return Ad_; }
  const Eigen::Matrix<T, 2, 1>& reference_Bd() const noexcept { return Bd_; }

 private:
  // The checks of init(), in order; the first refusal is recorded in c.
  static Status check_setup(const Params<T>& p, const GainPoint<T>* schedule, int n, const ControllerLimits<T>& lim,
                            ControllerCheck& c) noexcept {
    using Item = ControllerCheck::Item;
    c.params = validate(p);
    if (!c.params) return c.refuse(c.params.status, Item::Params, -1, 0.0);
    if (schedule == nullptr) return c.refuse(Status::InvalidArgument, Item::Size, -1, double(n));
    const Status su = check_schedule_speeds(n, [schedule](int i) noexcept { return schedule[i].u; }, c);
    if (su != Status::Ok) return su;
    for (int i = 0; i < n; ++i) {
      const GainPoint<T>& g = schedule[i];
      if (!g.Kx.allFinite() || !g.Kref.allFinite() || !std::isfinite(g.Kff))
        return c.refuse(Status::InvalidArgument, Item::Gain, i, 0.0);
      // a reference that diverges would drive the command to its limit and hold it there
      Eigen::Matrix<T, 2, 2> Ar;
      Eigen::Matrix<T, 2, 1> Br;
      T Kf;
      if (reference_vehicle(p, g.u, Ar, Br, Kf) != Status::Ok || !reference_stable(Ar))
        return c.refuse(Status::InvalidArgument, Item::Reference, i, double(g.u));
    }
    if (!std::isfinite(lim.Ts) || !(lim.Ts > T(0))) return c.refuse(Status::InvalidTimeStep, Item::Ts, -1, double(lim.Ts));
    if (!std::isfinite(lim.max_angle) || !(lim.max_angle > T(0)) || !(lim.max_angle < T(detail::kMaxSteer)))
      return c.refuse(Status::InvalidArgument, Item::MaxAngle, -1, double(lim.max_angle));
    if (!std::isfinite(lim.max_rate) || !(lim.max_rate > T(0)))
      return c.refuse(Status::InvalidArgument, Item::MaxRate, -1, double(lim.max_rate));
    return Status::Ok;
  }

  /// The reference vehicle's 2 x 2 A has both eigenvalues in the open left half-plane.
  static bool reference_stable(const Eigen::Matrix<T, 2, 2>& A) noexcept {
    return A.trace() < T(0) && A.determinant() > T(0);
  }

  // exact ZOH discretization of eq. (5) at speed u, recomputed only when u changes: p_ was
  // validated by init() and u lies in the schedule's range (positive), so the reference vehicle is
  // formed without validating them again, and c2d_2x1() takes its closed form (the eigenvalues of
  // Ar Ts within 1/2: at Ts = 1 ms the nominal car from kMinSpeed up), else its Taylor path
  bool discretize(T u) noexcept {
    if (u == cached_u_) return true;
    Eigen::Matrix<T, 2, 2> Ar;
    Eigen::Matrix<T, 2, 1> Br;
    if (detail::reference_vehicle_validated(p_, u, Ar, Br) != Status::Ok) return false;
    Eigen::Matrix<T, 2, 2> Ad;
    Eigen::Matrix<T, 2, 1> Bd;
    if (c2d_2x1<T>(Ar, Br, lim_.Ts, Ad, Bd) != Status::Ok) return false;
    Ad_ = Ad;
    Bd_ = Bd;
    cached_u_ = u;
    return true;
  }

  Params<T> p_{};
  GainPoint<T> sched_[kMaxSchedule]{};
  int n_{0};
  ControllerLimits<T> lim_{};
  Eigen::Matrix<T, 2, 1> xref_{Eigen::Matrix<T, 2, 1>::Zero()};
  Eigen::Matrix<T, 2, 2> Ad_{Eigen::Matrix<T, 2, 2>::Identity()};
  Eigen::Matrix<T, 2, 1> Bd_{Eigen::Matrix<T, 2, 1>::Zero()};
  T last_{0};
  T cached_u_{-1};
  bool ready_{false};
};

inline constexpr int kMaxLatency = 8;  ///< most controller samples of command latency

/// The rear-steer actuator between the controller's command and the wheels: the applied steer a
/// follows the (angle-limited) command c through a first-order lag whose rate is limited,
///     da/dt = clamp((clamp(c, +-max_angle) - a) / tau, +-max_rate),
/// integrated exactly over each plant step (the command is constant over it). tau = 0 is an ideal
/// actuator (a = c, rate-limited if max_rate is finite); max_angle and max_rate may be +inf.
template <typename T = double>
struct ActuatorParams {
  T tau{T(kActuatorTau)};              ///< time constant [s], >= 0
  T max_angle{T(kActuatorMaxAngle)};   ///< |a| limit [rad], > 0
  T max_rate{T(kActuatorMaxRate)};     ///< |da/dt| limit [rad/s], > 0
  /// The ideal actuator: a = c.
  static ActuatorParams ideal() noexcept {
    return {T(0), std::numeric_limits<T>::infinity(), std::numeric_limits<T>::infinity()};
  }
};

/// Checks an actuator once: InvalidArgument (and *which = 1 tau, 2 max_angle, 3 max_rate) for a
/// tau that is negative or not finite, or a limit that is not > 0 (NaN included).
template <typename T>
[[nodiscard]] Status validate(const ActuatorParams<T>& a, int* which = nullptr) noexcept {
  int w = 0;
  if (!std::isfinite(a.tau) || !(a.tau >= T(0))) w = 1;
  else if (!(a.max_angle > T(0))) w = 2;
  else if (!(a.max_rate > T(0))) w = 3;
  if (which != nullptr) *which = w;
  return w == 0 ? Status::Ok : Status::InvalidArgument;
}

namespace detail {

/// One plant step of the actuator: from the applied steer a toward the target c (already within
/// the angle limit) over dt, exactly: a slew at the rate limit while |c - a| > tau max_rate, then
/// the exponential approach. Writes the end value and the mean over the step.
template <typename T>
void actuator_step(const ActuatorParams<T>& act, T a, T c, T dt, T& a_end, T& a_mean) noexcept {
  const T e = c - a;
  const T sgn = e < T(0) ? T(-1) : T(1);
  const T R = act.max_rate;
  T integral = 0;  // of a over the step
  T done = 0;      // time spent slewing
  if (std::isfinite(R)) {
    const T band = act.tau * R;  // the lag's rate reaches R at |c - a| = tau R
    if (std::abs(e) > band) {
      const T slew = (std::abs(e) - band) / R;
      if (slew >= dt) {
        a_end = a + sgn * R * dt;
        a_mean = a + sgn * R * (dt / T(2));
        return;
      }
      integral = slew * (a + sgn * R * (slew / T(2)));
      a = c - sgn * band;
      done = slew;
    }
  }
  const T rest = dt - done;
  if (act.tau == T(0)) {
    a_end = c;
    integral += c * rest;
  } else {
    const T g = -std::expm1(-rest / act.tau);  // 1 - exp(-rest / tau)
    a_end = c + (a - c) * (T(1) - g);
    integral += c * rest + (a - c) * act.tau * g;
  }
  a_mean = integral / dt;
}

/// The command's latency line of a closed-loop run: `latency` controller samples (0 to kMaxLatency)
/// between a tick's command and its arrival at the actuator, filled with the first command.
template <typename T>
class CommandDelay {
 public:
  CommandDelay(int latency, T first) noexcept : n_(latency) {
    for (int i = 0; i < n_; ++i) line_[i] = first;
  }
  /// The command that arrives now, when `dr` leaves the controller.
  T push(T dr) noexcept {
    if (n_ == 0) return dr;
    const T out = line_[pos_];
    line_[pos_] = dr;
    pos_ = (pos_ + 1) % n_;
    return out;
  }

 private:
  T line_[kMaxLatency]{};
  int n_{0};
  int pos_{0};
};

}  // namespace detail

/// Options of simulate_closed_loop().
template <typename T = double>
struct ClosedLoopOptions {
  ActuatorParams<T> actuator{};   ///< the rear-steer actuator (default: the values above)
  int latency{0};                 ///< controller samples between a command and its arrival, 0..kMaxLatency
  T theta_limit{T(kMaxHitchAngle)};  ///< stop (HitchAngleLimit) once |theta| exceeds this [rad]
};

/// Outcome of simulate_closed_loop().
struct ClosedLoopResult {
  Status plant_status{Status::Ok};  ///< Ok, or why the run stopped early (or was refused)
  std::size_t rows{0};         ///< rows 0..rows-1 of the outputs are valid
  std::size_t ticks{0};        ///< controller ticks run
  std::size_t warnings{0};     ///< ticks whose status was not Ok
  double t_stop{0.0};          ///< time of the last valid row from the start [s]
  bool crossing_row{false};    ///< the last row is the hitch-angle crossing inside a step, at t_stop
  /// With StepTooLong: the RK4 step bound [s] where the check refused and the pole [1/s] setting it.
  double h_max{std::numeric_limits<double>::infinity()};
  std::complex<double> pole{std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()};
};

namespace detail {

/// The arguments both closed loops share, checked before the first step: dt (InvalidTimeStep),
/// x0 (InvalidState), theta_limit, the actuator and the latency (InvalidArgument).
template <class X, typename T>
[[nodiscard]] Status check_loop_args(T dt, const X& x0, const ClosedLoopOptions<T>& opt) noexcept {
  if (!std::isfinite(dt) || !(dt > T(0))) return Status::InvalidTimeStep;
  if (!x0.allFinite()) return Status::InvalidState;
  if (!(opt.theta_limit > T(0)) || !(opt.theta_limit <= T(kMaxHitchAngle))) return Status::InvalidArgument;
  if (validate(opt.actuator) != Status::Ok || opt.latency < 0 || opt.latency > kMaxLatency) return Status::InvalidArgument;
  return Status::Ok;
}

/// The plant of a closed-loop run, one piece for simulate_closed_loop() and
/// simulate_closed_loop_estimated(): the state integrated by RK4 at dt, the actuator turning the
/// command that has arrived into the applied rear steer (the plant's rear-steer input over a step
/// is the applied steer's mean over it), the step checked along the run (StepGuard), and the stop
/// at theta_limit, with the crossing inside a step as a last row where an RK4 stage passes the
/// model's own limit. No allocation.
template <class Model>
class LoopPlant {
 public:
  using T = typename Model::Scalar;

  /// At x0 with a settled actuator: the applied steer is `command` (the controller's last) within
  /// the angle limit, and the latency line is filled with it.
  LoopPlant(const Model& m, const ClosedLoopOptions<T>& opt, T dt, const State<T>& x0, T command) noexcept
      : m_(m), act_(opt.actuator), theta_limit_(opt.theta_limit), dt_(dt),
        ideal_(opt.actuator.tau == T(0) && !std::isfinite(opt.actuator.max_rate)), latency_(opt.latency),
        first_(command), x_(x0) {
    applied_ = target_ = limit_angle(command);
  }

  /// The rows of the run, 0 to n - 1, one loop for both closed loops: every `ratio` rows tick(k, dr)
  /// runs the controller (it writes the command dr and returns the controller's status, counted in
  /// res.ticks and, when not Ok, in res.warnings) and the command enters the latency line; then
  /// the command that has arrived acts on the actuator, row(k, dr) writes row k from state(),
  /// applied() and the caller's own values of the last tick, and the plant steps (advance()). A
  /// crossing row is written last the same way. The driver's steer delta_f has n samples.
  template <class Tick, class Row>
  void run(std::size_t n, int ratio, const T* delta_f, Tick&& tick, Row&& row, ClosedLoopResult& res) noexcept {
    CommandDelay<T> delay(latency_, first_);
    T dr = first_;
    T arrived = first_;  // the command at the actuator's input
    for (std::size_t k = 0; k < n; ++k) {
      if (k % static_cast<std::size_t>(ratio) == 0) {
        if (tick(k, dr) != Status::Ok) ++res.warnings;
        ++res.ticks;
        arrived = delay.push(dr);
      }
      command(arrived);
      row(k, dr);
      if (!advance(k, n, delta_f[k], res)) break;
    }
    if (res.crossing_row) row(res.rows - 1, dr);
  }

  /// Before the first step of a run of n rows: dt against RK4's bound for the model linearized at
  /// the start (the driver's first steer, a non-finite one as 0). false: StepTooLong refuses the
  /// run (in res with h_max and pole). A single row, or a start past theta_limit, is not checked.
  [[nodiscard]] bool start(std::size_t n, T delta_f0, ClosedLoopResult& res) noexcept {
    if (n < 2 || !(std::abs(x_[kTheta]) <= theta_limit_)) return true;
    const Input<T> d0(std::isfinite(delta_f0) ? delta_f0 : T(0), applied_, T(0));
    if (guard_.check(m_, x_, d0, dt_) != Status::StepTooLong) return true;
    res.plant_status = Status::StepTooLong;
    note_bound(res);
    return false;
  }

  const State<T>& state() const noexcept { return x_; }
  T applied() const noexcept { return applied_; }

  /// The command at the actuator's input from this row on (held until the next arrival); an
  /// ideal actuator applies it at once.
  void command(T arrived) noexcept {
    target_ = limit_angle(arrived);
    if (ideal_) applied_ = target_;
  }

  /// Once row k of n is written: counts it in res, then steps to row k + 1 with the driver's
  /// steer delta_f (a non-finite one as 0) held over the step. true: state() and applied() are at
  /// row k + 1. false: the run ends, res says why: k was the last row (Ok), |theta| is past
  /// theta_limit (HitchAngleLimit), the step was refused (StepTooLong with h_max and pole, or the
  /// linearization's status) or failed. Where an RK4 stage passed the model's limit
  /// (HitchAngleLimit) and detail::hitch_crossing finds the state at theta_limit inside the step,
  /// res.crossing_row is set, rows and t_stop include it, and state() and applied() are there: the
  /// caller writes row k + 1 from them.
  [[nodiscard]] bool advance(std::size_t k, std::size_t n, T delta_f, ClosedLoopResult& res) noexcept {
    res.rows = k + 1;
    res.t_stop = double(T(k) * dt_);
    if (!(std::abs(x_[kTheta]) <= theta_limit_)) { res.plant_status = Status::HitchAngleLimit; return false; }
    if (k + 1 == n) return false;
    T a_end = target_, a_mean = target_;
    if (!ideal_) actuator_step(act_, applied_, target_, dt_, a_end, a_mean);
    const Input<T> d(std::isfinite(delta_f) ? delta_f : T(0), a_mean, T(0));
    if (k > 0) {
      const Status g = guard_.check(m_, x_, d, dt_);
      if (g != Status::Ok) { res.plant_status = g; note_bound(res); return false; }
    }
    State<T> xn;
    const Status s = rk4_step(m_, x_, d, dt_, xn);
    if (s == Status::HitchAngleLimit) {
      cross(k, d, res);
      return false;
    }
    if (s != Status::Ok) { res.plant_status = s; return false; }
    x_ = xn;
    applied_ = a_end;
    return true;
  }

 private:
  T limit_angle(T c) const noexcept { return std::min(std::max(c, -act_.max_angle), act_.max_angle); }
  void note_bound(ClosedLoopResult& res) const noexcept {
    res.h_max = guard_.h_max();
    res.pole = guard_.pole();
  }
  // a stage of the step from row k passed the model's limit: the crossing lies inside this step
  void cross(std::size_t k, const Input<T>& d, ClosedLoopResult& res) noexcept {
    res.plant_status = Status::HitchAngleLimit;
    T frac = 0;
    State<T> xc;
    hitch_crossing(m_, x_, d, dt_, theta_limit_, frac, xc);
    if (!(frac > T(0))) return;
    T a_c = target_, a_cm = target_;
    if (!ideal_) actuator_step(act_, applied_, target_, frac * dt_, a_c, a_cm);
    x_ = xc;
    applied_ = a_c;
    res.rows = k + 2;
    res.t_stop = double((T(k) + frac) * dt_);
    res.crossing_row = true;
  }

  const Model& m_;
  ActuatorParams<T> act_;
  T theta_limit_;
  T dt_;
  bool ideal_;
  int latency_;
  T first_;
  State<T> x_;
  T applied_{0};
  T target_{0};
  StepGuard<Model> guard_{};
};

}  // namespace detail

/// Closed loop: the plant `m` (any model; its speed is m.speed()) integrated by RK4 at dt [s], the
/// controller ticked every Ts = ratio dt, the driver's front steer delta_f[k] (n samples at the
/// plant rate, held over each step) and delta_t = 0.
///
/// The command computed at a tick reaches the actuator `opt.latency` ticks later (a fixed ring
/// buffer, as over a bus; until then the actuator gets the command held at the start), and is held
/// until the next arrival. The actuator (opt.actuator, see ActuatorParams) turns it into the applied
/// rear steer, exactly over each plant step; the plant's rear-steer input over a step is the
/// applied steer's mean over that step. The applied steer starts at the controller's last command
/// (within the actuator's angle limit): a settled actuator.
///
/// `ctl` is used as given (call reset() first for a fresh run). Outputs (caller-owned, n rows):
/// x_out (n x 4), xref_out (n x 2, the reference state [v_d, r_d] the last tick used), dr_out (n,
/// the controller's last command at t_k), status_out (n, the status of the last tick), applied_out
/// (n, the applied rear steer at t_k). All but x_out may be nullptr.
///
/// Checked before the first step (nothing written, rows = 0): the model and controller, the sizes,
/// dt, x0, the options (InvalidArgument), and dt against RK4's stability bound for the model
/// linearized at the start (StepTooLong, with h_max and pole). Along the run the step is checked
/// as in simulate() (StepTooLong, rows so far), and the run stops at a failed step or once |theta|
/// passes theta_limit; a step whose RK4 stages pass the model's own limit ends with its crossing
/// state as the last row (crossing_row, at t_stop), as in simulate(). The plant side of the run is
/// detail::LoopPlant, shared with simulate_closed_loop_estimated().
template <class Model>
[[nodiscard]] ClosedLoopResult simulate_closed_loop(const Model& m, Controller<typename Model::Scalar>& ctl,
                                                    const typename Model::StateVector& x0, typename Model::Scalar dt,
                                                    int ratio, std::size_t n, const typename Model::Scalar* delta_f,
                                                    typename Model::Scalar* x_out, typename Model::Scalar* xref_out,
                                                    typename Model::Scalar* dr_out, std::int32_t* status_out,
                                                    typename Model::Scalar* applied_out = nullptr,
                                                    const ClosedLoopOptions<typename Model::Scalar>& opt = {}) noexcept {
  using T = typename Model::Scalar;
  ClosedLoopResult res;
  if (!m.ready() || !ctl.ready()) { res.plant_status = Status::InvalidParameter; return res; }
  if (n == 0 || delta_f == nullptr || x_out == nullptr || ratio < 1) { res.plant_status = Status::InvalidArgument; return res; }
  res.plant_status = detail::check_loop_args(dt, x0, opt);
  if (res.plant_status != Status::Ok) return res;
  detail::LoopPlant<Model> plant(m, opt, dt, x0, ctl.last_command());
  if (!plant.start(n, delta_f[0], res)) return res;
  Status last = Status::Ok;
  Eigen::Matrix<T, 2, 1> xr = ctl.reference_state();
  auto tick = [&](std::size_t k, T& dr) noexcept {
    xr = ctl.reference_state();  // x_ref at t_k, the value this tick uses
    last = ctl.tick(plant.state(), delta_f[k], m.speed(), dr);
    return last;
  };
  auto row = [&](std::size_t k, T dr) noexcept {
    for (int j = 0; j < 4; ++j) x_out[4 * k + static_cast<std::size_t>(j)] = plant.state()[j];
    if (xref_out != nullptr) {
      xref_out[2 * k] = xr[0];
      xref_out[2 * k + 1] = xr[1];
    }
    if (dr_out != nullptr) dr_out[k] = dr;
    if (applied_out != nullptr) applied_out[k] = plant.applied();
    if (status_out != nullptr) status_out[k] = static_cast<std::int32_t>(last);
  };
  plant.run(n, ratio, delta_f, tick, row, res);
  return res;
}

}  // namespace hitchdyn
