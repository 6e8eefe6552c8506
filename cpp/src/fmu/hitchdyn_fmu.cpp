// hitchdyn's plant as an FMI 2.0 FMU, Model Exchange and Co-Simulation in one shared library, over
// the C interface (hitchdyn_c.h): hd_model_init validates the parameter set, hd_derivatives gives
// the continuous states' rates (Model Exchange), hd_step advances one RK4 step per communication
// step (Co-Simulation), checked first against RK4's stability region at the current point
// (hd_jacobians and rk4_max_step, as hitchdyn::simulate checks its steps).
//
// Variables (value references, per type; hitchdyn.fmu writes the same table into modelDescription.xml):
//   Real     0..11  the parameter set m1, Iz1, a1, b1, c, m2, Iz2, a2, b2, Cf, Cr, Ct (SI)
//            12     u, the forward speed [m/s]
//            13..15 inputs delta_f, delta_r, delta_t [rad]
//            16..19 outputs and continuous states v [m/s], r [rad/s], phi [rad/s], theta [rad]
//            20     output a_y = v_dot + u r [m/s^2], the lateral acceleration of the vehicle CG
//            21     output r2 = r + phi [rad/s], the trailer yaw rate
//            22..25 the states' derivatives
//   Integer  0      model: 0 linear, 1 nonlinear, 2 exact (hd_model_kind)
// The parameters' and states' start values, the set the FMU was exported with, come from
// resources/hitchdyn_start.txt ("name value" lines), written by hitchdyn.fmu.export.
//
// Everything an instance holds lives in one block from the importer's allocateMemory; no exception
// and no C++ runtime call (the library is compiled without exceptions, like hitchdyn_c).
#include <cmath>
#include <complex>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

#include <Eigen/Core>

#include "fmi2_api.h"
#include "fmu_common.hpp"
#include "hitchdyn/hitchdyn_c.h"
#include "hitchdyn/integrate.hpp"

