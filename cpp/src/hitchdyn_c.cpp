// hitchdyn C interface over the header-only core. No allocation, no exceptions.
#include "hitchdyn/hitchdyn_c.h"

#include <cstdint>
#include <new>
#include <type_traits>

#include <hitchdyn/controller.hpp>
#include <hitchdyn/estimator.hpp>
#include <hitchdyn/equilibrium.hpp>
#include <hitchdyn/integrate.hpp>
#include <hitchdyn/models.hpp>

namespace {

using namespace hitchdyn;

// The C constants are the C++ values: statuses (both from status_list.h), fields, model kinds and
// the controller's check items.
#define HD_CHECK_STATUS(name, c_name, value, message)                                  \
  static_assert(static_cast<int>(HD_##c_name) == static_cast<int>(Status::name) &&    \
                    static_cast<int>(Status::name) == (value),                          \
                "HD_" #c_name " differs from hitchdyn::Status::" #name);
HD_STATUS_LIST(HD_CHECK_STATUS)
#undef HD_CHECK_STATUS
static_assert(HD_STATUS_COUNT == kStatusCount, "HD_STATUS_COUNT differs from kStatusCount");

#define HD_CHECK_FIELD(name, c_name, value, text)                                            \
  static_assert(static_cast<int>(HD_FIELD_##c_name) == static_cast<int>(Field::name) &&       \
                    static_cast<int>(Field::name) == (value),                                  \
                "HD_FIELD_" #c_name " differs from hitchdyn::Field::" #name);
HD_FIELD_LIST(HD_CHECK_FIELD)
#undef HD_CHECK_FIELD
static_assert(HD_MODEL_LINEAR == static_cast<int>(ModelKind::Linear) &&
                  HD_MODEL_NONLINEAR == static_cast<int>(ModelKind::Nonlinear) &&
                  HD_MODEL_EXACT == static_cast<int>(ModelKind::Exact),
              "hd_model_kind differs from hitchdyn::ModelKind");
using Item = ControllerCheck::Item;
constexpr bool same(int c, Item i) { return c == static_cast<int>(i); }
static_assert(same(HD_ITEM_NONE, Item::None) && same(HD_ITEM_SIZE, Item::Size) && same(HD_ITEM_SPEED, Item::Speed) &&
                  same(HD_ITEM_GAIN, Item::Gain) && same(HD_ITEM_TS, Item::Ts) &&
                  same(HD_ITEM_MAX_ANGLE, Item::MaxAngle) && same(HD_ITEM_MAX_RATE, Item::MaxRate) &&
                  same(HD_ITEM_PARAMS, Item::Params) && same(HD_ITEM_REFERENCE, Item::Reference),
              "hd_controller_item differs from hitchdyn::ControllerCheck::Item");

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

}  // namespace

namespace hitchdyn::detail {

// The C interface validates (p, u) once, in hd_model_init; each call sets the model up again from
// the struct without validating it again.
struct ModelAccess {
  template <class Model>
  static Status init_validated(Model& m, const Params<typename Model::Scalar>& p, typename Model::Scalar u) noexcept {
    return static_cast<ModelBase<Model>&>(m).init_validated(p, u);
  }
};

}  // namespace hitchdyn::detail

namespace {

// Set up the model of m's kind from the plain struct (its data for the linear and nonlinear model
// come from the parameters) and call f(model). A struct that hd_model_init did not set up (ready
// not 1, or a kind out of range) is refused.
template <class F>
hd_status dispatch(const hd_model* m, F&& f) noexcept {
  if (m == nullptr || m->ready != 1) return HD_INVALID_ARGUMENT;
  const Params<> p = to_params(m->p);
  auto run = [&](auto md) noexcept {
    const Status s = detail::ModelAccess::init_validated(md, p, m->u);
    return static_cast<hd_status>(s == Status::Ok ? f(md) : s);
  };
  switch (m->kind) {
    case HD_MODEL_LINEAR: return run(LinearModel<>{});
    case HD_MODEL_NONLINEAR: return run(NonlinearModel<>{});
    case HD_MODEL_EXACT: return run(ExactModel<>{});
    default: return HD_INVALID_ARGUMENT;
  }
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

hd_status hd_nominal(hd_params* p) {
  if (p == nullptr) return HD_INVALID_ARGUMENT;
  const Params<> n = nominal<>();
  *p = hd_params{n.m1, n.Iz1, n.a1, n.b1, n.c, n.m2, n.Iz2, n.a2, n.b2, n.Cf, n.Cr, n.Ct};
  return HD_OK;
}

hd_status hd_model_init(hd_model* m, int kind, const hd_params* p, double u, hd_check* check) {
  if (m == nullptr || p == nullptr) return HD_INVALID_ARGUMENT;
  if (kind < HD_MODEL_LINEAR || kind > HD_MODEL_EXACT) return HD_INVALID_ARGUMENT;
  hd_status s = hd_validate(p, u, check);
  if (s != HD_OK) return s;
  // the model's own setup, once: valid parameters too extreme for double precision are refused here
  const hd_model trial{kind, 1, u, *p};
  s = dispatch(&trial, [](const auto&) noexcept { return Status::Ok; });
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

// ---- core objects held in a C handle's storage ---------------------------------------------------
namespace {

/// A handle's storage is aligned for Obj.
template <class Obj>
bool aligned_for(const void* storage) noexcept {
  return reinterpret_cast<std::uintptr_t>(storage) % alignof(Obj) == 0;
}

/// The Obj held in handle h's storage (constructed there by set_up_in).
template <class Obj, class Handle>
Obj* held(Handle* h) noexcept { return std::launder(reinterpret_cast<Obj*>(h->storage_)); }
template <class Obj, class Handle>
const Obj* held(const Handle* h) noexcept { return std::launder(reinterpret_cast<const Obj*>(h->storage_)); }

/// Sets up the Obj of handle h by init(Obj&): a ready handle's object is set up again (its init
/// leaves it as it was on failure); otherwise one is constructed in the storage first, and the
/// handle is marked ready once init succeeds.
template <class Obj, class Handle, class Init>
Status set_up_in(Handle* h, Init&& init) noexcept {
  if (h->ready == 1) return init(*held<Obj>(h));
  Obj* o = ::new (static_cast<void*>(h->storage_)) Obj();
  const Status s = init(*o);
  if (s == Status::Ok) h->ready = 1;
  return s;
}

}  // namespace

// ---- controller ---------------------------------------------------------------------------------
namespace {

using Ctl = hitchdyn::Controller<double>;
static_assert(sizeof(Ctl) <= HD_CONTROLLER_STORAGE, "hd_controller storage too small for Controller<double>");
static_assert(alignof(Ctl) <= 64, "hd_controller storage alignment too small for Controller<double>");
static_assert(hitchdyn::kMaxSchedule == HD_MAX_SCHEDULE, "HD_MAX_SCHEDULE differs from kMaxSchedule");
static_assert(std::is_trivially_destructible<Ctl>::value, "Controller must need no destructor in C storage");

bool aligned(const void* p) noexcept { return aligned_for<Ctl>(p); }
Ctl* controller_of(hd_controller* c) noexcept { return held<Ctl>(c); }
const Ctl* controller_of(const hd_controller* c) noexcept { return held<Ctl>(c); }

}  // namespace

extern "C" {

hd_status hd_controller_init(hd_controller* c, const hd_params* p, const hd_gain_point* schedule, int n,
                             const hd_controller_limits* limits, hd_controller_check* check) {
  if (c == nullptr || p == nullptr || schedule == nullptr || limits == nullptr || !aligned(c->storage_))
    return HD_INVALID_ARGUMENT;
  if (n < 1 || n > HD_MAX_SCHEDULE) {
    if (check != nullptr) *check = hd_controller_check{HD_INVALID_ARGUMENT, -1, HD_ITEM_SIZE, double(n), hd_check{}};
    return HD_INVALID_ARGUMENT;
  }
  GainPoint<> sched[kMaxSchedule];
  for (int i = 0; i < n; ++i) {
    const hd_gain_point& g = schedule[i];
    sched[i].u = g.u;
    sched[i].Kx << g.Kx[0], g.Kx[1], g.Kx[2], g.Kx[3];
    sched[i].Kref << g.Kref[0], g.Kref[1];
    sched[i].Kff = g.Kff;
  }
  const ControllerLimits<> lim{limits->Ts, limits->max_angle, limits->max_rate};
  ControllerCheck chk;
  const Params<> pp = to_params(*p);
  const Status s = set_up_in<Ctl>(c, [&](Ctl& ctl) noexcept { return ctl.init(pp, sched, n, lim, &chk); });
  if (check != nullptr) {
    check->status = static_cast<int>(chk.status);
    check->index = chk.index;
    check->which = static_cast<int>(chk.which);
    check->value = chk.value;
    fill(&check->params, chk.params);
  }
  return static_cast<hd_status>(s);
}

hd_status hd_controller_reset(hd_controller* c) {
  if (c == nullptr || !aligned(c->storage_)) return HD_INVALID_ARGUMENT;
  if (c->ready != 1) return HD_INVALID_PARAMETER;
  controller_of(c)->reset();
  return HD_OK;
}

hd_status hd_controller_tick(hd_controller* c, const double x[4], double delta_f, double u, double* delta_r) {
  if (c == nullptr || x == nullptr || delta_r == nullptr || !aligned(c->storage_)) return HD_INVALID_ARGUMENT;
  if (c->ready != 1) {
    *delta_r = 0.0;
    return HD_INVALID_PARAMETER;
  }
  double cmd = 0.0;
  const Status s = controller_of(c)->tick(State<>(x[0], x[1], x[2], x[3]), delta_f, u, cmd);
  *delta_r = cmd;
  return static_cast<hd_status>(s);
}

hd_status hd_controller_reference(const hd_controller* c, double x_ref[2]) {
  if (c == nullptr || x_ref == nullptr || !aligned(c->storage_)) return HD_INVALID_ARGUMENT;
  if (c->ready != 1) return HD_INVALID_PARAMETER;
  const auto& xr = controller_of(c)->reference_state();
  x_ref[0] = xr[0];
  x_ref[1] = xr[1];
  return HD_OK;
}

}  // extern "C"

// ---- estimator ----------------------------------------------------------------------------------
namespace {

using Est = hitchdyn::Estimator<double>;
static_assert(sizeof(Est) <= HD_ESTIMATOR_STORAGE, "hd_estimator storage too small for Estimator<double>");
static_assert(alignof(Est) <= 64, "hd_estimator storage alignment too small for Estimator<double>");
static_assert(std::is_trivially_destructible<Est>::value, "Estimator must need no destructor in C storage");
static_assert(HD_MAX_ESTIMATOR_STATES == hitchdyn::kMaxEstimatorStates &&
                  HD_MAX_ESTIMATOR_MEASUREMENTS == hitchdyn::kMaxEstimatorMeasurements &&
                  HD_MAX_ESTIMATOR_SCHEDULE == hitchdyn::kMaxEstimatorSchedule &&
                  HD_ESTIMATOR_SUBSETS == hitchdyn::kEstimatorSubsets,
              "hd_estimator sizes differ from the core's");
static_assert(HD_EST_ITEM_SIZE == static_cast<int>(EstimatorCheck::Item::Size) &&
                  HD_EST_ITEM_SPEED == static_cast<int>(EstimatorCheck::Item::Speed) &&
                  HD_EST_ITEM_MATRIX == static_cast<int>(EstimatorCheck::Item::Matrix) &&
                  HD_EST_ITEM_GATE == static_cast<int>(EstimatorCheck::Item::Gate),
              "hd_estimator_item differs from hitchdyn::EstimatorCheck::Item");

Est* estimator_of(hd_estimator* e) noexcept { return held<Est>(e); }
const Est* estimator_of(const hd_estimator* e) noexcept { return held<Est>(e); }
bool est_aligned(const void* p) noexcept { return aligned_for<Est>(p); }

void load_point(const hd_estimator_point& a, EstimatorPoint<>& q) noexcept {
  constexpr int N = kMaxEstimatorStates, M = kMaxEstimatorMeasurements;
  q.u = a.u;
  for (int i = 0; i < N; ++i) {
    for (int j = 0; j < N; ++j) q.Ad(i, j) = a.Ad[i][j];
    q.Bd(i, 0) = a.Bd[i][0];
    q.Bd(i, 1) = a.Bd[i][1];
  }
  for (int i = 0; i < M; ++i) {
    for (int j = 0; j < N; ++j) q.C(i, j) = a.C[i][j];
    q.D(i, 0) = a.D[i][0];
    q.D(i, 1) = a.D[i][1];
    q.S_diag[i] = a.S_diag[i];
  }
  for (int s = 0; s < kEstimatorSubsets; ++s) {
    for (int i = 0; i < N; ++i)
      for (int j = 0; j < M; ++j) q.K[s](i, j) = a.K[s][i][j];
    for (int i = 0; i < M; ++i)
      for (int j = 0; j < M; ++j) q.Sinv[s](i, j) = a.Sinv[s][i][j];
  }
}

}  // namespace

extern "C" {

hd_status hd_estimator_init(hd_estimator* e, const hd_estimator_point* points, int n_points, int n, int m,
                            const double* gate, hd_estimator_check* check) {
  if (e == nullptr || points == nullptr || !est_aligned(e->storage_)) return HD_INVALID_ARGUMENT;
  EstimatorOptions<> opt;
  if (gate != nullptr)
    for (int j = 0; j < kMaxEstimatorMeasurements; ++j) opt.gate[j] = gate[j];
  // the points are converted one at a time (no copy of the whole schedule on the stack)
  const int np_ = (n_points >= 1 && n_points <= kMaxEstimatorSchedule) ? n_points : 0;
  auto load = [points, np_](int i, EstimatorPoint<>& q) noexcept {
    if (i < np_) load_point(points[i], q);
  };
  EstimatorCheck chk;
  const Status s = set_up_in<Est>(e, [&](Est& est) noexcept { return est.init_from(load, n_points, n, m, opt, &chk); });
  if (check != nullptr) *check = hd_estimator_check{static_cast<int>(chk.status), chk.index, static_cast<int>(chk.which), chk.value};
  return static_cast<hd_status>(s);
}

hd_status hd_estimator_reset(hd_estimator* e, const double* x0) {
  if (e == nullptr || !est_aligned(e->storage_)) return HD_INVALID_ARGUMENT;
  if (e->ready != 1) return HD_INVALID_PARAMETER;
  if (x0 == nullptr) {
    estimator_of(e)->reset();
    return HD_OK;
  }
  return static_cast<hd_status>(estimator_of(e)->reset(x0));
}

hd_status hd_estimator_update(hd_estimator* e, const double* y, unsigned valid, const double d[2], double u,
                              double* x_hat, unsigned* rejected) {
  if (e == nullptr || d == nullptr || x_hat == nullptr || !est_aligned(e->storage_)) return HD_INVALID_ARGUMENT;
  if (e->ready != 1) return HD_INVALID_PARAMETER;
  std::uint32_t rej = 0;
  const Status s = estimator_of(e)->update(y, static_cast<std::uint32_t>(valid), d, u, x_hat, &rej);
  if (rejected != nullptr && (s == Status::Ok || s == Status::MeasurementRejected)) *rejected = rej;
  return static_cast<hd_status>(s);
}

hd_status hd_estimator_state(const hd_estimator* e, double* x) {
  if (e == nullptr || x == nullptr || !est_aligned(e->storage_)) return HD_INVALID_ARGUMENT;
  if (e->ready != 1) return HD_INVALID_PARAMETER;
  const Est* est = estimator_of(e);
  for (int i = 0; i < est->states(); ++i) x[i] = est->state()[i];
  return HD_OK;
}

}  // extern "C"
