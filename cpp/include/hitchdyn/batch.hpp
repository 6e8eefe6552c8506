// hitchdyn: N independent trajectories of the nonlinear model (A1) stepped together by RK4.
//
// Layout: the lanes (trajectories) are kept in blocks of kBatchBlock = 8, structure of arrays inside
// a block (every coefficient, state and input component as 8 consecutive doubles), so that one block
// is one 8-wide vector of doubles per quantity. The arithmetic is written once on GCC/Clang vector
// types of 8 doubles; the compiler splits them into 4 SSE2 pairs in the portable build, 2 AVX2
// quadruples in the AVX2 path, one AVX-512 register in the AVX-512 path (function multiversioning:
// target attributes and a run-time CPU check, BatchPath). A batch whose size is not a multiple of 8
// has its last block padded with copies of a valid lane, computed and discarded (no separate code).
//
// Per lane the step does what rk4_step(NonlinearModel) does, in the same order of operations and with
// the same coefficients (NonlinearModel's own, taken from a model set up by init()); only sin and cos
// differ: detail::batch_sincos, a polynomial with relative error at most 2^-51 (2 units in the last
// place) over |theta| < pi/2 (see there), instead of libm. A lane's result therefore agrees with the
// scalar step to rounding, not to the bit.
//
// Real time: step() is noexcept, allocates nothing, and writes each lane's state only when that lane's
// step succeeded; every lane gets its own status (the one rk4_step would return for it). The set-up
// (resize) allocates and is not real-time.
//
// simulate() runs simulate()'s algorithm (integrate.hpp) for every lane, without the pose and forces:
// the checks before the first step (per lane: state finite, |theta0| below the limit, steer, the RK4
// step bound at the start), the step bound checked along the run (detail::StepGuard per lane), the
// hitch-angle crossing inside a step (detail::hitch_crossing, on the lane's scalar model) and the stop.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "hitchdyn/integrate.hpp"
#include "hitchdyn/models.hpp"
#include "hitchdyn/status.hpp"
#include "hitchdyn/types.hpp"

#if !defined(__GNUC__)
#error "hitchdyn/batch.hpp needs the GCC/Clang vector extensions"
#endif

// The 8-wide vector type is passed only between always-inlined functions, so no call ABI is involved;
// GCC still warns (-Wpsabi) where it emits them, at the end of the includer's translation unit, so the
// warning stays off from here on.
#pragma GCC diagnostic ignored "-Wpsabi"

