// bench_core: timings of the real-time C++ kernels of hitchdyn, with a small harness of its own.
//
// Each kernel is run in batches of calls (a batch lasts about 20 us, well above the resolution and
// the cost of std::chrono::steady_clock); for each kernel the output gives the overall mean per
// call, the median and the 99th percentile of the batch means, and the worst batch mean. Inputs
// and outputs go through an empty asm statement with a memory clobber (escape()), so the compiler
// can neither hoist the work out of the loop nor drop it.
//
// It also counts the arithmetic of each kernel by running it once with a counting scalar
// (op_count.hpp), measures the core clock with a chain of dependent integer multiplies (and the
// time-stamp counter's rate, for comparison), and prints the sizes of the real-time objects.
// Output lines start with a keyword (CLOCK, TSC, BENCH, COUNT, SIZEOF, NOTE) followed by
// whitespace-separated fields, so bench/run_all.py can parse them.
//
// Usage: bench_core [--quick] [--only GROUP,...]
//   --quick  fewer batches, for a smoke test
//   --only   run these groups only (libm, models, steps, simulate, batch, sweeps, rest, casadi)
#include "op_count.hpp"  // first: before any Eigen header

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#if defined(__x86_64__)
#include <x86intrin.h>
#endif

#include "hitchdyn/batch.hpp"
#include "hitchdyn/equilibrium.hpp"
#include "hitchdyn/integrate.hpp"
#include "hitchdyn/modal.hpp"
#include "hitchdyn/models.hpp"
#include "hitchdyn/params.hpp"
#include "hitchdyn/sweep.hpp"
#include "hitchdyn/sweep_poles.hpp"
#if __has_include("hitchdyn/riccati.hpp")
#include "hitchdyn/riccati.hpp"
#define HDBENCH_HAS_RICCATI 1
#endif
#ifdef HDBENCH_CASADI
#include "hd_casadi_o2.h"  // generated at build time by bench/casadi_model.py
#include "hd_casadi_o3.h"
#endif
#include "hitchdyn/estimator.hpp"
#if __has_include("hitchdyn/controller.hpp")
#include "hitchdyn/controller.hpp"
#define HDBENCH_HAS_CONTROLLER 1
#endif