namespace {

constexpr int kParams = 12;
constexpr fmi2ValueReference kVrU = 12, kVrDelta = 13, kVrX = 16, kVrAy = 20, kVrR2 = 21, kVrDx = 22;
constexpr fmi2ValueReference kRealCount = 26;
constexpr fmi2ValueReference kIntModel = 0;

const char* const kParamNames[kParams] = {"m1", "Iz1", "a1", "b1", "c", "m2", "Iz2", "a2", "b2", "Cf", "Cr", "Ct"};
const char* const kStateNames[4] = {"v", "r", "phi", "theta"};
const char* const kModelNames[3] = {"linear", "nonlinear", "exact"};

using hd_fmu::Mode;

// What an instance starts from (and fmi2Reset returns to).
struct Start {
  double p[kParams];
  double u;
  double x[4];
  int kind;
};

struct Instance {
  fmi2CallbackFunctions cb;
  char name[128];
  fmi2Type type;
  bool logging;
  Mode mode;
  Start start;
  double p[kParams];
  double u;
  int kind;
  double delta[3];
  double x[4];
  double time;
  hd_model model;
  bool model_ready;  // model set up from p, u and kind (they cannot change after initialization)
};

void fmu_log(const Instance* c, fmi2Status st, const char* category, const char* fmt, ...) __attribute__((format(printf, 4, 5)));

void fmu_log(const Instance* c, fmi2Status st, const char* category, const char* fmt, ...) {
  if (c == nullptr) return;
  va_list ap;
  va_start(ap, fmt);
  hd_fmu::vlog(c->cb, c->name, c->logging, st, category, fmt, ap);
  va_end(ap);
}

fmi2Status fail(Instance* c, const char* fmt_what, const char* detail) {
  fmu_log(c, fmi2Error, "logStatusError", "%s: %s", fmt_what, detail);
  return fmi2Error;
}

// ---- start values from resources/hitchdyn_start.txt ----------------------------------------------

// Reads every name of the start table; false (with *why) unless each is given once, as a finite number.
bool read_start(const char* resources_uri, Start& st, char* why, std::size_t nwhy) {
  char path[4096];
  if (!hd_fmu::uri_to_path(resources_uri, path, sizeof path - 32)) {
    std::snprintf(why, nwhy, "the resource location '%.200s' is not a local file URI", resources_uri ? resources_uri : "(null)");
    return false;
  }
  std::size_t len = std::strlen(path);
  if (len > 0 && path[len - 1] == '/') path[--len] = '\0';
  std::strcat(path, "/hitchdyn_start.txt");
  std::FILE* f = std::fopen(path, "r");
  if (f == nullptr) {
    std::snprintf(why, nwhy, "cannot read the start values (resources/hitchdyn_start.txt)");
    return false;
  }
  bool seen_p[kParams] = {}, seen_x[4] = {}, seen_u = false, seen_kind = false;
  char line[256];
  bool ok = true;
  while (ok && std::fgets(line, sizeof line, f) != nullptr) {
    char key[32];
    char num[128];
    if (line[0] == '#' || line[0] == '\n') continue;
    if (std::sscanf(line, "%31s %127s", key, num) != 2) { ok = false; break; }
    char* end = nullptr;
    const double v = std::strtod(num, &end);
    if (end == num || *end != '\0' || !std::isfinite(v)) {
      std::snprintf(why, nwhy, "start value of %s is not a finite number: '%s'", key, num);
      std::fclose(f);
      return false;
    }
    bool known = false;
    for (int i = 0; i < kParams; ++i)
      if (std::strcmp(key, kParamNames[i]) == 0) { st.p[i] = v; seen_p[i] = known = true; }
    for (int i = 0; i < 4; ++i)
      if (std::strcmp(key, kStateNames[i]) == 0) { st.x[i] = v; seen_x[i] = known = true; }
    if (std::strcmp(key, "u") == 0) { st.u = v; seen_u = known = true; }
    if (std::strcmp(key, "model") == 0) {
      if (!(v == 0.0 || v == 1.0 || v == 2.0)) ok = false;
      st.kind = static_cast<int>(v);
      seen_kind = known = true;
    }
    if (!known) ok = false;
  }
  std::fclose(f);
  for (bool b : seen_p) ok = ok && b;
  for (bool b : seen_x) ok = ok && b;
  ok = ok && seen_u && seen_kind;
  if (!ok) std::snprintf(why, nwhy, "resources/hitchdyn_start.txt does not hold the start table (model, the 12 fields, u, v, r, phi, theta)");
  return ok;
}

// ---- the model -----------------------------------------------------------------------------------

// Sets the model up from p, u and kind once; on a refusal logs the field, its value and its bound.
fmi2Status set_up(Instance* c) {
  if (c->model_ready) return fmi2OK;
  const hd_params hp{c->p[0], c->p[1], c->p[2], c->p[3], c->p[4], c->p[5],
                     c->p[6], c->p[7], c->p[8], c->p[9], c->p[10], c->p[11]};
  hd_check chk{};
  const hd_status s = hd_model_init(&c->model, c->kind, &hp, c->u, &chk);
  if (s == HD_OK) {
    c->model_ready = true;
    return fmi2OK;
  }
  if (s == HD_INVALID_PARAMETER || s == HD_INVALID_SPEED) {
    const bool is_b2 = chk.field == HD_FIELD_B2;
    const bool is_u = chk.field == HD_FIELD_U;
    fmu_log(c, fmi2Error, "logStatusError", "parameter %s = %.17g refused (%s): it must be %s %.17g%s", hd_field_name(chk.field),
        chk.value, hd_status_message(s), is_u ? ">=" : ">", chk.bound,
        is_b2 ? " (-a2: l2 = a2 + b2 must be > 0)" : (is_u ? " m/s" : ""));
  } else {
    fmu_log(c, fmi2Error, "logStatusError", "the parameter set was refused: %s", hd_status_message(s));
  }
  return fmi2Error;
}

// The real variable vr's value (outputs a_y and the derivatives computed at the current point).
fmi2Status get_real(Instance* c, fmi2ValueReference vr, double& out) {
  if (vr < kParams) { out = c->p[vr]; return fmi2OK; }
  if (vr == kVrU) { out = c->u; return fmi2OK; }
  if (vr >= kVrDelta && vr < kVrDelta + 3) { out = c->delta[vr - kVrDelta]; return fmi2OK; }
  if (vr >= kVrX && vr < kVrX + 4) { out = c->x[vr - kVrX]; return fmi2OK; }
  if (vr == kVrR2) { out = c->x[1] + c->x[2]; return fmi2OK; }
  if (vr == kVrAy || (vr >= kVrDx && vr < kVrDx + 4)) {
    if (set_up(c) != fmi2OK) return fmi2Error;
    double xd[4];
    const hd_status s = hd_derivatives(&c->model, c->x, c->delta, xd);
    if (s != HD_OK) {
      fmu_log(c, fmi2Error, "logStatusError", "the model refused the point at t = %.17g s: %s", c->time, hd_status_message(s));
      return fmi2Error;
    }
    out = vr == kVrAy ? xd[0] + c->u * c->x[1] : xd[vr - kVrDx];
    return fmi2OK;
  }
  fmu_log(c, fmi2Error, "logStatusError", "fmi2GetReal: no real variable has value reference %u", vr);
  return fmi2Error;
}

fmi2Status set_real(Instance* c, fmi2ValueReference vr, double v) {
  const bool before_init = c->mode == Mode::Instantiated || c->mode == Mode::Initialization;
  if (vr <= kVrU || (vr >= kVrX && vr < kVrX + 4)) {
    const char* name = vr < kParams ? kParamNames[vr] : (vr == kVrU ? "u" : kStateNames[vr - kVrX]);
    if (!before_init) {
      fmu_log(c, fmi2Error, "logStatusError", "fmi2SetReal: %s can be set only before fmi2ExitInitializationMode", name);
      return fmi2Error;
    }
    if (vr < kParams) c->p[vr] = v;
    else if (vr == kVrU) c->u = v;
    else c->x[vr - kVrX] = v;
    if (vr <= kVrU) c->model_ready = false;  // set up again, and validated, with the new value
    return fmi2OK;
  }
  if (vr >= kVrDelta && vr < kVrDelta + 3) {
    c->delta[vr - kVrDelta] = v;
    return fmi2OK;
  }
  fmu_log(c, fmi2Error, "logStatusError", "fmi2SetReal: value reference %u is not a settable real variable", vr);
  return fmi2Error;
}

Instance* inst(fmi2Component c) { return static_cast<Instance*>(c); }

void reset_to_start(Instance* c) {
  std::memcpy(c->p, c->start.p, sizeof c->p);
  std::memcpy(c->x, c->start.x, sizeof c->x);
  c->u = c->start.u;
  c->kind = c->start.kind;
  c->delta[0] = c->delta[1] = c->delta[2] = 0.0;
  c->time = 0.0;
  c->model_ready = false;
  c->mode = Mode::Instantiated;
}

// A call made in a mode it does not belong to.
fmi2Status wrong_mode(Instance* c, const char* fn) {
  fmu_log(c, fmi2Error, "logStatusError", "%s is not allowed in the current state of the FMU", fn);
  return fmi2Error;
}

}  // namespace