namespace hitchdyn {

inline constexpr int kBatchBlock = 8;  ///< lanes per block (the widest path, AVX-512, holds 8 doubles)

/// Which compiled path steps the lanes. Auto picks the widest the CPU supports.
enum class BatchPath : std::int32_t { Auto = 0, Portable = 1, Avx2 = 2, Avx512 = 3 };

namespace detail {

typedef double v8d __attribute__((vector_size(64)));  // one block: 8 lanes of double
typedef std::int64_t v8l __attribute__((vector_size(64)));  // its comparison masks

#define HD_BATCH_INLINE inline __attribute__((always_inline))

HD_BATCH_INLINE v8d vload(const double* p) noexcept {
  v8d v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
HD_BATCH_INLINE void vstore(double* p, const v8d& v) noexcept { std::memcpy(p, &v, sizeof v); }
HD_BATCH_INLINE v8d vbroadcast(double x) noexcept { return v8d{x, x, x, x, x, x, x, x}; }

HD_BATCH_INLINE v8d vabs(const v8d& x) noexcept {  // clears the sign bit (no comparison, which SSE2 lacks for v8l)
  return (v8d)((v8l)x & (std::int64_t)0x7fffffffffffffffLL);
}

/// sin(z) for |z| <= pi/2 (and a little beyond): the Taylor polynomial to z^21, odd in z, so exact in
/// the sign. Truncation below 1.3e-18 relative on [0, pi/2] (the next term (pi/2)^23/23!).
HD_BATCH_INLINE v8d sin_poly(const v8d& z) noexcept {
  constexpr double s3 = -1.0 / 6.0, s5 = 1.0 / 120.0, s7 = -1.0 / 5040.0, s9 = 1.0 / 362880.0,
                   s11 = -1.0 / 39916800.0, s13 = 1.0 / 6227020800.0, s15 = -1.0 / 1307674368000.0,
                   s17 = 1.0 / 355687428096000.0, s19 = -1.0 / 121645100408832000.0,
                   s21 = 1.0 / 51090942171709440000.0;
  const v8d z2 = z * z;
  return z + z * z2 * (s3 + z2 * (s5 + z2 * (s7 + z2 * (s9 + z2 * (s11 + z2 * (s13 + z2 * (s15 + z2 * (s17 +
             z2 * (s19 + z2 * s21)))))))));
}

/// sin and cos of 8 lanes at once, for |theta| < pi/2 (the model's angles stay below kMaxHitchAngle):
/// sin(theta) = sin_poly(theta), cos(theta) = sin_poly(z) at z = pi/2 - |theta|, formed as
/// (P1 - |theta|) + P2 with pi/2 = P1 + P2 (P1 - |theta| is exact by Sterbenz's lemma for
/// |theta| >= pi/4, and exact or within half an ulp of z below), so that cos keeps its relative
/// accuracy near pi/2. No comparison and no select: it vectorizes on every path. Truncation below
/// 1.3e-18 relative; Horner's rounding and z's add under 1.5 units in the last place. The bound stated
/// and tested (tests/cpp/test_batch.cpp): relative error at most 2^-51 for both over |theta| < pi/2.
HD_BATCH_INLINE void batch_sincos(const v8d& th, v8d& s, v8d& c) noexcept {
  constexpr double kP1 = 1.5707963267948966;     // pi/2 rounded to double
  constexpr double kP2 = 6.123233995736766e-17;  // pi/2 - kP1
  s = sin_poly(th);
  c = sin_poly((kP1 - vabs(th)) + kP2);
}

/// The coefficients of NonlinearModel::Coefficients, in one list (the batch holds each as 8 lanes).
#define HD_BATCH_NL_COEFFS(X)                                                                       \
  X(k11) X(k11c) X(k12) X(k12c) X(k13) X(k21) X(k22) X(k31) X(k32) X(k33) X(mau) X(Cf) X(Cr) X(Ct) \
  X(e21) X(e22) X(e33) X(m1) X(m2) X(Iz2) X(a2) X(c) X(m2a2) X(m1c) X(J2) X(iJ2) X(iIz1) X(hfac)    \
  X(D0) X(D1) X(hI0) X(hI1)

enum BatchCoef : int {
#define HD_BATCH_ENUM(name) kc_##name,
  HD_BATCH_NL_COEFFS(HD_BATCH_ENUM)
#undef HD_BATCH_ENUM
  kNumBatchCoefs
};

/// Reads a set-up NonlinearModel's coefficients (a friend of NonlinearModel).
struct BatchAccess {
  static void coefficients(const hitchdyn::NonlinearModel<double>& m, double* out) noexcept {
    const auto& k = m.k_;
#define HD_BATCH_COPY(name) out[kc_##name] = k.name;
    HD_BATCH_NL_COEFFS(HD_BATCH_COPY)
#undef HD_BATCH_COPY
  }
};

/// One block of 8 lanes: coefficients, state, held input, and whether the lane is set up (1) or not (0).
struct alignas(64) NonlinearBatchBlock {
  double k[kNumBatchCoefs][kBatchBlock]{};
  double x[kNumStates][kBatchBlock]{};
  double d[kNumInputs][kBatchBlock]{};
  double ready[kBatchBlock]{};
};

struct V8State {
  v8d v, r, ph, th;
};

/// x_dot of (A1) for 8 lanes: NonlinearModel::rhs term by term (the same order of operations).
HD_BATCH_INLINE void batch_rhs(const NonlinearBatchBlock& b, const V8State& x, const v8d& dF, const v8d& dR,
                               const v8d& dT, V8State& xd) noexcept {
#define K(name) vload(b.k[kc_##name])
  v8d C, S;
  batch_sincos(x.th, S, C);
  const v8d S2 = S * S;
  const v8d D = K(D0) + K(D1) * S2;
  const v8d inv = 1.0 / (C * D);
  const v8d iC = D * inv, iD = C * inv;
  const v8d kC = K(m2a2) * C;
  const v8d f0 = (K(k11) + K(k11c) * C) * x.v + (K(k12) + K(k12c) * C) * x.r + K(k13) * x.ph + K(Cf) * dF +
                 K(Cr) * dR + K(Ct) * (C * dT + S);
  const v8d f1 = K(k21) * x.v + K(k22) * x.r + K(e21) * dF + K(e22) * dR;
  const v8d f2 = ((K(k31) * x.v + (K(k32) + K(mau) * C) * x.r) + K(e33) * dT) + iC * (K(k33) * (x.r + x.ph) + K(e33) * S);
  const v8d qd0 = ((f0 + (K(hI0) + K(hI1) * S2) * f1) + kC * K(iJ2) * f2) * iD;
  const v8d qd1 = (f1 - K(m1c) * qd0) * K(iIz1);
  const v8d qd2 = (f2 + kC * qd0 - (K(J2) + kC * K(c)) * qd1) * K(iJ2);
#undef K
  xd.v = qd0;
  xd.r = qd1;
  xd.ph = qd2;
  xd.th = x.ph;
}

// 0 where every component is finite, NaN where one is not (x - x is NaN for inf and NaN): a probe
// checked per lane after the arithmetic, so the vector code holds no comparison
HD_BATCH_INLINE v8d finite_probe(const V8State& x) noexcept {
  return ((x.v - x.v) + (x.r - x.r)) + ((x.ph - x.ph) + (x.th - x.th));
}

/// One RK4 step of every lane of one block (rk4_step's stages and checks, per lane). Lanes whose
/// status comes out Ok get their new state; `status` receives every lane's status. The checks of
/// each stage (check_point at the stage's state, the rates finite) are recorded as probes in the
/// vector code and resolved per lane afterwards, in rk4_step's order: the first failing stage's
/// status (InvalidParameter before all, InvalidInput at the first stage), then the end state.
HD_BATCH_INLINE void batch_step_block(NonlinearBatchBlock& b, double dt, Status* status) noexcept {
  const V8State x{vload(b.x[0]), vload(b.x[1]), vload(b.x[2]), vload(b.x[3])};
  const v8d dF = vload(b.d[0]), dR = vload(b.d[1]), dT = vload(b.d[2]);
  double probe[4][3][kBatchBlock];  // per stage: state finite, |theta|, rates finite
  auto stage = [&](int i, const V8State& xs, V8State& k) __attribute__((always_inline)) {
    vstore(probe[i][0], finite_probe(xs));
    vstore(probe[i][1], vabs(xs.th));
    batch_rhs(b, xs, dF, dR, dT, k);
    vstore(probe[i][2], finite_probe(k));
  };
  const double h2 = dt / 2.0;
  V8State k1, k2, k3, k4;
  stage(0, x, k1);
  stage(1, V8State{x.v + h2 * k1.v, x.r + h2 * k1.r, x.ph + h2 * k1.ph, x.th + h2 * k1.th}, k2);
  stage(2, V8State{x.v + h2 * k2.v, x.r + h2 * k2.r, x.ph + h2 * k2.ph, x.th + h2 * k2.th}, k3);
  stage(3, V8State{x.v + dt * k3.v, x.r + dt * k3.r, x.ph + dt * k3.ph, x.th + dt * k3.th}, k4);
  const double h6 = dt / 6.0;
  const V8State out{x.v + h6 * (k1.v + 2.0 * (k2.v + k3.v) + k4.v), x.r + h6 * (k1.r + 2.0 * (k2.r + k3.r) + k4.r),
                    x.ph + h6 * (k1.ph + 2.0 * (k2.ph + k3.ph) + k4.ph),
                    x.th + h6 * (k1.th + 2.0 * (k2.th + k3.th) + k4.th)};
  double o[4][kBatchBlock], po[kBatchBlock];
  vstore(o[0], out.v);
  vstore(o[1], out.r);
  vstore(o[2], out.ph);
  vstore(o[3], out.th);
  vstore(po, finite_probe(out));
  for (int l = 0; l < kBatchBlock; ++l) {
    Status st = Status::Ok;
    if (b.ready[l] != 1.0) {
      st = Status::InvalidParameter;
    } else {
      for (int i = 0; i < 4 && st == Status::Ok; ++i) {
        if (!(probe[i][0][l] == 0.0)) st = Status::InvalidState;
        else if (i == 0 && !(std::abs(b.d[0][l]) < kMaxSteer && std::abs(b.d[1][l]) < kMaxSteer &&
                             std::abs(b.d[2][l]) < kMaxSteer))
          st = Status::InvalidInput;  // also for a steer that is not finite
        else if (!(probe[i][1][l] < kMaxHitchAngle)) st = Status::HitchAngleLimit;
        else if (!(probe[i][2][l] == 0.0)) st = Status::NonFinite;
      }
      if (st == Status::Ok && !(po[l] == 0.0)) st = Status::NonFinite;
    }
    status[l] = st;
    if (st == Status::Ok)
      for (int j = 0; j < kNumStates; ++j) b.x[j][l] = o[j][l];
  }
}

// the blocks of a batch through one path; `live` (one flag per block) skips blocks with no lane running
#define HD_BATCH_STEP_BODY                                                                 \
  for (std::size_t i = 0; i < nblocks; ++i)                                                \
    if (live == nullptr || live[i]) batch_step_block(blocks[i], dt, status + i * kBatchBlock);

inline void batch_step_portable(NonlinearBatchBlock* blocks, std::size_t nblocks, double dt, Status* status,
                                const unsigned char* live) noexcept {
  HD_BATCH_STEP_BODY
}

#if defined(__x86_64__) || defined(__i386__)
#define HITCHDYN_BATCH_X86 1
__attribute__((target("avx2"))) inline void batch_step_avx2(NonlinearBatchBlock* blocks, std::size_t nblocks,
                                                            double dt, Status* status,
                                                            const unsigned char* live) noexcept {
  HD_BATCH_STEP_BODY
}
__attribute__((target("avx512f"))) inline void batch_step_avx512(NonlinearBatchBlock* blocks, std::size_t nblocks,
                                                                 double dt, Status* status,
                                                                 const unsigned char* live) noexcept {
  HD_BATCH_STEP_BODY
}
#endif
#undef HD_BATCH_STEP_BODY

}  // namespace detail

/// Whether this CPU (and this build) can run `path`; Auto always.
inline bool batch_path_available(BatchPath path) noexcept {
  switch (path) {
    case BatchPath::Auto:
    case BatchPath::Portable: return true;
#if defined(HITCHDYN_BATCH_X86)
    case BatchPath::Avx2: return __builtin_cpu_supports("avx2");
    case BatchPath::Avx512: return __builtin_cpu_supports("avx512f");
#endif
    default: return false;
  }
}

/// The path Auto stands for on this CPU: the widest available.
inline BatchPath batch_path_resolve(BatchPath path) noexcept {
  if (path != BatchPath::Auto) return path;
  if (batch_path_available(BatchPath::Avx512)) return BatchPath::Avx512;
  if (batch_path_available(BatchPath::Avx2)) return BatchPath::Avx2;
  return BatchPath::Portable;
}

/// N trajectories of NonlinearModel (each its own parameters, speed, state and steer) stepped
/// together by RK4. Use:
///   NonlinearBatch b;  b.resize(n);                      // allocates (set-up, not real-time)
///   b.set_model(i, model_i);  b.set_state(i, x_i);  b.set_input(i, d_i);   // per lane
///   Status st[n];  b.step(dt, st);                       // real-time: no allocation, per-lane status
///   b.state(i)                                           // lane i's state
/// A lane stays refused (InvalidParameter) until set_model() succeeds for it.
class NonlinearBatch {
 public:
  using Model = NonlinearModel<double>;

