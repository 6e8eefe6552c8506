// hitchdyn C interface over the header-only core. No allocation, no exceptions.
#include "hitchdyn/hitchdyn_c.h"

#include <hitchdyn/hitchdyn.hpp>

namespace {

using namespace hitchdyn;

Params<> to_params(const hd_params& c) noexcept {
  return Params<>{c.m1, c.Iz1, c.a1, c.b1, c.c, c.m2, c.Iz2, c.a2, c.b2, c.Cf, c.Cr, c.Ct};
}

void fill(hd_check* out, const Check& c) noexcept {
  if (out == nullptr) return;
  out->status = static_cast<int>(c.status);
  out->field = static_cast<int>(c.field);
  out->value = c.value;
  out->bound = c.bound;
}

// Build the model of m's kind and call f(model); the model is rebuilt from the plain struct
// (a copy of the parameters, plus the 4x4 A, B for the linear model).
template <class F>
hd_status dispatch(const hd_model* m, F&& f) noexcept {
  if (m == nullptr || m->ready != 1) return HD_INVALID_ARGUMENT;
  const Params<> p = to_params(m->p);
  Status s;
  switch (m->kind) {
    case HD_MODEL_LINEAR: { LinearModel<> md; s = md.init(p, m->u); if (s == Status::Ok) s = f(md); break; }
    case HD_MODEL_NONLINEAR: { NonlinearModel<> md; s = md.init(p, m->u); if (s == Status::Ok) s = f(md); break; }
    case HD_MODEL_EXACT: { ExactModel<> md; s = md.init(p, m->u); if (s == Status::Ok) s = f(md); break; }
    default: return HD_INVALID_ARGUMENT;
  }
  return static_cast<hd_status>(s);
}

}  // namespace

extern "C" {

const char* hd_status_message(int status) { return status_message(static_cast<Status>(status)); }

const char* hd_field_name(int field) {
  if (field < 0 || field > static_cast<int>(Field::u)) return "?";
  return hitchdyn::field_name(static_cast<Field>(field));
}

hd_status hd_validate(const hd_params* p, double u, hd_check* check) {
  if (p == nullptr) return HD_INVALID_ARGUMENT;
  Check c = validate(to_params(*p));
  if (c) c = validate_speed(u);
  fill(check, c);
  return static_cast<hd_status>(c.status);
}

hd_status hd_model_init(hd_model* m, int kind, const hd_params* p, double u, hd_check* check) {
  if (m == nullptr || p == nullptr) return HD_INVALID_ARGUMENT;
  if (kind < HD_MODEL_LINEAR || kind > HD_MODEL_EXACT) return HD_INVALID_ARGUMENT;
  const hd_status s = hd_validate(p, u, check);
  if (s != HD_OK) return s;
  m->kind = kind;
  m->u = u;
  m->p = *p;
  m->ready = 1;
  return HD_OK;
}

hd_status hd_derivatives(const hd_model* m, const double x[4], const double delta[3], double xdot[4]) {
  if (x == nullptr || delta == nullptr || xdot == nullptr) return HD_INVALID_ARGUMENT;
  return dispatch(m, [&](const auto& md) noexcept {
    State<> out;
    const Status s = md.derivatives(Eigen::Map<const State<>>(x), Eigen::Map<const Input<>>(delta), out);
    if (s == Status::Ok) {
      Eigen::Map<State<>> dst(xdot);
      dst = out;
    }
    return s;
  });
}

hd_status hd_step(const hd_model* m, const double x[4], const double delta[3], double dt, double x_next[4]) {
  if (x == nullptr || delta == nullptr || x_next == nullptr) return HD_INVALID_ARGUMENT;
  return dispatch(m, [&](const auto& md) noexcept {
    State<> out;
    const Status s = rk4_step(md, State<>(Eigen::Map<const State<>>(x)), Input<>(Eigen::Map<const Input<>>(delta)), dt, out);
    if (s == Status::Ok) {
      Eigen::Map<State<>> dst(x_next);
      dst = out;
    }
    return s;
  });
}

hd_status hd_jacobians(const hd_model* m, const double x[4], const double delta[3], double J_x[16], double J_delta[12]) {
  if (x == nullptr || delta == nullptr || J_x == nullptr || J_delta == nullptr) return HD_INVALID_ARGUMENT;
  return dispatch(m, [&](const auto& md) noexcept {
    StateMatrix<> A;
    InputMatrix<> B;
    const Status s = md.jacobians(Eigen::Map<const State<>>(x), Eigen::Map<const Input<>>(delta), A, B);
    if (s == Status::Ok) {
      Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> jx(J_x);
      Eigen::Map<Eigen::Matrix<double, 4, 3, Eigen::RowMajor>> jd(J_delta);
      jx = A;
      jd = B;
    }
    return s;
  });
}

hd_status hd_equilibrium(const hd_model* m, const double delta[3], double x[4], double* s_fold) {
  if (delta == nullptr || x == nullptr) return HD_INVALID_ARGUMENT;
  return dispatch(m, [&](const auto& md) noexcept {
    State<> out;
    EquilibriumInfo info;
    const Status s = equilibrium(md, Input<>(Eigen::Map<const Input<>>(delta)), out, &info);
    if (s == Status::Ok) {
      Eigen::Map<State<>> dst(x);
      dst = out;
    }
    if (s == Status::NoEquilibrium && s_fold != nullptr) *s_fold = info.s_fold;
    return s;
  });
}

}  // extern "C"