fmi2Status hd_fmu::unsupported(fmi2Component c, const char* fn) { return fail(inst(c), fn, "not supported"); }

extern "C" {

HD_FMI2_EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }
HD_FMI2_EXPORT const char* fmi2GetVersion(void) { return "2.0"; }

HD_FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t, const fmi2String[]) {
  if (c == nullptr) return fmi2Error;
  inst(c)->logging = on != fmi2False;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String, fmi2String resources,
                                              const fmi2CallbackFunctions* cb, fmi2Boolean, fmi2Boolean logging) {
  if (cb == nullptr || cb->allocateMemory == nullptr || cb->freeMemory == nullptr) return nullptr;
  Instance probe{};  // for the log before there is an instance
  probe.cb = *cb;
  std::snprintf(probe.name, sizeof probe.name, "%s", name != nullptr ? name : "hitchdyn");
  if (type != fmi2ModelExchange && type != fmi2CoSimulation) {
    fmu_log(&probe, fmi2Error, "logStatusError", "fmi2Instantiate: unknown FMU type %d", static_cast<int>(type));
    return nullptr;
  }
  char why[512];
  Start st{};
  if (!read_start(resources, st, why, sizeof why)) {
    fmu_log(&probe, fmi2Error, "logStatusError", "fmi2Instantiate: %s", why);
    return nullptr;
  }
  void* mem = cb->allocateMemory(1, sizeof(Instance));
  if (mem == nullptr) {
    fmu_log(&probe, fmi2Error, "logStatusError", "fmi2Instantiate: out of memory");
    return nullptr;
  }
  Instance* c = ::new (mem) Instance(probe);
  c->type = type;
  c->logging = logging != fmi2False;
  c->start = st;
  reset_to_start(c);
  fmu_log(c, fmi2OK, "logAll", "instantiated: model %s, u = %.17g m/s", kModelNames[c->kind], c->u);
  return c;
}