  /// n lanes (all unset, state and steer zero). Not real-time: allocates. InvalidArgument for n = 0.
  [[nodiscard]] Status resize(std::size_t n) {
    if (n == 0) return Status::InvalidArgument;
    const std::size_t nb = (n + kBatchBlock - 1) / kBatchBlock;
    blocks_.assign(nb, detail::NonlinearBatchBlock{});
    models_.assign(n, Model{});
    live_.assign(nb, 1);
    pad_.assign(nb * kBatchBlock, Status::Ok);
    run_status_.assign(n, Status::Ok);
    n_ = n;
    return Status::Ok;
  }
  std::size_t size() const noexcept { return n_; }
  std::size_t blocks() const noexcept { return blocks_.size(); }

  /// Lane i takes the parameters and speed of a model set up by init() (InvalidParameter if not).
  /// The lanes of the last block past size() take lane 0's, so that they compute finite values.
  [[nodiscard]] Status set_model(std::size_t i, const Model& m) noexcept {
    if (i >= n_) return Status::InvalidArgument;
    if (!m.ready()) return Status::InvalidParameter;
    models_[i] = m;
    put_coefficients(i, m);
    if (i == 0)
      for (std::size_t j = n_; j < blocks_.size() * kBatchBlock; ++j) put_coefficients(j, m);
    return Status::Ok;
  }
  /// Lane i's state (checked by step(): a non-finite state is refused there, InvalidState).
  [[nodiscard]] Status set_state(std::size_t i, const State<>& x) noexcept {
    if (i >= n_) return Status::InvalidArgument;
    for (int j = 0; j < kNumStates; ++j) lane(blocks_, i).x[j][i % kBatchBlock] = x[j];
    return Status::Ok;
  }
  /// Lane i's steer, held over the following steps (checked by step(): InvalidInput).
  [[nodiscard]] Status set_input(std::size_t i, const Input<>& d) noexcept {
    if (i >= n_) return Status::InvalidArgument;
    for (int j = 0; j < kNumInputs; ++j) lane(blocks_, i).d[j][i % kBatchBlock] = d[j];
    return Status::Ok;
  }
  /// Lane i's state (zeros for i out of range).
  State<> state(std::size_t i) const noexcept {
    State<> x = State<>::Zero();
    if (i >= n_) return x;
    const auto& b = blocks_[i / kBatchBlock];
    for (int j = 0; j < kNumStates; ++j) x[j] = b.x[j][i % kBatchBlock];
    return x;
  }
  const Model& model(std::size_t i) const noexcept { return models_[i < n_ ? i : 0]; }

