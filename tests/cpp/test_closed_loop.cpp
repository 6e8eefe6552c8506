// Tests of the closed-loop simulation: the rear-steer actuator (first-order lag against its exact
// step response, the rate and angle limits), the command latency over the controller samples at
// 1 kHz and 100 Hz, no heap allocation in the closed-loop tick path, and the RK4 step checked
// along a run (simulate and simulate_closed_loop stop with StepTooLong where the old check at the
// first state let a wrong run end Ok), and the hitch-angle crossing kept as the last row, in the
// loop on the true state and in the loop on measurements alike.
//
// Standalone program: `test_closed_loop [--seed S] [--count N]` (accepted for a uniform command
// line; these tests are deterministic); returns non-zero on failure.
#define EIGEN_RUNTIME_NO_MALLOC
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>

#include <hitchdyn/closed_loop_estimated.hpp>
#include <hitchdyn/controller.hpp>
#include <hitchdyn/integrate.hpp>

#include "alloc_counter.hpp"
#include "check.hpp"

using namespace hitchdyn;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

Params<> nominal() {
  Params<> p;
  p.m1 = 1800; p.Iz1 = 3000; p.a1 = 1.25; p.b1 = 1.55; p.c = 2.6;
  p.m2 = 1200; p.Iz2 = 1900; p.a2 = 3.2; p.b2 = 0.35;
  p.Cf = 160000; p.Cr = 180000; p.Ct = 120000;
  return p;
}

// A controller whose command is the front steer itself (K_ff = 1, no feedback), with limits wide
// enough never to act: what reaches the actuator is then known exactly.
Controller<> pass_through(double Ts) {
  GainPoint<> g[2];
  g[0].u = 5.0;
  g[1].u = 50.0;
  g[0].Kff = g[1].Kff = 1.0;
  ControllerLimits<> lim;
  lim.Ts = Ts;
  lim.max_angle = 1.0;
  lim.max_rate = 1e4;
  Controller<> c;
  CHECKF(c.init(nominal(), g, 2, lim) == Status::Ok, "pass-through controller");
  return c;
}

constexpr std::size_t kN = 3000;
struct Buffers {
  std::array<double, kN> df{}, dr{}, da{};
  std::array<double, 4 * kN> x{};
  std::array<double, 2 * kN> xr{};
  std::array<std::int32_t, kN> st{};
};
Buffers& buffers() {
  static Buffers b;  // static storage: off the stack, and no std::vector in the no-allocation test
  return b;
}

ClosedLoopResult run(const LinearModel<>& m, Controller<>& c, double dt, int ratio, std::size_t n,
                     const ClosedLoopOptions<>& opt) {
  Buffers& b = buffers();
  c.reset();
  const State<> x0 = State<>::Zero();
  return simulate_closed_loop(m, c, x0, dt, ratio, n, b.df.data(), b.x.data(), b.xr.data(), b.dr.data(), b.st.data(),
                              b.da.data(), opt);
}

// ---- the lag: the applied steer's step response is c (1 - exp(-t/tau)) at the samples ----------
void test_lag_step_response() {
  const Params<> p = nominal();
  LinearModel<> m;
  CHECKF(m.init(p, 20.0) == Status::Ok, "model");
  for (int ratio : {1, 10}) {
    const double dt = 1e-3;
    Controller<> c = pass_through(dt * ratio);
    Buffers& b = buffers();
    const double step = 0.01;
    b.df.fill(step);
    ClosedLoopOptions<> opt;
    opt.actuator = ActuatorParams<>{0.05, kInf, kInf};
    const std::size_t n = 1000;
    const ClosedLoopResult r = run(m, c, dt, ratio, n, opt);
    CHECKF(r.plant_status == Status::Ok && r.rows == n, "lag run: %s rows %zu", status_name(r.plant_status), r.rows);
    double worst = 0;
    for (std::size_t k = 0; k < n; ++k) {
      const double want = step * (1.0 - std::exp(-double(k) * dt / 0.05));
      worst = std::max(worst, std::abs(b.da[k] - want));
    }
    CHECKF(worst <= 1e-15, "ratio %d: applied steer against c (1 - exp(-t/tau)): worst error %g rad", ratio, worst);
    CHECKF(b.dr[0] == step && b.da[0] == 0.0, "the command acts at once, the applied steer starts at 0");
  }
  // the default actuator is the documented one, and tau = 0 without limits is no actuator at all
  const ActuatorParams<> d;
  CHECK(d.tau == kActuatorTau && d.max_angle == kActuatorMaxAngle && d.max_rate == kActuatorMaxRate);
  CHECK(std::abs(kActuatorTau - 0.0106103) < 1e-6 && std::abs(kActuatorMaxAngle - 0.0872665) < 1e-6);
  Controller<> c = pass_through(1e-3);
  Buffers& b = buffers();
  for (std::size_t k = 0; k < kN; ++k) b.df[k] = 0.02 * std::sin(0.01 * double(k));
  ClosedLoopOptions<> opt;
  opt.actuator = ActuatorParams<>::ideal();
  const ClosedLoopResult r = run(m, c, 1e-3, 1, 500, opt);
  bool same = r.rows == 500;
  for (std::size_t k = 0; k < r.rows; ++k) same = same && b.da[k] == b.dr[k];
  CHECKF(same, "the ideal actuator applies the command itself");
}

