// bench: a counting scalar. `Counted` wraps a double and tallies every + - * / and every sqrt,
// sin, cos, atan2 (and the few other libm calls the core uses) it goes through. Running a
// templated kernel once with T = Counted gives its exact operation count as the code is written
// (before any compiler contraction into FMAs or common-subexpression elimination), including the
// cost of the input checks (Eigen's allFinite() is x - x, one subtraction per entry).
#pragma once

// Include this header before any Eigen header: Eigen's numext functions find the std:: overloads
// below only if they are declared before Eigen's templates are defined.
#include <cmath>
#include <cstdint>

namespace hdbench {

struct OpCount {
  std::int64_t add{0};    ///< + and - (unary minus is not counted: it is a sign flip)
  std::int64_t mul{0};
  std::int64_t div{0};
  std::int64_t sqrt{0};
  std::int64_t trig{0};   ///< sin, cos, tan
  std::int64_t atan2{0};  ///< atan2 and atan (the tyres' slip angles, the magic formula)
  std::int64_t other{0};  ///< log, exp, pow, frexp, ldexp
  std::int64_t flops() const noexcept { return add + mul + div + sqrt; }
  std::int64_t transcendental() const noexcept { return trig + atan2 + other; }
};

inline OpCount& ops() noexcept {
  static OpCount c;
  return c;
}
inline void reset_ops() noexcept { ops() = OpCount{}; }

struct Counted {
  double v{0.0};
  constexpr Counted() noexcept = default;
  constexpr Counted(double x) noexcept : v(x) {}  // NOLINT: implicit, like a double literal
  constexpr explicit operator double() const noexcept { return v; }
  explicit operator int() const noexcept { return static_cast<int>(v); }
  explicit operator long() const noexcept { return static_cast<long>(v); }

  Counted& operator+=(const Counted& o) noexcept { ++ops().add; v += o.v; return *this; }
  Counted& operator-=(const Counted& o) noexcept { ++ops().add; v -= o.v; return *this; }
  Counted& operator*=(const Counted& o) noexcept { ++ops().mul; v *= o.v; return *this; }
  Counted& operator/=(const Counted& o) noexcept { ++ops().div; v /= o.v; return *this; }
  Counted operator-() const noexcept { return Counted(-v); }
  Counted operator+() const noexcept { return *this; }

  friend Counted operator+(Counted a, const Counted& b) noexcept { return a += b; }
  friend Counted operator-(Counted a, const Counted& b) noexcept { return a -= b; }
  friend Counted operator*(Counted a, const Counted& b) noexcept { return a *= b; }
  friend Counted operator/(Counted a, const Counted& b) noexcept { return a /= b; }
  friend bool operator<(const Counted& a, const Counted& b) noexcept { return a.v < b.v; }
  friend bool operator>(const Counted& a, const Counted& b) noexcept { return a.v > b.v; }
  friend bool operator<=(const Counted& a, const Counted& b) noexcept { return a.v <= b.v; }
  friend bool operator>=(const Counted& a, const Counted& b) noexcept { return a.v >= b.v; }
  friend bool operator==(const Counted& a, const Counted& b) noexcept { return a.v == b.v; }
  friend bool operator!=(const Counted& a, const Counted& b) noexcept { return a.v != b.v; }
};

}  // namespace hdbench

// The core calls std::cos etc. qualified, so the overloads have to be visible as std:: names.
namespace std {
inline hdbench::Counted sin(const hdbench::Counted& x) noexcept { ++hdbench::ops().trig; return std::sin(x.v); }
inline hdbench::Counted cos(const hdbench::Counted& x) noexcept { ++hdbench::ops().trig; return std::cos(x.v); }
inline hdbench::Counted tan(const hdbench::Counted& x) noexcept { ++hdbench::ops().trig; return std::tan(x.v); }
inline hdbench::Counted atan2(const hdbench::Counted& y, const hdbench::Counted& x) noexcept {
  ++hdbench::ops().atan2;
  return std::atan2(y.v, x.v);
}
inline hdbench::Counted atan(const hdbench::Counted& x) noexcept { ++hdbench::ops().atan2; return std::atan(x.v); }
inline hdbench::Counted sqrt(const hdbench::Counted& x) noexcept { ++hdbench::ops().sqrt; return std::sqrt(x.v); }
inline hdbench::Counted log(const hdbench::Counted& x) noexcept { ++hdbench::ops().other; return std::log(x.v); }
inline hdbench::Counted exp(const hdbench::Counted& x) noexcept { ++hdbench::ops().other; return std::exp(x.v); }
inline hdbench::Counted abs(const hdbench::Counted& x) noexcept { return std::abs(x.v); }
inline hdbench::Counted fabs(const hdbench::Counted& x) noexcept { return std::abs(x.v); }
inline hdbench::Counted ldexp(const hdbench::Counted& x, int e) noexcept { ++hdbench::ops().other; return std::ldexp(x.v, e); }
inline bool isfinite(const hdbench::Counted& x) noexcept { return std::isfinite(x.v); }
inline bool isnan(const hdbench::Counted& x) noexcept { return std::isnan(x.v); }
inline bool isinf(const hdbench::Counted& x) noexcept { return std::isinf(x.v); }
}  // namespace std

#include <Eigen/Core>

namespace Eigen {
template <>
struct NumTraits<hdbench::Counted> : NumTraits<double> {
  using Real = hdbench::Counted;
  using NonInteger = hdbench::Counted;
  using Nested = hdbench::Counted;
  using Literal = hdbench::Counted;
  enum { IsComplex = 0, IsInteger = 0, IsSigned = 1, RequireInitialization = 1, ReadCost = 1, AddCost = 1, MulCost = 1 };
  static inline Real epsilon() { return Real(NumTraits<double>::epsilon()); }
  static inline Real dummy_precision() { return Real(NumTraits<double>::dummy_precision()); }
  static inline Real highest() { return Real(NumTraits<double>::highest()); }
  static inline Real lowest() { return Real(NumTraits<double>::lowest()); }
  static inline Real infinity() { return Real(NumTraits<double>::infinity()); }
  static inline Real quiet_NaN() { return Real(NumTraits<double>::quiet_NaN()); }
};
}  // namespace Eigen