namespace {

using Clock = std::chrono::steady_clock;
using namespace hitchdyn;
using hdbench::Counted;

// ---------------------------------------------------------------------------------------------
// escape: the object's address leaves through an asm statement that may read and write all memory.
template <class T>
inline void escape(T& v) noexcept {
  asm volatile("" : : "g"(&v) : "memory");
}
inline void clobber() noexcept { asm volatile("" : : : "memory"); }

struct Stats {
  double mean{0}, median{0}, p99{0}, worst{0};
  long per_batch{0};
  long batches{0};
};

bool g_quick = false;
std::string g_only;  // comma-separated groups to run; empty: all

bool group_on(const char* g) {
  if (g_only.empty()) return true;
  const std::string list = "," + g_only + ",";
  return list.find("," + std::string(g) + ",") != std::string::npos;
}

/// Batch size for f: doubled until one batch lasts target_ns.
template <class F>
long calibrate(F& f, double target_ns) {
  for (int i = 0; i < 3; ++i) f();
  long n = 1;
  for (;;) {
    const auto t0 = Clock::now();
    for (long i = 0; i < n; ++i) f();
    const double dt = std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
    if (dt >= target_ns || n >= (1L << 24)) return n;
    n *= 2;
  }
}

Stats summarize(std::vector<double>& means, double total_ns, long n) {
  Stats s;
  s.per_batch = n;
  s.batches = long(means.size());
  s.mean = total_ns / double(n * s.batches);
  std::sort(means.begin(), means.end());
  auto q = [&](double f) { return means[std::min(means.size() - 1, std::size_t(f * double(means.size() - 1) + 0.5))]; };
  s.median = q(0.5);
  s.p99 = q(0.99);
  s.worst = means.back();
  return s;
}

/// Time f() in batches: calibrate the batch size to ~target_ns, then run batches until
/// max_batches or budget_s seconds.
template <class F>
Stats measure(F&& f, double target_ns = 20000.0, long max_batches = 3000, double budget_s = 0.35) {
  if (g_quick) {
    max_batches = std::min<long>(max_batches, 50);
    budget_s = 0.03;
  }
  const long n = calibrate(f, target_ns);
  std::vector<double> means;
  means.reserve(static_cast<std::size_t>(max_batches));
  double total_ns = 0;
  const auto start = Clock::now();
  for (long b = 0; b < max_batches; ++b) {
    const auto t0 = Clock::now();
    for (long i = 0; i < n; ++i) f();
    const double dt = std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
    total_ns += dt;
    means.push_back(dt / double(n));
    if (std::chrono::duration<double>(Clock::now() - start).count() > budget_s && b >= 9) break;
  }
  return summarize(means, total_ns, n);
}

/// Two kernels timed interleaved, A B A B ... batch by batch (each with its own batch size), so a
/// change of load or clock during the run falls on both alike. Returns {A, B}.
template <class FA, class FB>
std::pair<Stats, Stats> measure_pair(FA&& fa, FB&& fb, double target_ns = 20000.0, long max_batches = 3000,
                                     double budget_s = 0.7) {
  if (g_quick) {
    max_batches = std::min<long>(max_batches, 50);
    budget_s = 0.06;
  }
  const long na = calibrate(fa, target_ns), nb = calibrate(fb, target_ns);
  std::vector<double> ma, mb;
  ma.reserve(static_cast<std::size_t>(max_batches));
  mb.reserve(static_cast<std::size_t>(max_batches));
  double ta = 0, tb = 0;
  const auto start = Clock::now();
  for (long b = 0; b < max_batches; ++b) {
    auto t0 = Clock::now();
    for (long i = 0; i < na; ++i) fa();
    double dt = std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
    ta += dt;
    ma.push_back(dt / double(na));
    t0 = Clock::now();
    for (long i = 0; i < nb; ++i) fb();
    dt = std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
    tb += dt;
    mb.push_back(dt / double(nb));
    if (std::chrono::duration<double>(Clock::now() - start).count() > budget_s && b >= 9) break;
  }
  return {summarize(ma, ta, na), summarize(mb, tb, nb)};
}

void report(const char* name, const Stats& s) {
  std::printf("BENCH  %-28s mean %11.1f ns  median %11.1f  p99 %11.1f  worst %11.1f  (%ld calls x %ld batches)\n", name,
              s.mean, s.median, s.p99, s.worst, s.per_batch, s.batches);
  std::fflush(stdout);
}

void count_report(const char* name, const hdbench::OpCount& c) {
  std::printf("COUNT  %-28s flops %8lld  add %7lld  mul %7lld  div %6lld  sqrt %4lld  trig %5lld  atan2 %5lld  other %4lld\n",
              name, (long long)c.flops(), (long long)c.add, (long long)c.mul, (long long)c.div, (long long)c.sqrt,
              (long long)c.trig, (long long)c.atan2, (long long)c.other);
}

/// Core clock [GHz] from a chain of dependent integer multiplies (`imul`, latency 3 cycles on every
/// x86-64 core since the Pentium Pro; the chain cannot be folded at rename the way a chain of
/// `add $1` can be on some cores, which then reports several times the true clock). The fastest
/// of many short runs (~1 ms each, 0.2 s in all): on a shared machine a run that another process
/// preempts or shares reads low, the fastest is one that had the core to itself.
double measure_ghz() {
#if defined(__x86_64__)
  const long n = 250'000;
  const int reps = 200;
  double best = 0;
  for (int rep = 0; rep < reps; ++rep) {
    long a = 1, m = 3;
    escape(m);
    const auto t0 = Clock::now();
    for (long i = 0; i < n; ++i)
      asm volatile("imul %1, %0\n\timul %1, %0\n\timul %1, %0\n\timul %1, %0" : "+r"(a) : "r"(m));
    const double ns = std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
    escape(a);
    best = std::max(best, 4.0 * 3.0 * double(n) / ns);
  }
  return best;
#else
  return 0.0;
#endif
}

/// The time-stamp counter's rate [GHz] (rdtsc over ~50 ms of steady_clock): in a virtual machine
/// this is the nominal rate the host advertises, not the core clock, so only a cross-check.
double measure_tsc_ghz() {
#if defined(__x86_64__)
  const auto t0 = Clock::now();
  const unsigned long long c0 = __rdtsc();
  while (std::chrono::duration<double>(Clock::now() - t0).count() < (g_quick ? 0.01 : 0.05)) {
  }
  const unsigned long long c1 = __rdtsc();
  const double ns = std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
  return double(c1 - c0) / ns;
#else
  return 0.0;
#endif
}


constexpr double kU = 25.0;    // forward speed of every benchmark [m/s] (90 km/h)
constexpr double kDt = 1e-3;   // RK4 step [s]
constexpr std::size_t kSimN = 10001;  // 10 s at 1 ms

// ---------------------------------------------------------------------------------------------
// The estimator's update on the case of its speed target: 4 model states + 2 bias states, three
// measurements (yaw rate, lateral acceleration, hitch angle), all three valid every tick. The
// matrices are synthetic but of that shape (a stable Ad near identity, a steady gain and an inverse
// innovation covariance per subset); the update's work does not depend on their values, since its
// matrices have the fixed size kMaxEstimatorStates x kMaxEstimatorMeasurements whatever n and m.
// Two design points, so each update also interpolates between them.
template <typename T>
void estimator_case(EstimatorPoint<T> (&pts)[2]) {
  constexpr int n = 6, m = 3;
  for (int i = 0; i < 2; ++i) {
    EstimatorPoint<T>& q = pts[i];
    q = EstimatorPoint<T>();
    q.u = T(20.0 + 10.0 * i);
    for (int r = 0; r < n; ++r) {
      q.Ad(r, r) = T(0.995);
      if (r + 1 < n) q.Ad(r, r + 1) = T(0.001 * (r + 1));
      q.Bd(r, 0) = T(0.002);
      q.Bd(r, 1) = T(0.001);
    }
    for (int j = 0; j < m; ++j) {
      for (int c = 0; c < n; ++c) q.C(j, c) = T(((j + c) % 3) == 0 ? 1.0 : 0.1);
      q.S_diag[j] = T(1);
    }
    for (int sub = 1; sub < (1 << m); ++sub)
      for (int j = 0; j < m; ++j) {
        if (!((sub >> j) & 1)) continue;
        for (int r = 0; r < n; ++r) q.K[sub](r, j) = T(0.01 * (1 + r + j));
        q.Sinv[sub](j, j) = T(1);
      }
  }
}

// ---------------------------------------------------------------------------------------------
// Operation counts, one pass with T = Counted (built only into bench_count: the counting
// instantiations are expensive to compile).
#ifdef HDBENCH_COUNT
template <class Model>
void count_model(const char* tag, const Params<double>& pd) {
  Model m;
  if (m.init(pd.cast<Counted>(), Counted(kU)) != Status::Ok) { std::printf("NOTE   count %s: init failed\n", tag); return; }
  State<Counted> x(Counted(0.1), Counted(0.05), Counted(-0.02), Counted(0.03));
  Input<Counted> d(Counted(0.02), Counted(0.0), Counted(0.0));
  State<Counted> xd;
  StateMatrix<Counted> Jx;
  InputMatrix<Counted> Jd;
  std::string n;
  hdbench::reset_ops();
  if (m.derivatives(x, d, xd) != Status::Ok) std::printf("NOTE   count failed\n");
  count_report((n = std::string(tag) + "_derivatives").c_str(), hdbench::ops());
  hdbench::reset_ops();
  if (rk4_step(m, x, d, Counted(kDt), xd) != Status::Ok) std::printf("NOTE   count failed\n");
  count_report((n = std::string(tag) + "_rk4_step").c_str(), hdbench::ops());
  hdbench::reset_ops();
  if (m.jacobians(x, d, Jx, Jd) != Status::Ok) std::printf("NOTE   count failed\n");
  count_report((n = std::string(tag) + "_jacobians").c_str(), hdbench::ops());
}

template <class Model>
void count_simulate(const char* tag, const Params<double>& pd, bool with_forces) {
  Model m;
  if (m.init(pd.cast<Counted>(), Counted(kU)) != Status::Ok) return;
  std::vector<Counted> t(kSimN), delta(3 * kSimN), xo(4 * kSimN), po(3 * kSimN), fo(9 * kSimN);
  for (std::size_t k = 0; k < kSimN; ++k) {
    t[k] = Counted(double(k) * kDt);
    delta[3 * k] = Counted(k * kDt >= 1.0 ? 0.02 : 0.0);
  }
  hdbench::reset_ops();
  const SimResult r = simulate(m, State<Counted>::Zero(), Pose<Counted>::Zero(), t.data(), kSimN, delta.data(), xo.data(),
                               po.data(), with_forces ? fo.data() : nullptr);
  if (r.status != Status::Ok) std::printf("NOTE   count simulate %s: status %d\n", tag, int(r.status));
  count_report(tag, hdbench::ops());
}

void counts(const Params<double>& p) {
  count_model<LinearModel<Counted>>("linear", p);
  count_model<NonlinearModel<Counted>>("nonlinear", p);
  count_model<ExactModel<Counted>>("exact", p);
  count_simulate<NonlinearModel<Counted>>("simulate_nonlinear_10s", p, true);
  count_simulate<NonlinearModel<Counted>>("simulate_nonlinear_10s_xonly", p, false);
  count_simulate<LinearModel<Counted>>("simulate_linear_10s", p, true);
  count_simulate<ExactModel<Counted>>("simulate_exact_10s", p, true);
  {
    NonlinearModel<Counted> m;
    if (m.init(p.cast<Counted>(), Counted(kU)) == Status::Ok) {
      State<Counted> xe;
      hdbench::reset_ops();
      const Status s = equilibrium(m, Input<Counted>(Counted(0.02), Counted(0), Counted(0)), xe);
      if (s != Status::Ok) std::printf("NOTE   count equilibrium: status %d\n", int(s));
      count_report("equilibrium_nonlinear", hdbench::ops());
    }
  }
  {
    static EstimatorPoint<Counted> pts[2];
    estimator_case(pts);
    static Estimator<Counted> e;
    if (e.init(pts, 2, 6, 3) == Status::Ok) {
      const Counted y[3] = {Counted(0.01), Counted(0.02), Counted(0.005)}, d[2] = {Counted(0.02), Counted(0.0)};
      Counted xh[kMaxEstimatorStates];
      if (e.update(y, 7u, d, Counted(kU), xh) != Status::Ok) std::printf("NOTE   count estimator: first update\n");
      hdbench::reset_ops();  // the second update: predict and correct (the first only corrects)
      if (e.update(y, 7u, d, Counted(kU), xh) != Status::Ok) std::printf("NOTE   count estimator: update\n");
      count_report("estimator_update_6x3", hdbench::ops());
    }
  }
}
#endif  // HDBENCH_COUNT

#ifndef HDBENCH_COUNT
// ---------------------------------------------------------------------------------------------
template <class Model>
void bench_model(const char* tag, const Params<double>& p) {
  using T = typename Model::Scalar;
  Model m;
  if (m.init(p.template cast<T>(), T(kU)) != Status::Ok) { std::printf("NOTE   %s init failed\n", tag); return; }
  State<T> x(T(0.1), T(0.05), T(-0.02), T(0.03));
  const Input<T> d(T(0.02), T(0), T(0));
  State<T> xd;
  std::string n;
  {
    Input<T> dd = d;
    report((n = std::string(tag) + "_derivatives").c_str(), measure([&] {
             escape(x);
             escape(dd);
             const Status s = m.derivatives(x, dd, xd);
             escape(xd);
             (void)s;
           }));
  }
  {
    // one RK4 step, chained as in a real-time loop (the next step starts from this one's result)
    State<T> xs = x;
    Input<T> dd = d;
    report((n = std::string(tag) + "_rk4_step").c_str(), measure([&] {
             escape(dd);
             State<T> xn;
             if (rk4_step(m, xs, dd, T(kDt), xn) == Status::Ok) xs = xn;
             escape(xs);
           }));
  }
  {
    StateMatrix<T> Jx;
    InputMatrix<T> Jd;
    Input<T> dd = d;
    report((n = std::string(tag) + "_jacobians").c_str(), measure([&] {
             escape(x);
             escape(dd);
             const Status s = m.jacobians(x, dd, Jx, Jd);
             escape(Jx);
             escape(Jd);
             (void)s;
           }));
  }
}

/// The generic RK4 step on a model (derivatives() only), to time the nonlinear model's own step
/// against it.
template <class M>
struct GenericStepOnly {
  using Scalar = typename M::Scalar;
  using StateVector = typename M::StateVector;
  using InputVector = typename M::InputVector;
  const M* m;
  Status derivatives(const StateVector& x, const InputVector& d, StateVector& xd) const noexcept {
    return m->derivatives(x, d, xd);
  }
};

/// One model's step against another step function, both chained from the same state, timed
/// interleaved; prints BENCH <name_a> and BENCH <name_b>.
template <class Model, class FA, class FB>
void step_pair(const Model& m, const char* name_a, FA&& fa, const char* name_b, FB&& fb) {
  using T = typename Model::Scalar;
  const Input<T> d(T(0.02), T(0), T(0));
  State<T> xa(T(0.1), T(0.05), T(-0.02), T(0.03)), xb = xa;
  const auto r = measure_pair(
      [&] {
        Input<T> dd = d;
        escape(dd);
        State<T> xn;
        if (fa(xa, dd, xn) == Status::Ok) xa = xn;
        escape(xa);
      },
      [&] {
        Input<T> dd = d;
        escape(dd);
        State<T> xn;
        if (fb(xb, dd, xn) == Status::Ok) xb = xn;
        escape(xb);
      });
  report(name_a, r.first);
  report(name_b, r.second);
}

/// The models' own RK4 steps (scalar stage updates, each stage's angle first; the nonlinear model's
/// stage angles by the angle-addition formula) against the same layout with libm's sin and cos at
/// every stage (rk4_libm) and against the generic step on the same model, chained, each pair timed
/// interleaved.
void bench_step_layout(const Params<double>& p) {
  NonlinearModel<double> m;
  if (m.init(p, kU) != Status::Ok) return;
  const GenericStepOnly<NonlinearModel<double>> g{&m};
  using S = State<double>;
  using I = Input<double>;
  auto own = [&](const S& x, const I& d, S& xn) { return rk4_step(m, x, d, kDt, xn); };
  step_pair(m, "nonlinear_rk4_step_own", own, "nonlinear_rk4_step_libm",
            [&](const S& x, const I& d, S& xn) { return m.rk4_libm(x, d, kDt, xn); });
  step_pair(m, "nonlinear_rk4_step_own2", own, "nonlinear_rk4_step_generic",
            [&](const S& x, const I& d, S& xn) { return rk4_step(g, x, d, kDt, xn); });
  ExactModel<double> e;
  if (e.init(p, kU) != Status::Ok) return;
  const GenericStepOnly<ExactModel<double>> ge{&e};
  step_pair(e, "exact_rk4_step_own", [&](const S& x, const I& d, S& xn) { return rk4_step(e, x, d, kDt, xn); },
            "exact_rk4_step_generic", [&](const S& x, const I& d, S& xn) { return rk4_step(ge, x, d, kDt, xn); });
}

template <class Model>
void bench_simulate(const char* tag, const Params<double>& p, bool pose_forces) {
  Model m;
  if (m.init(p, kU) != Status::Ok) return;
  std::vector<double> t(kSimN), delta(3 * kSimN, 0.0), xo(4 * kSimN), po(3 * kSimN), fo(9 * kSimN);
  for (std::size_t k = 0; k < kSimN; ++k) {
    t[k] = double(k) * kDt;
    delta[3 * k] = k * kDt >= 1.0 ? 0.02 : 0.0;  // a 0.02 rad front-steer step at 1 s
  }
  report(tag, measure(
                  [&] {
                    clobber();
                    const SimResult r = simulate(m, State<double>::Zero(), Pose<double>::Zero(), t.data(), kSimN, delta.data(),
                                                 xo.data(), pose_forces ? po.data() : nullptr,
                                                 pose_forces ? fo.data() : nullptr);
                    escape(r);
                    clobber();
                  },
                  1.0, 400, 1.5));
}

// The batched RK4 step (batch.hpp) of N lanes at once, each path this CPU runs: ns per
// trajectory-step (one step of one lane), steps chained as in a run. The lanes carry different
// parameter sets (the nominal one with each lane's trailer mass and speed changed).
void bench_batch(const Params<double>& p) {
  const char* names[] = {"auto", "portable", "avx2", "avx512"};
  for (BatchPath path : {BatchPath::Portable, BatchPath::Avx2, BatchPath::Avx512}) {
    if (!batch_path_available(path)) {
      std::printf("NOTE   batch path %s not available on this CPU\n", names[int(path)]);
      continue;
    }
    for (std::size_t n : {std::size_t(1), std::size_t(8), std::size_t(64), std::size_t(256)}) {
      NonlinearBatch b;
      if (b.resize(n) != Status::Ok) return;
      for (std::size_t i = 0; i < n; ++i) {
        Params<double> q = p;
        q.m2 *= 0.8 + 0.4 * double(i % 17) / 16.0;
        NonlinearModel<double> m;
        if (m.init(q, kU * (0.8 + 0.4 * double(i % 5) / 4.0)) != Status::Ok) return;
        (void)b.set_model(i, m);
        (void)b.set_state(i, State<double>(0.1, 0.05, -0.02, 0.03));
        (void)b.set_input(i, Input<double>(0.02, 0.0, 0.0));
      }
      std::vector<Status> st(n);
      Stats s = measure([&] {
        clobber();
        (void)b.step(kDt, st.data(), path);
        clobber();
      });
      const double k = double(n);
      s.mean /= k; s.median /= k; s.p99 /= k; s.worst /= k;
      const std::string name = std::string("batch_rk4_") + names[int(path)] + "_n" + std::to_string(n);
      report(name.c_str(), s);
    }
  }
}

// Whole sweeps, timed as one call each (3 runs: mean, median = the middle one, worst): the
// eigenvalues-only sweep of 100 000 speeds on 1 and 2 threads, the full modal sweep beside it, and
// a critical-speed map (grid of m2 x b2/l2, the critical speed by the Hurwitz test at every node)
// on 1 and 2 threads beside stability_limit() with its eigenvalues, reported per node (the
// 10^6-node map is that times 10^6).
void bench_sweeps(const Params<double>& p) {
  auto runs = [](auto&& f) {
    double t[3];
    for (double& x : t) {
      const auto t0 = Clock::now();
      f();
      x = std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
    }
    std::sort(t, t + 3);
    Stats s;
    s.mean = (t[0] + t[1] + t[2]) / 3;
    s.median = t[1];
    s.p99 = s.worst = t[2];
    s.per_batch = 1;
    s.batches = 3;
    return s;
  };
  const int n = g_quick ? 10000 : 100000;
  std::vector<double> vals(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) vals[std::size_t(i)] = 1.0 + 59.0 * i / (n - 1);
  std::vector<Status> st(vals.size());
  const Variable var{Field::u, Scaling::None};
  {
    std::vector<Poles<4>> out(vals.size());
    for (int threads : {1, 2}) {
      const std::string name = "pole_sweep_" + std::to_string(n) + "_t" + std::to_string(threads);
      report(name.c_str(), runs([&] { pole_sweep<4>(p, kU, var, vals.data(), n, out.data(), st.data(), threads); }));
    }
  }
  {
    std::vector<Modal<4>> out(vals.size());
    const std::string name = "modal_sweep_" + std::to_string(n) + "_t1";
    report(name.c_str(), runs([&] { modal_sweep<4>(p, kU, var, vals.data(), n, out.data(), st.data(), false); }));
  }
  {
    // the map of 100 x 100 nodes (10^4; 20 x 20 quick), on 1 and 2 threads, by the Hurwitz test
    // (abscissa_grid); and, for comparison, stability_limit() itself (the eigenvalue test at every
    // speed) on a 6 x 6 grid of the same ranges
    const int n1 = g_quick ? 20 : 100, n2 = g_quick ? 20 : 100;
    std::vector<double> m2(static_cast<std::size_t>(n1)), fr(static_cast<std::size_t>(n2));
    for (int i = 0; i < n1; ++i) m2[std::size_t(i)] = 500.0 + 2500.0 * i / (n1 - 1);
    for (int j = 0; j < n2; ++j) fr[std::size_t(j)] = 0.0 + 0.25 * j / (n2 - 1);
    std::vector<double> ab(static_cast<std::size_t>(n1 * n2)), cr(ab.size());
    std::vector<Status> gs(ab.size());
    const double k = double(n1 * n2);
    for (int threads : {1, 2}) {
      Stats s = runs([&] {
        abscissa_grid(p, kU, Variable{Field::m2, Scaling::InertiaWithMass}, m2.data(), n1,
                      Variable{Field::b2, Scaling::CgFraction}, fr.data(), n2, ab.data(), cr.data(), 70.0, gs.data(),
                      threads);
      });
      s.mean /= k; s.median /= k; s.p99 /= k; s.worst /= k;
      report(("critical_map_per_node_t" + std::to_string(threads)).c_str(), s);
    }
    int found = 0;
    for (double c : cr) found += std::isfinite(c) ? 1 : 0;
    std::printf("NOTE   critical map: %d of %d nodes unstable below 70 m/s\n", found, n1 * n2);
    const int e1 = 6, e2 = 6;
    Stats s = runs([&] {
      for (int i = 0; i < e1; ++i)
        for (int j = 0; j < e2; ++j) {
          Params<double> q = p;
          double u = kU;
          (void)apply(Variable{Field::m2, Scaling::InertiaWithMass}, 500.0 + 2500.0 * i / (e1 - 1), q, u);
          (void)apply(Variable{Field::b2, Scaling::CgFraction}, 0.25 * j / (e2 - 1), q, u);
          StabilityLimit lim;
          Status st = stability_limit(q, 70.0, lim);
          escape(st);
          escape(lim);
        }
    });
    const double ke = double(e1 * e2);
    s.mean /= ke; s.median /= ke; s.p99 /= ke; s.worst /= ke;
    report("stability_limit_eigenvalues_per_node_t1", s);
  }
}

void bench_rest(const Params<double>& p) {
  // equilibrium (steady turn at 0.02 rad front steer)
  {
    NonlinearModel<double> m;
    if (m.init(p, kU) == Status::Ok) {
      Input<double> d(0.02, 0, 0);
      State<double> xe;
      report("equilibrium_nonlinear", measure([&] {
               escape(d);
               const Status s = equilibrium(m, d, xe);
               escape(xe);
               (void)s;
             }));
    }
    ExactModel<double> me;
    if (me.init(p, kU) == Status::Ok) {
      Input<double> d(0.02, 0, 0);
      State<double> xe;
      report("equilibrium_exact", measure([&] {
               escape(d);
               const Status s = equilibrium(me, d, xe);
               escape(xe);
               (void)s;
             }));
    }
  }
  // 4x4 eigen-decomposition of A of eq. (3)
  StateMatrix<double> A;
  InputMatrix<double> B;
  if (linear_model(p, kU, A, B) != Status::Ok) return;
  {
    Eigen::EigenSolver<Eigen::Matrix4d> es;
    Eigen::Matrix4d Ain = A;
    report("eigen4x4_values", measure([&] {
             escape(Ain);
             es.compute(Ain, false);
             escape(es);
           }));
    report("eigen4x4_vectors", measure([&] {
             escape(Ain);
             es.compute(Ain, true);
             escape(es);
           }));
    Modal<4> mo;
    report("modal4_hitchdyn", measure([&] {
             escape(Ain);
             const Status s = modal(Ain, mo);
             escape(mo);
             (void)s;
           }));
  }
  // batch modal sweep over speed, per point
  {
    const int n = 1000;
    std::vector<double> vals(n);
    for (int i = 0; i < n; ++i) vals[std::size_t(i)] = 1.0 + 49.0 * i / (n - 1);
    std::vector<Modal<4>> out(n);
    std::vector<Status> st(n);
    Variable var{Field::u, Scaling::None};
    Stats s = measure(
        [&] {
          clobber();
          modal_sweep<4>(p, kU, var, vals.data(), n, out.data(), st.data(), true);
          clobber();
        },
        1.0, 200, 1.0);
    s.mean /= n; s.median /= n; s.p99 /= n; s.worst /= n;
    report("modal_sweep_per_point", s);
  }
#ifdef HDBENCH_HAS_RICCATI
  // The 6-state design: the car-trailer model (3) augmented with a 2-state reference vehicle
  // (the bicycle model (4)), rear steer as the only input.
  {
    Eigen::Matrix2d Ab, Bb;
    if (bicycle_model(p, kU, Ab, Bb) == Status::Ok) {
      Eigen::Matrix<double, 6, 6> A6 = Eigen::Matrix<double, 6, 6>::Zero(), Q6 = Eigen::Matrix<double, 6, 6>::Identity();
      Eigen::Matrix<double, 6, 1> B6 = Eigen::Matrix<double, 6, 1>::Zero();
      A6.topLeftCorner<4, 4>() = A;
      A6.bottomRightCorner<2, 2>() = Ab;
      B6.head<4>() = B.col(kDeltaR);
      Eigen::Matrix<double, 1, 1> R1;
      R1(0, 0) = 1.0;
      Q6(3, 3) = 10.0;
      CareSolver<double, 6, 1> solver;
      Eigen::Matrix<double, 6, 6> X;
      Eigen::Matrix<double, 1, 6> K;
      RiccatiInfo info;
      const Status s0 = solver.solve(A6, B6, Q6, R1, X, K, &info);
      std::printf("NOTE   care6 status %d iterations %d refinements %d residual %.2e\n", int(s0), info.iterations,
                  info.refinements, info.residual);
      if (s0 == Status::Ok) {
        report("care_6state", measure(
                                  [&] {
                                    escape(A6);
                                    const Status s = solver.solve(A6, B6, Q6, R1, X, K);
                                    escape(X);
                                    escape(K);
                                    (void)s;
                                  },
                                  20000.0, 1000, 0.8));
        // lower bound of its arithmetic: one 12x12 LU-based inversion (2 n^3 flops) per sign iteration
        const long lu = 2L * 12 * 12 * 12;
        std::printf("COUNT  %-28s flops %8ld  (estimate: %d sign iterations x 2(2n)^3, refinements not counted)\n",
                    "care_6state", lu * info.iterations, info.iterations);
      }
    }
  }
#else
  std::printf("NOTE   riccati.hpp not present: Riccati not benchmarked\n");
#endif
  {
    static EstimatorPoint<double> pts[2];
    estimator_case(pts);
    static Estimator<double> e;
    if (e.init(pts, 2, 6, 3) == Status::Ok) {
      double y[3] = {0.01, 0.02, 0.005}, d[2] = {0.02, 0.0}, u = kU;
      double xh[kMaxEstimatorStates];
      report("estimator_update_6x3", measure([&] {
               escape(y);
               escape(d);
               escape(u);
               const Status s = e.update(y, 7u, d, u, xh);
               escape(xh);
               (void)s;
             }));
    }
    std::printf("SIZEOF %-28s %zu\n", "Estimator<double>", sizeof(Estimator<double>));
  }
#ifdef HDBENCH_HAS_CONTROLLER
  {
    GainPoint<double> sched[8];
    for (int i = 0; i < 8; ++i) {
      sched[i].u = 5.0 + 5.0 * i;
      sched[i].Kx << 0.01, 0.2, 0.3, 0.5;
      sched[i].Kref << 0.01, 0.1;
      sched[i].Kff = -0.1 * i / 8.0;
    }
    Controller<double> c;
    ControllerLimits<double> lim;
    if (c.init(p, sched, 8, lim) == Status::Ok) {
      State<double> x(0.01, 0.02, -0.01, 0.005);
      double df = 0.02, u = kU, dr = 0;
      report("controller_tick", measure([&] {
               escape(x);
               escape(df);
               escape(u);
               const Status s = c.tick(x, df, u, dr);
               escape(dr);
               (void)s;
             }));
      // worst case: the speed changes every tick, so the reference is re-discretized each time
      long k = 0;
      report("controller_tick_new_speed", measure([&] {
               escape(x);
               u = kU + 1e-6 * double(k++ & 1023);
               escape(u);
               const Status s = c.tick(x, df, u, dr);
               escape(dr);
               (void)s;
             }));
      // the work of a new speed alone: the reference vehicle formed (eq. 5), then discretized by
      // c2d_2x1 (its closed form) and by the Taylor path it replaced, timed interleaved
      long k2 = 0;
      auto disc = [&](bool closed) {
        double us = kU + 1e-6 * double(k2++ & 1023);
        escape(us);
        Eigen::Matrix2d Ar, Ad;
        Eigen::Vector2d Br, Bd;
        Status s = detail::reference_vehicle_validated(p, us, Ar, Br);
        s = closed ? c2d_2x1<double>(Ar, Br, lim.Ts, Ad, Bd) : detail::c2d_2x1_taylor<double>(Ar, Br, lim.Ts, Ad, Bd);
        escape(Ad);
        escape(Bd);
        (void)s;
      };
      const auto pr = measure_pair([&] { disc(true); }, [&] { disc(false); });
      report("reference_c2d_closed_form", pr.first);
      report("reference_c2d_taylor_path", pr.second);
      report("reference_vehicle_formed", measure([&] {
               double us = kU + 1e-6 * double(k2++ & 1023);
               escape(us);
               Eigen::Matrix2d Ar;
               Eigen::Vector2d Br;
               const Status s = detail::reference_vehicle_validated(p, us, Ar, Br);
               escape(Ar);
               escape(Br);
               (void)s;
             }));
    }
    Controller<float> cf;
    GainPoint<float> schedf[8];
    for (int i = 0; i < 8; ++i) {
      schedf[i].u = float(sched[i].u);
      schedf[i].Kx = sched[i].Kx.cast<float>();
      schedf[i].Kref = sched[i].Kref.cast<float>();
      schedf[i].Kff = float(sched[i].Kff);
    }
    ControllerLimits<float> limf;
    if (cf.init(p.cast<float>(), schedf, 8, limf) == Status::Ok) {
      State<float> x(0.01f, 0.02f, -0.01f, 0.005f);
      float df = 0.02f, u = float(kU), dr = 0;
      report("controller_tick_float", measure([&] {
               escape(x);
               escape(df);
               escape(u);
               const Status s = cf.tick(x, df, u, dr);
               escape(dr);
               (void)s;
             }));
    }
    std::printf("SIZEOF %-28s %zu\n", "Controller<double>", sizeof(Controller<double>));
    std::printf("SIZEOF %-28s %zu\n", "Controller<float>", sizeof(Controller<float>));
  }
#else
  std::printf("NOTE   controller.hpp not present: controller tick not benchmarked\n");
#endif
}

#ifdef HDBENCH_CASADI
/// One generated CasADi function with its work arrays sized once (no allocation while timed).
struct CasadiFn {
  using Eval = int (*)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
  Eval eval;
  std::vector<const casadi_real*> arg;
  std::vector<casadi_real*> res;
  std::vector<casadi_int> iw;
  std::vector<casadi_real> w;
  CasadiFn(Eval e, int (*work)(casadi_int*, casadi_int*, casadi_int*, casadi_int*)) : eval(e) {
    casadi_int na = 0, nr = 0, niw = 0, nw = 0;
    work(&na, &nr, &niw, &nw);
    arg.resize(std::size_t(na));
    res.resize(std::size_t(nr));
    iw.resize(std::size_t(std::max<casadi_int>(niw, 1)));
    w.resize(std::size_t(std::max<casadi_int>(nw, 1)));
  }
  int operator()() noexcept { return eval(arg.data(), res.data(), iw.data(), w.data(), 0); }
};

struct CasadiSet {
  const char* tag;
  CasadiFn f, rk4, jac;
};

/// hitchdyn's nonlinear model beside the CasADi-generated C of the same model (A1), interleaved in
/// this harness: derivatives, one chained RK4 step, the Jacobians of the derivatives. Each pair
/// prints BENCH casadi_<level>_<kernel> and BENCH pair_<level>_<kernel> (hitchdyn's kernel timed
/// in the same interleaved run).
void bench_casadi(const Params<double>& p) {
  NonlinearModel<double> m;
  if (m.init(p, kU) != Status::Ok) return;
  CasadiSet sets[] = {
      {"o2", {hdc_o2_f, hdc_o2_f_work}, {hdc_o2_rk4, hdc_o2_rk4_work}, {hdc_o2_jacobians, hdc_o2_jacobians_work}},
      {"o3", {hdc_o3_f, hdc_o3_f_work}, {hdc_o3_rk4, hdc_o3_rk4_work}, {hdc_o3_jacobians, hdc_o3_jacobians_work}},
  };
  const State<double> x0(0.1, 0.05, -0.02, 0.03);
  const Input<double> d0(0.02, 0, 0);
  for (CasadiSet& c : sets) {
    std::string n;
    // agreement first: one point, derivatives, step and Jacobians
    {
      State<double> x = x0, xd, xn, cx;
      Input<double> d = d0;
      double h = kDt;
      StateMatrix<double> Jx, cJx;
      InputMatrix<double> Jd, cJd;
      if (m.derivatives(x, d, xd) != Status::Ok || rk4_step(m, x, d, h, xn) != Status::Ok ||
          m.jacobians(x, d, Jx, Jd) != Status::Ok) {
        std::printf("NOTE   casadi %s: hitchdyn refused the check point\n", c.tag);
        return;
      }
      c.f.arg[0] = x.data(); c.f.arg[1] = d.data(); c.f.res[0] = cx.data();
      c.f();
      const double ef = (cx - xd).cwiseAbs().maxCoeff();
      c.rk4.arg[0] = x.data(); c.rk4.arg[1] = d.data(); c.rk4.arg[2] = &h; c.rk4.res[0] = cx.data();
      c.rk4();
      const double es = (cx - xn).cwiseAbs().maxCoeff();
      c.jac.arg[0] = x.data(); c.jac.arg[1] = d.data(); c.jac.res[0] = cJx.data(); c.jac.res[1] = cJd.data();
      c.jac();
      const double ej = std::max((cJx - Jx).cwiseAbs().maxCoeff(), (cJd - Jd).cwiseAbs().maxCoeff());
      std::printf("NOTE   casadi %s agreement with hitchdyn: derivatives %.1e, RK4 step %.1e, Jacobians %.1e (max abs)\n",
                  c.tag, ef, es, ej);
    }
    {
      State<double> x = x0, xd, cx;
      Input<double> d = d0, cd = d0;
      c.f.arg[0] = cx.data(); c.f.arg[1] = cd.data();
      State<double> cxd;
      c.f.res[0] = cxd.data();
      cx = x0;
      auto r = measure_pair(
          [&] {
            escape(x); escape(d);
            const Status s = m.derivatives(x, d, xd);
            escape(xd);
            (void)s;
          },
          [&] {
            escape(cx); escape(cd);
            c.f();
            escape(cxd);
          });
      report((n = std::string("pair_") + c.tag + "_nonlinear_derivatives").c_str(), r.first);
      report((n = std::string("casadi_") + c.tag + "_nonlinear_derivatives").c_str(), r.second);
    }
    {
      State<double> xs = x0, cs = x0, cn;
      Input<double> d = d0, cd = d0;
      double h = kDt;
      c.rk4.arg[0] = cs.data(); c.rk4.arg[1] = cd.data(); c.rk4.arg[2] = &h; c.rk4.res[0] = cn.data();
      auto r = measure_pair(
          [&] {
            escape(d);
            State<double> xn;
            if (rk4_step(m, xs, d, kDt, xn) == Status::Ok) xs = xn;
            escape(xs);
          },
          [&] {
            escape(cd); escape(h);
            c.rk4();
            cs = cn;  // chained, as hitchdyn's step
            escape(cs);
          });
      report((n = std::string("pair_") + c.tag + "_nonlinear_rk4_step").c_str(), r.first);
      report((n = std::string("casadi_") + c.tag + "_nonlinear_rk4_step").c_str(), r.second);
    }
    {
      State<double> x = x0, cx = x0;
      Input<double> d = d0, cd = d0;
      StateMatrix<double> Jx, cJx;
      InputMatrix<double> Jd, cJd;
      c.jac.arg[0] = cx.data(); c.jac.arg[1] = cd.data(); c.jac.res[0] = cJx.data(); c.jac.res[1] = cJd.data();
      auto r = measure_pair(
          [&] {
            escape(x); escape(d);
            const Status s = m.jacobians(x, d, Jx, Jd);
            escape(Jx); escape(Jd);
            (void)s;
          },
          [&] {
            escape(cx); escape(cd);
            c.jac();
            escape(cJx); escape(cJd);
          });
      report((n = std::string("pair_") + c.tag + "_nonlinear_jacobians").c_str(), r.first);
      report((n = std::string("casadi_") + c.tag + "_nonlinear_jacobians").c_str(), r.second);
    }
  }
}
#endif  // HDBENCH_CASADI

void bench_libm() {
  std::vector<double> in(1024);
  for (std::size_t i = 0; i < in.size(); ++i) in[i] = -1.0 + 2.0 * double(i) / double(in.size());
  std::size_t i = 0;
  double acc = 0;
  report("libm_sin", measure([&] {
           double a = in[i++ & 1023];
           escape(a);
           double r = std::sin(a);
           escape(r);
         }));
  report("libm_atan2", measure([&] {
           double a = in[i++ & 1023], b = in[(i * 7) & 1023] + 2.0;
           escape(a);
           escape(b);
           double r = std::atan2(a, b);
           escape(r);
         }));
  report("fdiv_chain", measure([&] {
           double a = in[i++ & 1023] + 3.0;
           escape(a);
           acc = 1.0 / (acc + a);  // a dependent division: latency, not throughput
           escape(acc);
         }));
}
#endif  // !HDBENCH_COUNT

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) g_quick = true;
    if (std::strcmp(argv[i], "--only") == 0 && i + 1 < argc) g_only = argv[++i];
  }