// ---- rate and angle limits ------------------------------------------------------------------------
void test_limits() {
  LinearModel<> m;
  CHECKF(m.init(nominal(), 20.0) == Status::Ok, "model");
  Controller<> c = pass_through(1e-3);
  Buffers& b = buffers();
  const double dt = 1e-3, step = 0.05, R = 0.5;
  b.df.fill(step);
  // a pure slew (tau = 0): a = R t until it reaches the command
  ClosedLoopOptions<> opt;
  opt.actuator = ActuatorParams<>{0.0, kInf, R};
  ClosedLoopResult r = run(m, c, dt, 1, 400, opt);
  double worst = 0;
  for (std::size_t k = 0; k < r.rows; ++k) worst = std::max(worst, std::abs(b.da[k] - std::min(R * double(k) * dt, step)));
  CHECKF(r.rows == 400 && worst <= 1e-15, "slew at the rate limit: worst error %g rad", worst);
  // lag and rate limit: a slew until the lag's own rate falls to R (|c - a| = tau R), then the lag
  const double tau = 0.02, band = tau * R, t1 = (step - band) / R;
  opt.actuator = ActuatorParams<>{tau, kInf, R};
  r = run(m, c, dt, 1, 1000, opt);
  worst = 0;
  double max_rate = 0;
  for (std::size_t k = 0; k < r.rows; ++k) {
    const double t = double(k) * dt;
    const double want = t <= t1 ? R * t : step - band * std::exp(-(t - t1) / tau);
    worst = std::max(worst, std::abs(b.da[k] - want));
    if (k > 0) max_rate = std::max(max_rate, std::abs(b.da[k] - b.da[k - 1]) / dt);
  }
  CHECKF(r.rows == 1000 && worst <= 1e-14, "rate-limited lag against its exact solution: worst error %g rad", worst);
  CHECKF(max_rate <= R * (1 + 1e-9) && max_rate >= R * (1 - 1e-9), "the rate limit is reached and kept: %g rad/s", max_rate);
  // angle limit: a command beyond it is applied at the limit, never beyond
  const double A = 5.0 * 3.14159265358979323846 / 180.0;
  b.df.fill(0.2);
  opt.actuator = ActuatorParams<>{0.01, A, kInf};
  r = run(m, c, dt, 1, 1000, opt);
  double peak = 0;
  for (std::size_t k = 0; k < r.rows; ++k) peak = std::max(peak, std::abs(b.da[k]));
  CHECKF(r.rows == 1000 && peak <= A, "angle limit: peak %g rad against %g rad", peak, A);
  CHECKF(std::abs(b.da[r.rows - 1] - A) <= 1e-15, "angle limit reached: %g rad", b.da[r.rows - 1]);
  CHECKF(b.dr[r.rows - 1] == 0.2, "the command itself is not limited by the actuator");
  // bad actuators and latencies are refused before anything runs
  for (const ActuatorParams<>& bad : {ActuatorParams<>{-1.0, A, R}, ActuatorParams<>{kInf, A, R},
                                      ActuatorParams<>{std::nan(""), A, R}, ActuatorParams<>{0.01, 0.0, R},
                                      ActuatorParams<>{0.01, std::nan(""), R}, ActuatorParams<>{0.01, A, -1.0},
                                      ActuatorParams<>{0.01, A, std::nan("")}}) {
    opt.actuator = bad;
    r = run(m, c, dt, 1, 10, opt);
    CHECKF(r.plant_status == Status::InvalidArgument && r.rows == 0, "bad actuator refused: %s", status_name(r.plant_status));
  }
  int which = 0;
  CHECK(validate(ActuatorParams<>{0.01, A, -1.0}, &which) == Status::InvalidArgument && which == 3);
  opt.actuator = ActuatorParams<>{};
  for (int L : {-1, kMaxLatency + 1}) {
    opt.latency = L;
    r = run(m, c, dt, 1, 10, opt);
    CHECKF(r.plant_status == Status::InvalidArgument && r.rows == 0, "latency %d refused", L);
  }
}