  /// One RK4 step of length dt [s] for every lane. status[0..size()-1] receives each lane's status
  /// (what rk4_step would return for it: InvalidTimeStep for a bad dt, InvalidParameter for a lane
  /// not set up, InvalidState, InvalidInput, HitchAngleLimit (a stage at or past kMaxHitchAngle),
  /// NonFinite); lanes with Ok get their new state, the others keep theirs. Returns Ok when every
  /// lane is Ok, else the first failing lane's status; InvalidArgument (nothing done) if status is
  /// null, the batch empty or `path` not available on this CPU.
  [[nodiscard]] Status step(double dt, Status* status, BatchPath path = BatchPath::Auto) noexcept {
    return step_lanes(dt, status, nullptr, path);
  }

 protected:
  // step() with a flag per block (nullptr: all): blocks not flagged are skipped, their status untouched
  Status step_lanes(double dt, Status* status, const unsigned char* live, BatchPath path) noexcept {
    if (status == nullptr || n_ == 0 || !batch_path_available(path)) return Status::InvalidArgument;
    Status* out = pad_.data();
    if (!std::isfinite(dt) || !(dt > 0.0)) {
      for (std::size_t i = 0; i < n_; ++i)
        if (live == nullptr || live[i / kBatchBlock]) status[i] = Status::InvalidTimeStep;
      return Status::InvalidTimeStep;
    }
    const std::size_t nb = blocks_.size();
    switch (batch_path_resolve(path)) {
#if defined(HITCHDYN_BATCH_X86)
      case BatchPath::Avx512: detail::batch_step_avx512(blocks_.data(), nb, dt, out, live); break;
      case BatchPath::Avx2: detail::batch_step_avx2(blocks_.data(), nb, dt, out, live); break;
#endif
      default: detail::batch_step_portable(blocks_.data(), nb, dt, out, live); break;
    }
    Status first = Status::Ok;
    for (std::size_t i = 0; i < n_; ++i) {
      if (live != nullptr && !live[i / kBatchBlock]) continue;
      status[i] = out[i];
      if (first == Status::Ok) first = out[i];
    }
    return first;
  }

