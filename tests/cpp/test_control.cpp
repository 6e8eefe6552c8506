// Tests of the control core: Riccati solvers (closed forms, random systems, hard cases, statuses),
// matrix exponential / ZOH, the reference vehicle (eqs. 5-7), the real-time controller (limits,
// fallbacks, interpolation, exact reference discretization), the closed loop, and the proof that
// the tick, the closed-loop simulation and the fixed-size Riccati solves do not allocate.
//
// Standalone program: `test_control [--seed S] [--count N]`; returns non-zero on failure.
#define EIGEN_RUNTIME_NO_MALLOC
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>
#include <random>
#include <string>
#include <vector>

#include <hitchdyn/controller.hpp>
#include <hitchdyn/hitchdyn.hpp>
#include <hitchdyn/reference_model.hpp>
#include <hitchdyn/riccati.hpp>

// ---- counting global operator new -------------------------------------------------------------
static std::atomic<long> g_news{0};
void* operator new(std::size_t n) {
  ++g_news;
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  ++g_news;
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

using namespace hitchdyn;

static int g_fail = 0, g_checks = 0;
#define CHECK(cond, ...)                                            \
  do {                                                              \
    ++g_checks;                                                     \
    if (!(cond)) {                                                  \
      ++g_fail;                                                     \
      std::printf("FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond);   \
      std::printf(__VA_ARGS__);                                     \
      std::printf("\n");                                            \
    }                                                               \
  } while (0)

static Params<> nominal() {
  Params<> p;
  p.m1 = 1800; p.Iz1 = 3000; p.a1 = 1.25; p.b1 = 1.55; p.c = 2.6;
  p.m2 = 1200; p.Iz2 = 1900; p.a2 = 3.2; p.b2 = 0.35;
  p.Cf = 160000; p.Cr = 180000; p.Ct = 120000;
  return p;
}

using DynN = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 12, 12>;
using DynB = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 12, 4>;
using DynR = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>;
using DynK = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 12>;
using Care = CareSolver<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4>;
using Dare = DareSolver<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4>;

template <class MA, class MB, class MQ, class MR, class MX>
static double care_residual(const MA& A, const MB& B, const MQ& Q, const MR& R, const MX& X) {
  const Eigen::MatrixXd Ad = A, Bd = B, Qd = Q, Rd = R, Xd = X;
  const Eigen::MatrixXd Res = Ad.transpose() * Xd + Xd * Ad - Xd * Bd * Rd.inverse() * Bd.transpose() * Xd + Qd;
  return Res.norm() / (Qd.norm() + 2 * (Ad.transpose() * Xd).norm() + (Xd * Bd * Rd.inverse() * Bd.transpose() * Xd).norm());
}

template <class MA, class MB, class MQ, class MR, class MX>
static double dare_residual(const MA& A, const MB& B, const MQ& Q, const MR& R, const MX& X) {
  const Eigen::MatrixXd Ad = A, Bd = B, Qd = Q, Rd = R, Xd = X;
  const Eigen::MatrixXd S = Rd + Bd.transpose() * Xd * Bd;
  const Eigen::MatrixXd Corr = Ad.transpose() * Xd * Bd * S.inverse() * Bd.transpose() * Xd * Ad;
  const Eigen::MatrixXd Res = Ad.transpose() * Xd * Ad - Xd - Corr + Qd;
  return Res.norm() / (Qd.norm() + (Ad.transpose() * Xd * Ad).norm() + Xd.norm() + Corr.norm());
}

// ---- closed forms -------------------------------------------------------------------------------
static void test_scalar_closed_forms() {
  Care care;
  Dare dare;
  for (double a : {-2.0, 0.0, 0.5, 3.0}) {
    for (double q : {1e-3, 1.0, 7.0}) {
      for (double r : {0.01, 1.0, 50.0}) {
        DynN A(1, 1), Q(1, 1), X(1, 1);
        DynB B(1, 1);
        DynR R(1, 1);
        DynK K(1, 1);
        A << a; B << 1.0; Q << q; R << r;
        // CARE: 2 a X - X^2 / r + q = 0  ->  X = r (a + sqrt(a^2 + q / r)) = q / (sqrt(a^2 + q / r) - a)
        // (the first form for a >= 0, the second for a < 0: no cancellation); A = 0: X = sqrt(q r)
        Status s = care.solve(A, B, Q, R, X, K);
        const double sq = std::sqrt(a * a + q / r);
        const double Xc = a >= 0 ? r * (a + sq) : q / (sq - a);
        CHECK(s == Status::Ok && std::abs(X(0, 0) - Xc) <= 1e-12 * Xc, "care a=%g q=%g r=%g: %s X=%.17g want %.17g", a, q, r,
              status_name(s), X(0, 0), Xc);
        if (a == 0.0) CHECK(std::abs(X(0, 0) - std::sqrt(q * r)) <= 1e-12 * std::sqrt(q * r), "S = sqrt(QR)");
        CHECK(std::abs(K(0, 0) - Xc / r) <= 1e-12 * Xc / r, "care K");
        // DARE: X^2 + X (r - a^2 r - q) - q r = 0 (positive root)
        s = dare.solve(A, B, Q, R, X, K);
        const double bq = r - a * a * r - q;
        const double Xd = (-bq + std::sqrt(bq * bq + 4 * q * r)) / 2;
        CHECK(s == Status::Ok && std::abs(X(0, 0) - Xd) <= 1e-11 * Xd, "dare a=%g q=%g r=%g: %s X=%.17g want %.17g", a, q, r,
              status_name(s), X(0, 0), Xd);
        CHECK(std::abs(K(0, 0) - X(0, 0) * a / (r + X(0, 0))) <= 1e-12 * (1 + std::abs(K(0, 0))), "dare K");
      }
    }
  }
}

// ---- random systems -----------------------------------------------------------------------------
static void test_random(std::mt19937_64& rng, int count) {
  std::normal_distribution<double> N01(0.0, 1.0);
  std::uniform_int_distribution<int> nd(1, 12), md(1, 4);
  Care care;
  Dare dare;
  int ok_c = 0, ok_d = 0;
  double worst_c = 0, worst_d = 0;
  for (int k = 0; k < count; ++k) {
    const int n = nd(rng), m = std::min(md(rng), n);
    DynN A(n, n), Q(n, n), X(n, n);
    DynB B(n, m);
    DynR R(m, m);
    DynK K(m, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) A(i, j) = N01(rng);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < m; ++j) B(i, j) = N01(rng);
    DynN Lq(n, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) Lq(i, j) = N01(rng);
    Q = Lq * Lq.transpose() + 1e-3 * DynN::Identity(n, n);
    DynR Lr(m, m);
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < m; ++j) Lr(i, j) = N01(rng);
    R = Lr * Lr.transpose() + 0.1 * DynR::Identity(m, m);
    RiccatiInfo inf;
    Status s = care.solve(A, B, Q, R, X, K, &inf);
    // a random single-input system with 10-12 states can be ill-conditioned enough to be refused
    CHECK(s == Status::Ok || (s == Status::IllConditioned && inf.rcond < 1e-8), "random care n=%d m=%d: %s", n, m,
          status_name(s));
    if (s == Status::Ok) {
      ++ok_c;
      const double res = care_residual(A, B, Q, R, X);
      worst_c = std::max(worst_c, res);
      // the attainable residual grows with the conditioning (SciPy's Schur method does no better on
      // these, see tests/python/test_riccati.py); rcond of the subspace solve measures it
      CHECK(res < std::max(1e-12, 1e-14 / inf.rcond), "random care residual %g (n=%d m=%d, rcond %g)", res, n, m,
            inf.rcond);
      const Eigen::MatrixXd Acl = Eigen::MatrixXd(A) - Eigen::MatrixXd(B) * Eigen::MatrixXd(K);
      CHECK(Acl.eigenvalues().real().maxCoeff() < 0, "care closed loop not stable");
    }
    // discrete: scale A to spectral radius around 1.3 (some unstable modes)
    const double rad = Eigen::MatrixXd(A).eigenvalues().cwiseAbs().maxCoeff();
    const DynN Ad = A * (1.3 / rad);
    s = dare.solve(Ad, B, Q, R, X, K);
    CHECK(s == Status::Ok, "random dare n=%d m=%d: %s", n, m, status_name(s));
    if (s == Status::Ok) {
      ++ok_d;
      const double res = dare_residual(Ad, B, Q, R, X);
      worst_d = std::max(worst_d, res);
      CHECK(res < 1e-12, "random dare residual %g (n=%d m=%d)", res, n, m);
      const Eigen::MatrixXd Acl = Eigen::MatrixXd(Ad) - Eigen::MatrixXd(B) * Eigen::MatrixXd(K);
      CHECK(Acl.eigenvalues().cwiseAbs().maxCoeff() < 1, "dare closed loop not stable");
    }
  }
  std::printf("random: %d/%d care ok (worst residual %.2e), %d/%d dare ok (worst %.2e)\n", ok_c, count, worst_c, ok_d,
              count, worst_d);
}

// ---- hard cases: the refinement is what makes the base methods accurate -----------------------------
static void test_hard_cases() {
  // A lightly damped oscillator chain with a tiny control weight on a nearly uncontrollable mode and
  // an almost undetectable one: Hamiltonian eigenvalues within ~1e-4 of the imaginary axis.
  const int n = 6;
  DynN A(n, n), Q(n, n), X(n, n);
  DynB B(n, 1);
  DynR R(1, 1);
  DynK K(1, n);
  A.setZero();
  for (int i = 0; i < 3; ++i) {
    const double w = 1.0 + i;
    A(2 * i, 2 * i + 1) = w;
    A(2 * i + 1, 2 * i) = -w;
    A(2 * i + 1, 2 * i + 1) = -1e-4;
  }
  B << 0, 1, 0, 1e-3, 0, 1;
  Q.setIdentity();
  Q(2, 2) = Q(3, 3) = 1e-8;
  R << 1e-6;
  for (int refine : {0, 3}) {
    Care care;
    care.options.max_refinements = refine;
    care.options.residual_max = 1.0;  // report, do not refuse, so both can be compared
    RiccatiInfo inf;
    const Status s = care.solve(A, B, Q, R, X, K, &inf);
    const double res = care_residual(A, B, Q, R, X);
    std::printf("hard care (refinements %d): %s, residual base %.2e final %.2e (independent %.2e), margin %.2e\n", refine,
                status_name(s), inf.residual_base, inf.residual, res, inf.margin);
    CHECK(s == Status::Ok, "hard care: %s", status_name(s));
    if (refine > 0) {
      CHECK(res < 1e-13, "hard care refined residual %g", res);
      CHECK(inf.residual <= inf.residual_base, "refinement must not worsen the residual");
    }
  }
  // discrete counterpart: poles within 1e-4 of the unit circle
  DynN Ad(n, n), Bd0(n, n);
  DynB Bd(n, 1);
  const Status sd = c2d<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4>(A, B, 0.05, Ad, Bd);
  CHECK(sd == Status::Ok, "c2d");
  for (int refine : {0, 3}) {
    Dare dare;
    dare.options.max_refinements = refine;
    dare.options.residual_max = 1.0;
    RiccatiInfo inf;
    const Status s = dare.solve(Ad, Bd, Q, R, X, K, &inf);
    const double res = dare_residual(Ad, Bd, Q, R, X);
    std::printf("hard dare (refinements %d): %s, residual base %.2e final %.2e (independent %.2e)\n", refine, status_name(s),
                inf.residual_base, inf.residual, res);
    CHECK(s == Status::Ok, "hard dare: %s", status_name(s));
    if (refine > 0) CHECK(res < 1e-13, "hard dare refined residual %g", res);
  }
}

// ---- statuses -----------------------------------------------------------------------------------
static void test_statuses() {
  Care care;
  Dare dare;
  DynN A(2, 2), Q(2, 2), X(2, 2);
  DynB B(2, 1);
  DynR R(1, 1);
  DynK K(1, 2);
  Q.setIdentity();
  R << 1;
  X.setConstant(42.0);
  // unstable mode not reachable
  A << 1, 0, 0, -1;
  B << 0, 1;
  CHECK(care.solve(A, B, Q, R, X, K) == Status::NotStabilizable, "care not stabilizable");
  CHECK(X(0, 0) == 42.0, "output untouched on failure");
  B << 1e-13, 1;
  CHECK(care.solve(A, B, Q, R, X, K) == Status::NotStabilizable, "care nearly not stabilizable");
  // marginal mode on the imaginary axis: must be controllable
  A << 0, 0, 0, -1;
  B << 0, 1;
  CHECK(care.solve(A, B, Q, R, X, K) == Status::NotStabilizable, "care integrator not reachable");
  // stabilizable, but (Q, A) not detectable on the imaginary axis: no stabilizing solution
  A << 0, 1, -1, 0;
  B << 0, 1;
  Q.setZero();
  CHECK(care.solve(A, B, Q, R, X, K) == Status::NoStabilizingSolution, "care imaginary-axis mode, Q = 0: %s",
        status_name(care.solve(A, B, Q, R, X, K)));
  Q.setIdentity();
  CHECK(care.solve(A, B, Q, R, X, K) == Status::Ok, "care oscillator, Q = I");
  // bad weights
  R << 0;
  CHECK(care.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "R = 0");
  R << 1;
  Q << 1, 0, 0, -1;
  CHECK(care.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "Q indefinite");
  Q << 1, 0.5, 0, 1;
  CHECK(care.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "Q not symmetric");
  Q.setIdentity();
  A(0, 0) = std::nan("");
  CHECK(care.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "A not finite");
  // discrete
  A << 2, 0, 0, 0.5;
  B << 0, 1;
  CHECK(dare.solve(A, B, Q, R, X, K) == Status::NotStabilizable, "dare not stabilizable");
  const double c = std::cos(0.3), s = std::sin(0.3);
  A << c, s, -s, c;
  Q.setZero();
  CHECK(dare.solve(A, B, Q, R, X, K) == Status::NoStabilizingSolution, "dare unit-circle mode, Q = 0: %s",
        status_name(dare.solve(A, B, Q, R, X, K)));
}

// ---- expm / c2d ---------------------------------------------------------------------------------
static void test_c2d() {
  Eigen::Matrix<double, 1, 1> a, b, Ad, Bd;
  a << -3.0;
  b << 2.0;
  CHECK((c2d<double, 1, 1>(a, b, 0.1, Ad, Bd)) == Status::Ok, "c2d scalar");
  CHECK(std::abs(Ad(0, 0) - std::exp(-0.3)) < 1e-15, "Ad %.17g", Ad(0, 0));
  CHECK(std::abs(Bd(0, 0) - (std::exp(-0.3) - 1) / -3.0 * 2.0) < 1e-15, "Bd %.17g", Bd(0, 0));
  // double integrator (singular A): Ad = [1 T; 0 1], Bd = [T^2/2; T]
  Eigen::Matrix2d A2;
  Eigen::Vector2d B2, Bd2;
  Eigen::Matrix2d Ad2;
  A2 << 0, 1, 0, 0;
  B2 << 0, 1;
  CHECK((c2d<double, 2, 1>(A2, B2, 0.7, Ad2, Bd2)) == Status::Ok, "c2d double integrator");
  CHECK(std::abs(Ad2(0, 1) - 0.7) < 1e-15 && std::abs(Bd2(0) - 0.245) < 1e-15 && std::abs(Bd2(1) - 0.7) < 1e-15,
        "double integrator");
  // a rotation over a long interval (scaling and squaring)
  A2 << 0, 5, -5, 0;
  CHECK((c2d<double, 2, 1>(A2, B2, 3.0, Ad2, Bd2)) == Status::Ok, "c2d rotation");
  CHECK(std::abs(Ad2(0, 0) - std::cos(15.0)) < 1e-13 && std::abs(Ad2(0, 1) - std::sin(15.0)) < 1e-13, "rotation");
  CHECK((c2d<double, 2, 1>(A2, B2, -1.0, Ad2, Bd2)) == Status::InvalidTimeStep, "negative Ts");
}

// ---- reference vehicle --------------------------------------------------------------------------
static void test_reference() {
  const Params<> p = nominal();
  for (double u : {5.0, 15.0, 25.0, 33.3, 45.0}) {
    double Kf = 0, f = 0;
    CHECK(zero_sideslip_ratio(p, u, Kf) == Status::Ok, "Kf");
    const double l1 = p.l1();
    const double Kc = (p.m1 * p.a1 * u * u / (p.Cr * l1) - p.b1) / (p.a1 + p.m1 * p.b1 * u * u / (p.Cf * l1));
    CHECK(std::abs(Kf - Kc) < 1e-13 * (1 + std::abs(Kc)), "Kf %.17g closed form %.17g", Kf, Kc);
    // zero steady sideslip of the reference
    ReferenceModel<> ref;
    CHECK(reference_model(p, u, ref) == Status::Ok, "reference");
    const Eigen::Vector2d xs = -ref.A.inverse() * ref.B;
    CHECK(std::abs(xs[0]) < 1e-12 * std::abs(xs[1]) * u, "v_d steady %.3g", xs[0]);
    // f(u): closed form of MODEL.md section 8 (point mass m_h = m2 b2 / l2 at the hitch)
    CHECK(hitch_angle_gain(p, u, f) == Status::Ok, "f");
    const double l2 = p.l2(), mh = p.m2 * p.b2 / l2;
    Eigen::Matrix2d Nm;
    Nm << -(p.Cf + p.Cr) / u, (-p.a1 * p.Cf + p.b1 * p.Cr) / u - (p.m1 + mh) * u,
        (-p.a1 * p.Cf + p.b1 * p.Cr) / u, -(p.a1 * p.a1 * p.Cf + p.b1 * p.b1 * p.Cr) / u + p.c * mh * u;
    const Eigen::Vector2d rhs(-(p.Cf + Kf * p.Cr), -(p.a1 * p.Cf - Kf * p.b1 * p.Cr));
    const Eigen::Vector2d vr = Nm.lu().solve(rhs);
    const double fc = (vr[0] - (p.c + l2) * vr[1]) / u + p.m2 * p.a2 * u * vr[1] / (l2 * p.Ct);
    CHECK(std::abs(f - fc) < 1e-11 * std::abs(fc), "f(u) %.17g closed form %.17g", f, fc);
  }
  double k = 7;
  CHECK(zero_sideslip_ratio(p, 0.1, k) == Status::InvalidSpeed && k == 7, "speed refused, output untouched");
}

// ---- controller ---------------------------------------------------------------------------------
static void make_schedule(GainPoint<>* g, int n) {
  for (int i = 0; i < n; ++i) {
    g[i].u = 10.0 + 5.0 * i;
    g[i].Kx << 0.01 * i, 0.2, -0.05 * i, 0.3;
    g[i].Kref << 0.1, -0.2 * i;
    g[i].Kff = 0.1 * i;
  }
}

static void test_controller() {
  const Params<> p = nominal();
  GainPoint<> g[5];
  make_schedule(g, 5);
  ControllerLimits<> lim;
  lim.Ts = 0.001;
  lim.max_angle = 0.05;
  lim.max_rate = 0.5;
  Controller<> c;
  ControllerCheck chk;
  // refused setups
  ControllerLimits<> bad = lim;
  bad.Ts = 0;
  CHECK(c.init(p, g, 5, bad, &chk) == Status::InvalidTimeStep && chk.which == 4, "Ts = 0");
  bad = lim;
  bad.max_angle = 2.0;
  CHECK(c.init(p, g, 5, bad, &chk) == Status::InvalidArgument && chk.which == 5, "max_angle");
  GainPoint<> g2[5];
  make_schedule(g2, 5);
  g2[3].u = g2[2].u;
  CHECK(c.init(p, g2, 5, lim, &chk) == Status::InvalidArgument && chk.index == 3, "speeds not increasing");
  make_schedule(g2, 5);
  g2[1].Kx[2] = std::nan("");
  CHECK(c.init(p, g2, 5, lim, &chk) == Status::InvalidArgument && chk.which == 3, "NaN gain");
  CHECK(!c.ready(), "not ready after refusals");
  double dr = 1.0;
  CHECK(c.tick(State<>::Zero(), 0.0, 20.0, dr) == Status::InvalidParameter && dr == 0.0, "tick before init");
  CHECK(c.init(p, g, 5, lim, &chk) == Status::Ok, "init");

  // interpolation: linear between schedule points, held at the ends
  GainPoint<> gi;
  c.interpolate(17.5, gi);
  CHECK(std::abs(gi.Kx[0] - 0.015) < 1e-15 && std::abs(gi.Kref[1] + 0.3) < 1e-15 && std::abs(gi.Kff - 0.15) < 1e-15,
        "interpolate");
  c.interpolate(100.0, gi);
  CHECK(gi.Kff == g[4].Kff, "held at end");

  // exact reference discretization: x_ref after k ticks of constant delta_f vs the continuous solution
  const double u = 22.0, df = 0.02;
  ReferenceModel<> ref;
  CHECK(reference_model(p, u, ref) == Status::Ok, "ref");
  c.reset();
  State<> x = State<>::Zero();
  Status s = Status::Ok;
  for (int k = 0; k < 500; ++k) s = c.tick(x, df, u, dr);
  (void)s;
  Eigen::Matrix<double, 3, 3> Mx = Eigen::Matrix<double, 3, 3>::Zero(), E;
  Mx.topLeftCorner<2, 2>() = ref.A * 0.5;
  Mx.topRightCorner<2, 1>() = ref.B * 0.5;
  CHECK((expm<double, 3>(Mx, E)) == Status::Ok, "expm");
  const Eigen::Vector2d xr_exact = E.topRightCorner<2, 1>() * df;
  CHECK((c.reference_state() - xr_exact).norm() < 1e-12 * xr_exact.norm(), "reference after 0.5 s: %.3g",
        (c.reference_state() - xr_exact).norm());

  // command law and saturation: a large state gives a clamped, rate-limited command
  c.reset();
  x << 0, 0, 0, 1.0;  // K_theta 0.3 at every point -> target -0.3 - ...
  s = c.tick(x, 0.0, 20.0, dr);
  CHECK(s == Status::CommandSaturated && std::abs(dr + 0.0005) < 1e-15, "rate limit: %s %g", status_name(s), dr);
  for (int k = 0; k < 200; ++k) s = c.tick(x, 0.0, 20.0, dr);
  CHECK(s == Status::CommandSaturated && std::abs(dr + 0.05) < 1e-15, "angle limit %g", dr);
  // unsaturated: exact law
  c.reset();
  x << 0.001, 0.0002, -0.0001, 0.00005;  // K_x x = 8.5e-5 rad, inside the rate step of 5e-4 rad
  s = c.tick(x, 0.0, 20.0, dr);
  c.interpolate(20.0, gi);
  CHECK(s == Status::Ok && std::abs(dr - (-gi.Kx.dot(x))) < 1e-16, "law: %s %g", status_name(s), dr);

  // fallbacks: NaN measurement, infinite steer, speed out of the schedule; command finite, to 0 at the rate limit
  c.reset();
  x << 0, 0, 0, 1.0;
  for (int k = 0; k < 200; ++k) s = c.tick(x, 0.0, 20.0, dr);
  const double before = dr;
  State<> xn = x;
  xn[1] = std::nan("");
  s = c.tick(xn, 0.0, 20.0, dr);
  CHECK(s == Status::FallbackMeasurement && std::isfinite(dr) && std::abs(dr - (before + 0.0005)) < 1e-15,
        "NaN measurement: %s %g", status_name(s), dr);
  s = c.tick(x, std::numeric_limits<double>::infinity(), 20.0, dr);
  CHECK(s == Status::FallbackMeasurement && std::isfinite(dr), "inf steer");
  CHECK(c.reference_state().allFinite(), "reference stays finite");
  s = c.tick(x, 0.0, 5.0, dr);
  CHECK(s == Status::FallbackSpeed && std::isfinite(dr), "speed below schedule");
  s = c.tick(x, 0.0, std::nan(""), dr);
  CHECK(s == Status::FallbackSpeed && std::isfinite(dr), "NaN speed");
  for (int k = 0; k < 200; ++k) s = c.tick(xn, 0.0, 20.0, dr);
  CHECK(dr == 0.0, "fallback reaches zero rear steer, %g", dr);
  // huge but finite state: a finite command
  x << 1e308, 1e308, -1e308, 1e308;
  s = c.tick(x, 0.0, 20.0, dr);
  CHECK(std::isfinite(dr), "overflow guarded: %s %g", status_name(s), dr);
  {
    GainPoint<> big[1];
    big[0].u = 20.0;
    big[0].Kx << 10.0, 10.0, 10.0, 10.0;
    Controller<> c2;
    CHECK(c2.init(p, big, 1, lim) == Status::Ok, "init big");
    x << 1e308, 1e308, 1e308, 1e308;  // K_x x = 4e309: overflows to inf
    s = c2.tick(x, 0.0, 20.0, dr);
    CHECK(s == Status::FallbackMeasurement && dr == 0.0, "overflow to inf: %s %g", status_name(s), dr);
  }
}

// ---- closed loop with an LQR design made here, on an unstable loading -------------------------------
static void test_closed_loop() {
  Params<> p = nominal();
  p.b2 = -0.25;  // trailer CG behind its axle: snaking at moderate speed
  const double u = 25.0;
  LinearModel<> lin;
  CHECK(lin.init(p, u) == Status::Ok, "lin");
  const double maxre = lin.A().eigenvalues().real().maxCoeff();
  CHECK(maxre > 0, "open loop unstable at 25 m/s: %g", maxre);
  // full-state LQR on the plant alone (4 states, delta_r), no reference tracking
  CareSolver<double, 4, 1> care;
  Eigen::Matrix4d Q = Eigen::Matrix4d::Identity(), X;
  Eigen::Matrix<double, 4, 1> B2 = lin.B().col(kDeltaR);
  Eigen::Matrix<double, 1, 1> R;
  R << 0.1;
  Eigen::Matrix<double, 1, 4> K;
  CHECK(care.solve(lin.A(), B2, Q, R, X, K) == Status::Ok, "plant lqr");
  GainPoint<> g[2];
  g[0].u = 20.0;
  g[1].u = 30.0;
  g[0].Kx = g[1].Kx = K;
  ControllerLimits<> lim;
  lim.Ts = 0.002;
  lim.max_angle = 0.1;
  lim.max_rate = 1.0;
  Controller<> c;
  CHECK(c.init(p, g, 2, lim) == Status::Ok, "init");
  NonlinearModel<> m;
  CHECK(m.init(p, u) == Status::Ok, "plant");
  const std::size_t n = 5001;  // 5 s at dt = 1 ms, controller every 2 ms
  std::vector<double> df(n, 0.0), xo(4 * n), xr(2 * n), dro(n);
  std::vector<std::int32_t> st(n);
  State<> x0;
  x0 << 0, 0, 0.05, 0.02;
  ClosedLoopResult r = simulate_closed_loop(m, c, x0, 0.001, 2, n, df.data(), xo.data(), xr.data(), dro.data(), st.data());
  CHECK(r.status == Status::Ok && r.rows == n && r.ticks == 2501, "closed loop ran: %s rows %zu ticks %zu",
        status_name(r.status), r.rows, r.ticks);
  const double th_end = std::abs(xo[4 * (n - 1) + 3]);
  CHECK(th_end < 1e-4, "closed loop settles: |theta(5 s)| = %g", th_end);
  // the command is held between ticks
  CHECK(dro[1] == dro[0] && dro[3] == dro[2], "zero-order hold");
  // open loop diverges
  c.reset();
  GainPoint<> z[1];
  z[0].u = 25.0;
  CHECK(c.init(p, z, 1, lim) == Status::Ok, "zero gain");
  r = simulate_closed_loop(m, c, x0, 0.001, 2, n, df.data(), xo.data(), xr.data(), dro.data(), st.data());
  const double th_ol = std::abs(xo[4 * (r.rows - 1) + 3]);
  CHECK(th_ol > 0.02 || r.status == Status::HitchAngleLimit, "open loop grows: %g", th_ol);
}

// ---- no allocation in the real-time path ----------------------------------------------------------
static void test_no_allocation() {
  const Params<> p = nominal();
  GainPoint<> g[5];
  make_schedule(g, 5);
  ControllerLimits<> lim;
  Controller<> c;
  CHECK(c.init(p, g, 5, lim) == Status::Ok, "init");
  NonlinearModel<> m;
  CHECK(m.init(p, 25.0) == Status::Ok, "model");
  const std::size_t n = 2000;
  std::vector<double> df(n, 0.01), xo(4 * n), xr(2 * n), dro(n);
  std::vector<std::int32_t> st(n);
  // fixed-size Riccati problems (6 states as the design's augmented plant, and 8 x 2)
  Eigen::Matrix<double, 6, 6> A6 = Eigen::Matrix<double, 6, 6>::Zero(), Q6 = Eigen::Matrix<double, 6, 6>::Identity(), X6;
  for (int i = 0; i < 5; ++i) A6(i, i + 1) = 1.0;
  A6(5, 0) = 0.3;
  Eigen::Matrix<double, 6, 1> B6 = Eigen::Matrix<double, 6, 1>::Zero();
  B6(5) = 1.0;
  Eigen::Matrix<double, 1, 1> R1;
  R1 << 1.0;
  Eigen::Matrix<double, 1, 6> K6;
  auto* care6 = new CareSolver<double, 6, 1>();
  auto* dare6 = new DareSolver<double, 6, 1>();
  auto* care_dyn = new Care();
  DynN Ad(6, 6), Qd(6, 6), Xd(6, 6);
  DynB Bd(6, 1);
  DynR Rd(1, 1);
  DynK Kd(1, 6);
  Ad = A6;
  Qd = Q6;
  Bd = B6;
  Rd = R1;
  Eigen::Matrix<double, 6, 6> A6d = 0.5 * A6;
  State<> x;
  x << 0.01, 0.02, 0.0, -0.01;
  double dr = 0;
  Status s1, s2, s3, s4 = Status::Ok;
  const long before = g_news.load();
  Eigen::internal::set_is_malloc_allowed(false);
  for (int k = 0; k < 1000; ++k) {
    const Status s = c.tick(x, 0.01, 20.0 + 0.01 * k, dr);
    if (s != Status::Ok && s != Status::CommandSaturated) s4 = s;
  }
  ClosedLoopResult r = simulate_closed_loop(m, c, x, 0.001, 1, n, df.data(), xo.data(), xr.data(), dro.data(), st.data());
  s1 = care6->solve(A6, B6, Q6, R1, X6, K6);
  s2 = dare6->solve(A6d, B6, Q6, R1, X6, K6);
  s3 = care_dyn->solve(Ad, Bd, Qd, Rd, Xd, Kd);
  Eigen::internal::set_is_malloc_allowed(true);
  const long after = g_news.load();
  CHECK(after == before, "operator new called %ld times in the real-time path", after - before);
  CHECK(s1 == Status::Ok && s2 == Status::Ok && s3 == Status::Ok, "solves: %s %s %s", status_name(s1), status_name(s2),
        status_name(s3));
  CHECK(s4 == Status::Ok, "ticks: %s", status_name(s4));
  CHECK(r.status == Status::Ok && r.rows == n, "closed loop in the no-allocation run");
  std::printf("sizeof(Controller<double>) = %zu bytes, sizeof(CareSolver<double, 6, 1>) = %zu bytes\n", sizeof(Controller<>),
              sizeof(CareSolver<double, 6, 1>));
  delete care6;
  delete dare6;
  delete care_dyn;
}

// ---- float instantiation --------------------------------------------------------------------------
static void test_float() {
  const Params<float> p = nominal().cast<float>();
  GainPoint<float> g[2];
  g[0].u = 10.f;
  g[1].u = 40.f;
  g[0].Kx << 0.f, 0.1f, 0.2f, 0.3f;
  g[1].Kx = g[0].Kx;
  ControllerLimits<float> lim;
  Controller<float> c;
  CHECK(c.init(p, g, 2, lim) == Status::Ok, "float init");
  float dr = 0;
  State<float> x;
  x << 0.f, 0.f, 0.f, 0.001f;
  const Status s = c.tick(x, 0.01f, 20.f, dr);
  CHECK(s == Status::Ok && std::abs(dr + 0.0003f) < 1e-7f, "float tick %s %g", status_name(s), double(dr));
}

int main(int argc, char** argv) {
  unsigned long long seed = 12345;
  int count = 1000;
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], "--seed") == 0) seed = std::strtoull(argv[i + 1], nullptr, 10);
    if (std::strcmp(argv[i], "--count") == 0) count = std::atoi(argv[i + 1]);
  }
  std::mt19937_64 rng(seed);
  std::printf("test_control: seed %llu, count %d\n", seed, count);
  test_scalar_closed_forms();
  test_random(rng, std::max(1, std::min(count, 300)));
  test_hard_cases();
  test_statuses();
  test_c2d();
  test_reference();
  test_controller();
  test_closed_loop();
  test_no_allocation();
  test_float();
  std::printf("%d checks, %d failed\n", g_checks, g_fail);
  return g_fail == 0 ? 0 : 1;
}