// ---- latency: a command reaches the actuator exactly `latency` controller samples later --------
void test_latency() {
  LinearModel<> m;
  CHECKF(m.init(nominal(), 20.0) == Status::Ok, "model");
  const double dt = 1e-3;
  for (int ratio : {1, 10}) {     // controller at 1 kHz and at 100 Hz
    for (int L : {0, 1, 2, kMaxLatency}) {
      Controller<> c = pass_through(dt * ratio);
      Buffers& b = buffers();
      for (std::size_t k = 0; k < kN; ++k) b.df[k] = 0.001 * double(k % 97) - 0.03;  // a new value every sample
      ClosedLoopOptions<> opt;
      opt.actuator = ActuatorParams<>::ideal();
      opt.latency = L;
      const std::size_t n = 2000;
      const ClosedLoopResult r = run(m, c, dt, ratio, n, opt);
      const std::size_t lag = static_cast<std::size_t>(L * ratio);
      bool exact = r.rows == n && r.ticks == (n + static_cast<std::size_t>(ratio) - 1) / static_cast<std::size_t>(ratio);
      for (std::size_t k = 0; k < n; ++k) {
        const double want = k < lag ? 0.0 : b.dr[k - lag];
        exact = exact && b.da[k] == want;
      }
      // and the command itself is the front steer at the last tick
      for (std::size_t k = 0; k < n; ++k) exact = exact && b.dr[k] == b.df[k - k % static_cast<std::size_t>(ratio)];
      CHECKF(exact, "ratio %d latency %d: the applied steer is the command %zu plant samples earlier", ratio, L, lag);
    }
  }
}

// ---- no allocation in the closed-loop tick path (actuator, latency, step check) -------------------
void test_no_allocation() {
  const Params<> p = nominal();
  GainPoint<> g[2];
  g[0].u = 10.0;
  g[1].u = 40.0;
  g[0].Kx << 0.0, 0.2, 0.5, 1.0;
  g[1].Kx = g[0].Kx;
  g[0].Kff = g[1].Kff = 0.1;
  ControllerLimits<> lim;
  lim.Ts = 0.01;
  Controller<> c;
  CHECKF(c.init(p, g, 2, lim) == Status::Ok, "init");
  NonlinearModel<> m;
  CHECKF(m.init(p, 25.0) == Status::Ok, "model");
  Buffers& b = buffers();
  for (std::size_t k = 0; k < kN; ++k) b.df[k] = 0.02 * std::sin(0.005 * double(k));
  State<> x0;
  x0 << 0.01, 0.02, 0.05, -0.01;
  ClosedLoopOptions<> opt;  // the default actuator
  opt.latency = 2;
  static std::array<double, 3 * kN> delta{};
  static std::array<double, kN> t{};
  static std::array<double, 3 * kN> pose{};
  static std::array<double, 9 * kN> forces{};
  for (std::size_t k = 0; k < kN; ++k) {
    t[k] = 1e-3 * double(k);
    delta[3 * k] = b.df[k];
  }
  const long before = hdtest::allocations().load();
  Eigen::internal::set_is_malloc_allowed(false);
  const ClosedLoopResult r = simulate_closed_loop(m, c, x0, 1e-3, 10, kN, b.df.data(), b.x.data(), b.xr.data(), b.dr.data(),
                                                  b.st.data(), b.da.data(), opt);
  const SimResult s = simulate(m, x0, Pose<>::Zero(), t.data(), kN, delta.data(), b.x.data(), pose.data(), forces.data());
  Eigen::internal::set_is_malloc_allowed(true);
  const long after = hdtest::allocations().load();
  CHECKF(after == before, "operator new called %ld times in the closed loop and simulate", after - before);
  CHECKF(r.plant_status == Status::Ok && r.rows == kN, "closed loop ran: %s", status_name(r.plant_status));
  CHECKF(s.status == Status::Ok && s.rows == kN, "simulate ran: %s", status_name(s.status));
  void* volatile probe = ::operator new(32);  // the counter works
  ::operator delete(probe);
  CHECK(hdtest::allocations().load() == after + 1);
}