HD_FMI2_EXPORT void fmi2FreeInstance(fmi2Component c) {
  if (c == nullptr) return;
  const fmi2CallbackFreeMemory f = inst(c)->cb.freeMemory;
  f(c);
}

HD_FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean, fmi2Real, fmi2Real t0, fmi2Boolean, fmi2Real) {
  if (c == nullptr) return fmi2Error;
  if (inst(c)->mode != Mode::Instantiated) return wrong_mode(inst(c), "fmi2SetupExperiment");
  if (!std::isfinite(t0)) return fail(inst(c), "fmi2SetupExperiment", "the start time is not finite");
  inst(c)->time = t0;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  if (c == nullptr) return fmi2Error;
  if (inst(c)->mode != Mode::Instantiated) return wrong_mode(inst(c), "fmi2EnterInitializationMode");
  inst(c)->mode = Mode::Initialization;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  if (c == nullptr) return fmi2Error;
  Instance* i = inst(c);
  if (i->mode != Mode::Initialization) return wrong_mode(i, "fmi2ExitInitializationMode");
  if (set_up(i) != fmi2OK) {
    i->mode = Mode::Error;
    return fmi2Error;
  }
  for (int k = 0; k < 4; ++k)
    if (!std::isfinite(i->x[k])) {
      i->mode = Mode::Error;
      fmu_log(i, fmi2Error, "logStatusError", "the initial state %s = %.17g is not finite", kStateNames[k], i->x[k]);
      return fmi2Error;
    }
  i->mode = i->type == fmi2ModelExchange ? Mode::Event : Mode::StepComplete;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
  if (c == nullptr) return fmi2Error;
  inst(c)->mode = Mode::Terminated;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c) {
  if (c == nullptr) return fmi2Error;
  reset_to_start(inst(c));
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
  if (c == nullptr || (n > 0 && (vr == nullptr || value == nullptr))) return fmi2Error;
  Instance* i = inst(c);
  if (i->mode == Mode::Error) return wrong_mode(i, "fmi2GetReal");
  for (size_t k = 0; k < n; ++k) {
    double v = 0;
    if (vr[k] >= kRealCount) return fail(i, "fmi2GetReal", "value reference out of range");
    if (get_real(i, vr[k], v) != fmi2OK) return fmi2Error;
    value[k] = v;
  }
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
  if (c == nullptr || (n > 0 && (vr == nullptr || value == nullptr))) return fmi2Error;
  Instance* i = inst(c);
  if (i->mode == Mode::Error || i->mode == Mode::Terminated) return wrong_mode(i, "fmi2SetReal");
  for (size_t k = 0; k < n; ++k)
    if (set_real(i, vr[k], value[k]) != fmi2OK) return fmi2Error;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
  if (c == nullptr || (n > 0 && (vr == nullptr || value == nullptr))) return fmi2Error;
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] != kIntModel) return fail(inst(c), "fmi2GetInteger", "the only integer variable is model (0)");
    value[k] = inst(c)->kind;
  }
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
  if (c == nullptr || (n > 0 && (vr == nullptr || value == nullptr))) return fmi2Error;
  Instance* i = inst(c);
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] != kIntModel) return fail(i, "fmi2SetInteger", "the only integer variable is model (0)");
    if (i->mode != Mode::Instantiated && i->mode != Mode::Initialization)
      return fail(i, "fmi2SetInteger", "model can be set only before fmi2ExitInitializationMode");
    if (value[k] < HD_MODEL_LINEAR || value[k] > HD_MODEL_EXACT) {
      fmu_log(i, fmi2Error, "logStatusError", "parameter model = %d refused: 0 (linear), 1 (nonlinear) or 2 (exact)", value[k]);
      return fmi2Error;
    }
    i->kind = value[k];
    i->model_ready = false;
  }
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference[], size_t n, fmi2Boolean[]) {
  if (c == nullptr) return fmi2Error;
  return n == 0 ? fmi2OK : fail(inst(c), "fmi2GetBoolean", "the FMU has no boolean variables");
}
HD_FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference[], size_t n, const fmi2Boolean[]) {
  if (c == nullptr) return fmi2Error;
  return n == 0 ? fmi2OK : fail(inst(c), "fmi2SetBoolean", "the FMU has no boolean variables");
}
HD_FMI2_EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference[], size_t n, fmi2String[]) {
  if (c == nullptr) return fmi2Error;
  return n == 0 ? fmi2OK : fail(inst(c), "fmi2GetString", "the FMU has no string variables");
}
HD_FMI2_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference[], size_t n, const fmi2String[]) {
  if (c == nullptr) return fmi2Error;
  return n == 0 ? fmi2OK : fail(inst(c), "fmi2SetString", "the FMU has no string variables");
}