#if defined(HDBENCH_NATIVE)
  std::printf("NOTE   build native (-march=native)\n");
#else
  std::printf("NOTE   build portable\n");
#endif
  std::printf("CLOCK  %.3f GHz (dependent integer multiply chain, 3 cycles per imul)\n", measure_ghz());
  std::printf("TSC    %.3f GHz (rdtsc over a timed interval: the counter's rate, not the core clock)\n", measure_tsc_ghz());
  const Params<double> p = nominal<double>();

  std::printf("SIZEOF %-28s %zu\n", "LinearModel<double>", sizeof(LinearModel<double>));
  std::printf("SIZEOF %-28s %zu\n", "LinearModel<float>", sizeof(LinearModel<float>));
  std::printf("SIZEOF %-28s %zu\n", "NonlinearModel<double>", sizeof(NonlinearModel<double>));
  std::printf("SIZEOF %-28s %zu\n", "NonlinearModel<float>", sizeof(NonlinearModel<float>));
  std::printf("SIZEOF %-28s %zu\n", "ExactModel<double>", sizeof(ExactModel<double>));
  std::printf("SIZEOF %-28s %zu\n", "ExactModel<float>", sizeof(ExactModel<float>));
  std::printf("SIZEOF %-28s %zu\n", "Params<double>", sizeof(Params<double>));
  std::printf("SIZEOF %-28s %zu\n", "Modal<4>", sizeof(Modal<4>));