// A controller that commands nothing (zero gains) over [lo, hi] m/s: the closed loop is the plant
// with the actuator at rest.
Controller<> idle(const Params<>& p, double lo, double hi, double Ts) {
  GainPoint<> g[2];
  g[0].u = lo;
  g[1].u = hi;
  ControllerLimits<> lim;
  lim.Ts = Ts;
  Controller<> c;
  CHECKF(c.init(p, g, 2, lim) == Status::Ok, "idle controller");
  return c;
}

// ---- the RK4 step checked along the run -------------------------------------------------------------
// A long-wheelbase car (a1 = 4.5 m) at 2 m/s from a 1 rad hitch angle: the step bound is 7.8 ms at
// the start and 5.5 ms near straight running, where the run goes. A 7 ms step passes the check at
// the first state and used to end Ok with a result far from the fine-step one.
// Caller-owned buffers of an open-loop run of N samples (grid, steer, states), static in each test.
template <std::size_t N>
struct OpenRun {
  std::array<double, N> t{};
  std::array<double, 3 * N> delta{};
  std::array<double, 4 * N> x{};
  void uniform(double dt) {
    for (std::size_t k = 0; k < N; ++k) t[k] = dt * double(k);
  }
};

// ... and of a closed-loop run: front steer, reference states, rear-steer command, statuses, applied.
template <std::size_t N>
struct LoopRun {
  std::array<double, N> df{}, dro{}, dao{};
  std::array<double, 2 * N> xr{};
  std::array<std::int32_t, N> st{};
};