// (the FMU-state and directional-derivative calls: fmu_common.hpp)

// ---- Model Exchange ----------------------------------------------------------------------------

HD_FMI2_EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) {
  if (c == nullptr) return fmi2Error;
  if (inst(c)->mode != Mode::Continuous && inst(c)->mode != Mode::Event) return wrong_mode(inst(c), "fmi2EnterEventMode");
  inst(c)->mode = Mode::Event;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* info) {
  if (c == nullptr || info == nullptr) return fmi2Error;
  if (inst(c)->mode != Mode::Event) return wrong_mode(inst(c), "fmi2NewDiscreteStates");
  info->newDiscreteStatesNeeded = fmi2False;
  info->terminateSimulation = fmi2False;
  info->nominalsOfContinuousStatesChanged = fmi2False;
  info->valuesOfContinuousStatesChanged = fmi2False;
  info->nextEventTimeDefined = fmi2False;
  info->nextEventTime = 0.0;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
  if (c == nullptr) return fmi2Error;
  if (inst(c)->mode != Mode::Event) return wrong_mode(inst(c), "fmi2EnterContinuousTimeMode");
  inst(c)->mode = Mode::Continuous;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean, fmi2Boolean* enter_event,
                                                      fmi2Boolean* terminate) {
  if (c == nullptr) return fmi2Error;
  if (inst(c)->mode != Mode::Continuous) return wrong_mode(inst(c), "fmi2CompletedIntegratorStep");
  if (enter_event != nullptr) *enter_event = fmi2False;
  if (terminate != nullptr) *terminate = fmi2False;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {
  if (c == nullptr) return fmi2Error;
  if (!std::isfinite(t)) return fail(inst(c), "fmi2SetTime", "the time is not finite");
  inst(c)->time = t;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
  if (c == nullptr || x == nullptr) return fmi2Error;
  if (nx != 4) return fail(inst(c), "fmi2SetContinuousStates", "the FMU has 4 continuous states");
  std::memcpy(inst(c)->x, x, 4 * sizeof(double));
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
  if (c == nullptr || dx == nullptr) return fmi2Error;
  Instance* i = inst(c);
  if (nx != 4) return fail(i, "fmi2GetDerivatives", "the FMU has 4 continuous states");
  if (i->mode == Mode::Instantiated || i->mode == Mode::Error || i->mode == Mode::Terminated)
    return wrong_mode(i, "fmi2GetDerivatives");
  if (set_up(i) != fmi2OK) return fmi2Error;
  double out[4];
  const hd_status s = hd_derivatives(&i->model, i->x, i->delta, out);
  if (s != HD_OK) {
    fmu_log(i, fmi2Error, "logStatusError", "the model refused the point at t = %.17g s: %s", i->time, hd_status_message(s));
    return fmi2Error;
  }
  std::memcpy(dx, out, sizeof out);
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real[], size_t ni) {
  if (c == nullptr) return fmi2Error;
  return ni == 0 ? fmi2OK : fail(inst(c), "fmi2GetEventIndicators", "the FMU has no event indicators");
}

HD_FMI2_EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
  if (c == nullptr || x == nullptr) return fmi2Error;
  if (nx != 4) return fail(inst(c), "fmi2GetContinuousStates", "the FMU has 4 continuous states");
  std::memcpy(x, inst(c)->x, 4 * sizeof(double));
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
  if (c == nullptr || x == nullptr) return fmi2Error;
  if (nx != 4) return fail(inst(c), "fmi2GetNominalsOfContinuousStates", "the FMU has 4 continuous states");
  for (int k = 0; k < 4; ++k) x[k] = 1.0;
  return fmi2OK;
}