  static detail::NonlinearBatchBlock& lane(std::vector<detail::NonlinearBatchBlock>& b, std::size_t i) noexcept {
    return b[i / kBatchBlock];
  }
  void put_coefficients(std::size_t i, const Model& m) noexcept {
    double k[detail::kNumBatchCoefs];
    detail::BatchAccess::coefficients(m, k);
    auto& b = lane(blocks_, i);
    for (int j = 0; j < detail::kNumBatchCoefs; ++j) b.k[j][i % kBatchBlock] = k[j];
    b.ready[i % kBatchBlock] = 1.0;
  }

  std::vector<detail::NonlinearBatchBlock> blocks_;
  std::vector<Model> models_;
  std::vector<unsigned char> live_;
  std::vector<Status> pad_;  // the statuses of every lane of every block, padding included
  std::vector<Status> run_status_;  // BatchRun's statuses of one step, one per lane
  std::size_t n_{0};

  friend struct BatchRun;
};

/// simulate() for every lane of a NonlinearBatch (integrate.hpp), without pose and forces, on one
/// shared time grid t[0..n-1]. Per lane i: x0[i], steer delta + i * n * 3 (n x 3, row-major), output
/// x_out + i * n * 4 (n x 4, row-major), result res[i] (status, rows, t_stop, crossing_row, h_max,
/// pole as simulate's). Lanes are independent: one lane's refusal or stop leaves the others running.
/// The lanes' models must be set (set_model); the batch's states and steers are overwritten. No
/// allocation (the per-lane step guards are the caller's `guards`, size() of them).
/// Returns InvalidArgument (nothing written) for null pointers, n = 0, a path not available, or a
/// theta_limit outside (0, kMaxHitchAngle]; InvalidTimeStep for a grid not finite and increasing
/// (nothing written); else Ok (each lane's outcome in res).
struct BatchRun {
  using Guard = detail::StepGuard<NonlinearModel<double>>;