void test_step_checked_along_the_run() {
  Params<> p = nominal();
  p.a1 = 4.5;
  const double u = 2.0;
  NonlinearModel<> m;
  CHECKF(m.init(p, u) == Status::Ok, "model");
  State<> x0;
  x0 << 0.0, 0.0, 0.0, 1.0;
  constexpr std::size_t n = 2858;  // 20 s at 7 ms
  static OpenRun<n> run;
  static std::array<double, n> fine_t{};
  auto& t = run.t;
  auto& delta = run.delta;
  auto& xo = run.x;
  run.uniform(0.007);
  SimResult r = simulate(m, x0, Pose<>::Zero(), t.data(), n, delta.data(), xo.data(), nullptr, nullptr);
  CHECKF(r.status == Status::StepTooLong && r.rows > 1 && r.rows < n, "7 ms step: %s after %zu rows",
         status_name(r.status), r.rows);
  CHECKF(r.h_max < 0.007 && r.h_max > 0.004 && r.pole.real() < 0, "the bound where it stopped: %g s", r.h_max);
  CHECKF(r.t_stop == t[r.rows - 1], "t_stop is the last row's time");
  bool finite = true;
  for (std::size_t k = 0; k < 4 * r.rows; ++k) finite = finite && std::isfinite(xo[k]);
  CHECK(finite);
  // the stop lies where the bound falls below the step, which a fine step shows as well
  for (std::size_t k = 0; k < n; ++k) fine_t[k] = 0.001 * double(k);
  r = simulate(m, x0, Pose<>::Zero(), fine_t.data(), n, delta.data(), xo.data(), nullptr, nullptr);
  CHECKF(r.status == Status::Ok && r.rows == n, "1 ms step: %s", status_name(r.status));
  // a step past the bound at the start is refused before the first step, nothing written
  for (std::size_t k = 0; k < n; ++k) fine_t[k] = 0.009 * double(k);
  xo[0] = -7.0;
  r = simulate(m, x0, Pose<>::Zero(), fine_t.data(), n, delta.data(), xo.data(), nullptr, nullptr);
  CHECKF(r.status == Status::StepTooLong && r.rows == 0 && xo[0] == -7.0 && r.h_max < 0.009,
         "9 ms step refused up front: %s rows %zu h_max %g", status_name(r.status), r.rows, r.h_max);

  // the closed loop applies the same check: at the start ...
  static LoopRun<n> lr;
  Controller<> c = idle(p, 1.0, 5.0, 0.007);
  ClosedLoopResult cr = simulate_closed_loop(m, c, x0, 0.007, 1, n, lr.df.data(), xo.data(), lr.xr.data(), lr.dro.data(),
                                             lr.st.data(), lr.dao.data());
  CHECKF(cr.plant_status == Status::StepTooLong && cr.rows > 1 && cr.rows < n && cr.h_max < 0.007,
         "closed loop at 7 ms: %s after %zu rows", status_name(cr.plant_status), cr.rows);
  // ... and a step just past the bound at 1 m/s is refused before the first step
  NonlinearModel<> slow;
  CHECKF(slow.init(p, 1.0) == Status::Ok, "model at 1 m/s");
  StateMatrix<> J;
  InputMatrix<> Jd;
  double h0 = 0;
  CHECK(slow.jacobians(State<>::Zero(), Input<>::Zero(), J, Jd) == Status::Ok && rk4_max_step(J, h0) == Status::Ok);
  Controller<> c1 = idle(p, 1.0, 5.0, 1.01 * h0);
  cr = simulate_closed_loop(slow, c1, State<>::Zero(), 1.01 * h0, 1, n, lr.df.data(), xo.data(), lr.xr.data(), lr.dro.data(),
                            lr.st.data(), lr.dao.data());
  CHECKF(cr.plant_status == Status::StepTooLong && cr.rows == 0 && std::abs(cr.h_max - h0) <= 1e-12 * h0,
         "closed loop, step 1 %% past the bound at the start: %s rows %zu", status_name(cr.plant_status), cr.rows);
  cr = simulate_closed_loop(slow, c1, State<>::Zero(), 0.99 * h0, 1, n, lr.df.data(), xo.data(), lr.xr.data(), lr.dro.data(),
                            lr.st.data(), lr.dao.data());
  CHECKF(cr.plant_status == Status::Ok && cr.rows == n, "closed loop, step 1 %% inside the bound: %s", status_name(cr.plant_status));

  // the exact model of an oversteering car well above its divergence speed (16.6 m/s) spins: the
  // hitch angle stays small while v runs away past RK4's region; it now stops with StepTooLong
  Params<> o = nominal();
  o.Cr = 60000;
  ExactModel<> ex;
  CHECKF(ex.init(o, 2.0 * 16.606) == Status::Ok, "exact model");
  constexpr std::size_t ne = 60000;  // 60 s at 1 ms
  static OpenRun<ne> spin;
  spin.uniform(0.001);
  const double* xe = spin.x.data();
  State<> xs;
  xs << 0.01, 0.01, 0.0, 0.0;
  r = simulate(ex, xs, Pose<>::Zero(), spin.t.data(), ne, spin.delta.data(), spin.x.data(), nullptr, nullptr);
  double theta_max = 0, v_last = 0;
  for (std::size_t k = 0; k < r.rows; ++k) theta_max = std::max(theta_max, std::abs(xe[4 * k + 3]));
  if (r.rows > 0) v_last = xe[4 * (r.rows - 1)];
  CHECKF(r.status == Status::StepTooLong && r.rows < ne && theta_max < 0.5,
         "exact model spinning: %s after %zu rows, |theta| <= %g, v = %g m/s", status_name(r.status), r.rows, theta_max, v_last);
}