// ---- Co-Simulation -----------------------------------------------------------------------------

HD_FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference[], size_t,
                                                      const fmi2Integer[], const fmi2Real[]) {
  return fail(inst(c), "fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs is false)");
}
HD_FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference[], size_t,
                                                       const fmi2Integer[], fmi2Real[]) {
  return fail(inst(c), "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder is 0)");
}

// One RK4 step of the core over the communication step, the inputs held; refused (fmi2Error, the
// state unchanged) when the step lies outside RK4's stability region for the model linearized at
// the current point, or when the model refuses the step.
HD_FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean) {
  if (c == nullptr) return fmi2Error;
  Instance* i = inst(c);
  if (i->mode != Mode::StepComplete) return wrong_mode(i, "fmi2DoStep");
  if (!std::isfinite(t) || !std::isfinite(h) || !(h > 0.0)) {
    fmu_log(i, fmi2Error, "logStatusError", "fmi2DoStep: the communication step size %.17g s must be finite and > 0", h);
    return fmi2Error;
  }
  double J[16], Jd[12];
  hd_status s = hd_jacobians(&i->model, i->x, i->delta, J, Jd);
  if (s == HD_OK) {
    const Eigen::Matrix4d A = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(J);
    double h_max = 0.0;
    std::complex<double> pole;
    s = static_cast<hd_status>(hitchdyn::rk4_max_step(A, h_max, &pole));
    if (s == HD_OK && h > h_max) {
      fmu_log(i, fmi2Error, "logStatusError",
          "fmi2DoStep at t = %.17g s: the communication step %.17g s lies outside RK4's stability region at this "
          "point (step too long): the longest stable step is %.6g s, set by the pole %.6g %+.6gi 1/s",
          t, h, h_max, pole.real(), pole.imag());
      return fmi2Error;
    }
  }
  double xn[4];
  if (s == HD_OK) s = hd_step(&i->model, i->x, i->delta, h, xn);
  if (s != HD_OK) {
    fmu_log(i, fmi2Error, "logStatusError", "fmi2DoStep at t = %.17g s: the model refused the step: %s", t,
        hd_status_message(s));
    return fmi2Error;
  }
  std::memcpy(i->x, xn, sizeof xn);
  i->time = t + h;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return fail(inst(c), "fmi2CancelStep", "no step runs asynchronously"); }

HD_FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind, fmi2Status*) {
  return fail(inst(c), "fmi2GetStatus", "no status to report (doStep never returns fmi2Pending)");
}
HD_FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real* v) {
  if (c == nullptr || v == nullptr) return fmi2Error;
  if (k != fmi2LastSuccessfulTime) return fail(inst(c), "fmi2GetRealStatus", "only fmi2LastSuccessfulTime");
  *v = inst(c)->time;
  return fmi2OK;
}
HD_FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind, fmi2Integer*) {
  return fail(inst(c), "fmi2GetIntegerStatus", "no integer status");
}
HD_FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean* v) {
  if (c == nullptr || v == nullptr) return fmi2Error;
  if (k != fmi2Terminated) return fail(inst(c), "fmi2GetBooleanStatus", "only fmi2Terminated");
  *v = fmi2False;
  return fmi2OK;
}
HD_FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind, fmi2String*) {
  return fail(inst(c), "fmi2GetStringStatus", "no string status");
}

}  // extern "C"