  [[nodiscard]] static Status simulate(NonlinearBatch& b, Guard* guards, const State<>* x0, const double* t,
                                       std::size_t n, const double* delta, double* x_out, SimResult* res,
                                       SimOptions<double> opt = {}, BatchPath path = BatchPath::Auto) noexcept {
    const std::size_t N = b.size();
    if (N == 0 || guards == nullptr || x0 == nullptr || t == nullptr || n == 0 || delta == nullptr ||
        x_out == nullptr || res == nullptr || !batch_path_available(path))
      return Status::InvalidArgument;
    if (!(opt.theta_limit > 0.0) || !(opt.theta_limit <= kMaxHitchAngle)) return Status::InvalidArgument;
    double dt_max = 0;
    for (std::size_t k = 0; k < n; ++k) {
      if (!std::isfinite(t[k]) || (k > 0 && !(t[k] > t[k - 1]))) return Status::InvalidTimeStep;
      if (k > 0) dt_max = std::max(dt_max, t[k] - t[k - 1]);
    }
    using In = Input<>;
    auto row_input = [&](std::size_t i, std::size_t k) noexcept {
      const double* p = delta + (i * n + k) * 3;
      return In(p[0], p[1], p[2]);
    };
    auto row = [&](std::size_t i, std::size_t k) noexcept { return x_out + (i * n + k) * 4; };
    auto write = [&](std::size_t i, std::size_t k, const State<>& x) noexcept {
      for (int j = 0; j < 4; ++j) row(i, k)[j] = x[j];
    };
    // running lanes: flag per lane in `running`, per block in b.live_
    std::size_t alive = 0;
    for (std::size_t i = 0; i < N; ++i) {
      res[i] = SimResult{};
      guards[i] = Guard{};
      const NonlinearModel<double>& m = b.models_[i];
      Status s = b.blocks_[i / kBatchBlock].ready[i % kBatchBlock] == 1.0 ? Status::Ok : Status::InvalidParameter;
      // simulate()'s checks before the first step, in its order (check_sim_args, then the bound)
      if (s == Status::Ok) {
        const double* di = delta + i * n * 3;
        for (std::size_t k = 0; k < 3 * n && s == Status::Ok; ++k)
          if (!std::isfinite(di[k]) || !(std::abs(di[k]) < detail::kMaxSteer)) s = Status::InvalidInput;
      }
      if (s == Status::Ok && !x0[i].allFinite()) s = Status::InvalidState;
      if (s == Status::Ok && !(std::abs(x0[i][kTheta]) < opt.theta_limit)) s = Status::HitchAngleLimit;
      if (s == Status::Ok && n > 1) {
        s = guards[i].check(m, x0[i], row_input(i, 0), dt_max);
        if (s != Status::Ok) {
          res[i].h_max = guards[i].h_max();
          res[i].pole = guards[i].pole();
        }
      }
      if (s == Status::Ok) {
        write(i, 0, x0[i]);
        res[i].rows = 1;
        res[i].t_stop = t[0];
        (void)b.set_state(i, x0[i]);
        ++alive;
      }
      res[i].status = s;
    }
    auto stop = [&](std::size_t i, Status s) noexcept {
      res[i].status = s;
      --alive;
    };
    auto running = [&](std::size_t i) noexcept { return res[i].status == Status::Ok; };
    Status* st = b.run_status_.data();  // the statuses of one step (read for the lanes that run)
    for (std::size_t k = 0; k + 1 < n && alive > 0; ++k) {
      const double dt = t[k + 1] - t[k];
      for (std::size_t i = 0; i < N; ++i) {
        if (!running(i)) continue;
        const In dk = row_input(i, k);
        (void)b.set_input(i, dk);
        if (k > 0) {
          const Status g = guards[i].check(b.models_[i], b.state(i), dk, dt);
          if (g != Status::Ok) {
            stop(i, g);
            res[i].h_max = guards[i].h_max();
            res[i].pole = guards[i].pole();
          }
        }
      }
      for (std::size_t blk = 0; blk < b.blocks_.size(); ++blk) {
        unsigned char any = 0;
        for (std::size_t i = blk * kBatchBlock; i < std::min(N, (blk + 1) * kBatchBlock); ++i) any |= running(i);
        b.live_[blk] = any;
      }
      (void)b.step_lanes(dt, st, b.live_.data(), path);
      for (std::size_t i = 0; i < N; ++i) {
        if (!running(i)) continue;
        const Status s = st[i];
        const State<> xn = b.state(i);
        if (s == Status::HitchAngleLimit || (s == Status::Ok && !(std::abs(xn[kTheta]) < kMaxHitchAngle))) {
          // the crossing inside this step, by sub-steps of the lane's scalar model from the last row
          const double* xp = row(i, k);
          const State<> z(xp[0], xp[1], xp[2], xp[3]);
          double frac = 0;
          State<> zc;
          detail::hitch_crossing(b.models_[i], z, row_input(i, k), dt, opt.theta_limit, frac, zc);
          if (frac > 0.0) {
            write(i, k + 1, zc);
            res[i].rows = k + 2;
            res[i].t_stop = t[k] + frac * dt;
            res[i].crossing_row = true;
          }
          stop(i, Status::HitchAngleLimit);
          continue;
        }
        if (s != Status::Ok) { stop(i, s); continue; }
        write(i, k + 1, xn);
        res[i].rows = k + 2;
        res[i].t_stop = t[k + 1];
        if (!(std::abs(xn[kTheta]) <= opt.theta_limit)) stop(i, Status::HitchAngleLimit);
      }
    }
    return Status::Ok;
  }
};

}  // namespace hitchdyn