// ---- a stop at the hitch-angle limit shows the crossing in the last row ---------------------------
// A trailer with its CG far forward diverges above 16.85 m/s and jackknifes; an RK4 stage passes
// the model's limit inside the last step, which used to end the run one row short of the crossing.
void test_hitch_crossing_row() {
  Params<> p = nominal();
  const double l2 = p.a2 + p.b2;
  p.b2 = 0.97 * l2;
  p.a2 = 0.03 * l2;
  const double u = 1.2 * 16.85;
  ExactModel<> m;
  CHECKF(m.init(p, u) == Status::Ok, "model");
  constexpr std::size_t n = 1500;  // 15 s at 10 ms
  static OpenRun<n> run;
  run.uniform(0.01);
  const auto& t = run.t;
  double* xo = run.x.data();
  State<> x0;
  x0 << 0.01, 0.01, 0.0, 0.01;
  SimResult r = simulate(m, x0, Pose<>::Zero(), t.data(), n, run.delta.data(), xo, nullptr, nullptr);
  const double th = r.rows > 0 ? std::abs(xo[4 * (r.rows - 1) + 3]) : 0.0;
  CHECKF(r.status == Status::HitchAngleLimit && r.crossing_row && r.rows >= 2, "jackknife: %s, crossing row %d",
         status_name(r.status), int(r.crossing_row));
  CHECKF(std::abs(th - kMaxHitchAngle) <= 1e-9, "the last row is at the limit: |theta| = %.12g rad", th);
  CHECKF(r.t_stop > t[r.rows - 2] && r.t_stop < t[r.rows - 2] + 0.01, "t_stop %.6f s inside the last step", r.t_stop);
  // a user limit crossed at a step's end keeps that row, on the grid
  SimOptions<double> opt;
  opt.theta_limit = 0.5;
  r = simulate(m, x0, Pose<>::Zero(), t.data(), n, run.delta.data(), xo, nullptr, nullptr, opt);
  CHECKF(r.status == Status::HitchAngleLimit && !r.crossing_row && std::abs(xo[4 * (r.rows - 1) + 3]) > 0.5 &&
             r.t_stop == t[r.rows - 1],
         "user limit: the crossing row is kept");
  // the closed loop (a controller that commands nothing) ends the same way
  static LoopRun<n> lr;
  Controller<> c = idle(p, 10.0, 30.0, 0.01);
  const ClosedLoopResult cr = simulate_closed_loop(m, c, x0, 0.01, 1, n, lr.df.data(), xo, lr.xr.data(),
                                                   lr.dro.data(), lr.st.data(), lr.dao.data());
  const double thc = cr.rows > 0 ? std::abs(xo[4 * (cr.rows - 1) + 3]) : 0.0;
  CHECKF(cr.plant_status == Status::HitchAngleLimit && cr.crossing_row && std::abs(thc - kMaxHitchAngle) <= 1e-9 &&
             cr.t_stop > 0.01 * double(cr.rows - 2) && cr.t_stop < 0.01 * double(cr.rows - 1),
         "closed loop jackknife: %s, |theta| = %.12g at t_stop %.6f", status_name(cr.plant_status), thc, cr.t_stop);
}