#ifdef HDBENCH_HAS_RICCATI
  std::printf("SIZEOF %-28s %zu\n", "CareSolver<double,6,1>", sizeof(CareSolver<double, 6, 1>));
#endif

#ifdef HDBENCH_COUNT
  counts(p);
  return 0;
#else
  if (group_on("libm")) bench_libm();
  if (group_on("models")) {
    bench_model<LinearModel<double>>("linear", p);
    bench_model<NonlinearModel<double>>("nonlinear", p);
  }
  if (group_on("steps")) bench_step_layout(p);
  if (group_on("models")) {
    bench_model<ExactModel<double>>("exact", p);
    bench_model<NonlinearModel<float>>("nonlinear_float", p);
    bench_model<ExactModel<float>>("exact_float", p);
  }
  if (group_on("simulate")) {
    bench_simulate<NonlinearModel<double>>("simulate_nonlinear_10s", p, true);
    bench_simulate<NonlinearModel<double>>("simulate_nonlinear_10s_xonly", p, false);
    bench_simulate<LinearModel<double>>("simulate_linear_10s", p, true);
    bench_simulate<ExactModel<double>>("simulate_exact_10s", p, true);
  }
  if (group_on("batch")) bench_batch(p);
  if (group_on("sweeps")) bench_sweeps(p);
  if (group_on("rest")) bench_rest(p);
#if defined(HDBENCH_CASADI)
  if (group_on("casadi")) bench_casadi(p);
#elif !defined(HDBENCH_NATIVE)
  std::printf("NOTE   CasADi peer not built (no casadi in the configuring Python)\n");
#endif
  return 0;
#endif
}