// ---- the loop on measurements ends a jackknife with the same crossing row ----------------------------
// With a controller that commands nothing the plant of the loop on measurements is the true-state
// loop's whatever the sensors and the estimate say, so the two runs must agree bit for bit: the
// rows, the crossing row, t_stop and the applied steer. The filter is a stand-in of 4 states on the
// hitch-angle sensor (the idle controller ignores its estimate). The run does not allocate, and a
// refused run writes nothing.
void test_estimated_loop_crossing_row() {
  Params<> p = nominal();
  const double l2 = p.a2 + p.b2;
  p.b2 = 0.97 * l2;
  p.a2 = 0.03 * l2;
  const double u = 1.2 * 16.85, dt = 0.01;
  ExactModel<> m;
  CHECKF(m.init(p, u) == Status::Ok, "model");
  SensorConfig<> cfg = SensorConfig<>::defaults();
  cfg.Ts = dt;
  for (SensorSpec<>& sp : cfg.spec) sp.rate = 1.0 / dt;
  cfg.spec[static_cast<int>(SensorChannel::HitchAngle)].enabled = true;
  static Sensors<> sens;
  CHECKF(sens.init(cfg) == Status::Ok, "sensors");
  static EstimatorPoint<> pts[2];
  for (int i = 0; i < 2; ++i) {
    pts[i].u = i == 0 ? 10.0 : 30.0;
    pts[i].Ad.topLeftCorner<4, 4>().setIdentity();
    pts[i].C(0, 3) = 1.0;
    pts[i].K[1](3, 0) = 0.5;
    pts[i].Sinv[1](0, 0) = 1.0;
  }
  static Estimator<> est;
  CHECKF(est.init(pts, 2, 4, 1) == Status::Ok, "estimator");
  const int meas[1] = {static_cast<int>(SensorChannel::HitchAngle)};
  State<> x0;
  x0 << 0.01, 0.01, 0.0, 0.01;
  constexpr std::size_t n = 1500;  // 15 s at 10 ms
  static LoopRun<n> tr, er;
  static std::array<double, 4 * n> xt{}, xe{}, xh{};
  static std::array<double, kNumSensors * n> y{};
  static std::array<std::uint32_t, n> valid{};
  static std::array<std::int32_t, n> est_st{};
  Controller<> c = idle(p, 10.0, 30.0, dt);
  const ClosedLoopResult rt = simulate_closed_loop(m, c, x0, dt, 1, n, tr.df.data(), xt.data(), tr.xr.data(),
                                                   tr.dro.data(), tr.st.data(), tr.dao.data());
  CHECKF(rt.plant_status == Status::HitchAngleLimit && rt.crossing_row, "true-state loop: %s, crossing row %d",
         status_name(rt.plant_status), int(rt.crossing_row));
  c = idle(p, 10.0, 30.0, dt);
  const long before = hdtest::allocations().load();
  Eigen::internal::set_is_malloc_allowed(false);
  const ClosedLoopResult re = simulate_closed_loop_estimated(m, c, sens, est, meas, x0, dt, 1, n, er.df.data(), xe.data(),
                                                             xh.data(), y.data(), valid.data(), er.dro.data(),
                                                             er.st.data(), est_st.data(), er.dao.data());
  Eigen::internal::set_is_malloc_allowed(true);
  const long after = hdtest::allocations().load();
  CHECKF(after == before, "operator new called %ld times in the loop on measurements", after - before);
  CHECKF(re.plant_status == Status::HitchAngleLimit && re.crossing_row && re.rows == rt.rows && re.t_stop == rt.t_stop,
         "loop on measurements: %s, crossing row %d, %zu rows (true-state loop %zu), t_stop %.9f s (%.9f s)",
         status_name(re.plant_status), int(re.crossing_row), re.rows, rt.rows, re.t_stop, rt.t_stop);
  bool same = re.rows == rt.rows;
  for (std::size_t k = 0; same && k < re.rows; ++k) {
    same = er.dao[k] == tr.dao[k];
    for (std::size_t j = 0; j < 4; ++j) same = same && xe[4 * k + j] == xt[4 * k + j];
  }
  CHECKF(same, "the loop on measurements has the true-state loop's rows and applied steer");
  const double th = re.rows > 0 ? std::abs(xe[4 * (re.rows - 1) + 3]) : 0.0;
  CHECKF(std::abs(th - kMaxHitchAngle) <= 1e-9 && re.t_stop > dt * double(re.rows - 2) && re.t_stop < dt * double(re.rows - 1),
         "the crossing row is at the limit inside the last step: |theta| = %.12g rad at %.6f s", th, re.t_stop);
  // a refused run writes nothing
  xe.fill(-7.0);
  ClosedLoopOptions<> bad;
  bad.theta_limit = -1.0;
  const ClosedLoopResult rb = simulate_closed_loop_estimated(m, c, sens, est, meas, x0, dt, 1, n, er.df.data(), xe.data(),
                                                             xh.data(), y.data(), valid.data(), er.dro.data(),
                                                             er.st.data(), est_st.data(), er.dao.data(), bad);
  bool untouched = true;
  for (double v : xe) untouched = untouched && v == -7.0;
  CHECKF(rb.plant_status == Status::InvalidArgument && rb.rows == 0 && untouched, "refused run: %s, %zu rows",
         status_name(rb.plant_status), rb.rows);
}

}  // namespace

int main(int argc, char** argv) {
  const hdtest::Args args = hdtest::parse(argc, argv);
  std::printf("test_closed_loop: seed %u, count %d\n", args.seed, args.count);
  test_lag_step_response();
  test_limits();
  test_latency();
  test_no_allocation();
  test_step_checked_along_the_run();
  test_hitch_crossing_row();
  test_estimated_loop_crossing_row();
  return hdtest::finish("test_closed_loop");
}
