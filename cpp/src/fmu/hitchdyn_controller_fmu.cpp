// hitchdyn's rear-steer controller with its state estimator as an FMI 2.0 FMU, Co-Simulation and
// Model Exchange in one shared library, over the C interface (hitchdyn_c.h): hd_estimator_update
// turns the measurements into the state estimate, hd_controller_tick turns the estimate into the
// rear-steer command, once per sample time Ts. Co-Simulation: a communication step of k Ts runs k
// ticks. Model Exchange: no continuous state; a time event every Ts (fmi2NewDiscreteStates gives
// the next), at which the tick runs on the inputs of that instant.
//
// Variables (value references, per type; hitchdyn.fmu.export_controller writes the same table into
// modelDescription.xml, declaring only the measurements and estimate states the estimator has):
//   Real     0..11   the parameter set m1, Iz1, a1, b1, c, m2, Iz2, a2, b2, Cf, Cr, Ct (SI)
//            12      Ts, the sample time [s] (must be the estimator's design sample time)
//            13, 14  max_angle [rad], max_rate [rad/s]: the command limits
//            15..18  inputs yaw_rate [rad/s], lateral_acc [m/s2], hitch_angle [rad], trailer_yaw_rate
//                    [rad/s]: the measurement channels 0..3 of hitchdyn::SensorChannel
//            19      input delta_f [rad], the measured front steer
//            20      input delta_r_applied [rad], the measured (applied) rear steer
//            21      input u [m/s], the measured forward speed
//            22      output delta_r [rad], the command of the last tick
//            23, 24  outputs v_ref [m/s], r_ref [rad/s], the reference vehicle's state
//            25..33  outputs: the estimate (n states; the first four v, r, phi, theta)
//            100 + 8 i + k  gain-schedule point i: k = 0 u [m/s], 1..4 Kx, 5..6 Kref, 7 Kff
//   Boolean  0..3    inputs yaw_rate_valid ... trailer_yaw_rate_valid: a new sample this step
//   Integer  0, 1    outputs controller_status, estimator_status (hd_status of the last tick)
// The parameters' start values and the estimator's design points come from
// resources/hitchdyn_controller.txt, written by hitchdyn.fmu.export_controller: a sequence of
// "key count value..." records (see read_resources).
//
// Everything an instance holds lives in one block from the importer's allocateMemory (the
// estimator's 64-byte alignment made by hand); no exception and no C++ runtime call.
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

#include "fmi2_api.h"
#include "fmu_common.hpp"
#include "hitchdyn/hitchdyn_c.h"

namespace {

constexpr int kParams = 12;
constexpr fmi2ValueReference kVrTs = 12, kVrMaxAngle = 13, kVrMaxRate = 14, kVrY = 15, kVrDeltaF = 19,
                             kVrDeltaRApplied = 20, kVrU = 21, kVrDeltaR = 22, kVrRef = 23, kVrXhat = 25,
                             kVrGain = 100;
constexpr int kChannels = 4;  // measurement inputs: the channels 0..3 of hitchdyn::SensorChannel
constexpr int kGainFields = 8;
constexpr int kMaxStates = HD_MAX_ESTIMATOR_STATES, kMaxMeas = HD_MAX_ESTIMATOR_MEASUREMENTS;

const char* const kParamNames[kParams] = {"m1", "Iz1", "a1", "b1", "c", "m2", "Iz2", "a2", "b2", "Cf", "Cr", "Ct"};
const char* const kChannelNames[kChannels] = {"yaw_rate", "lateral_acc", "hitch_angle", "trailer_yaw_rate"};
const char* const kGainFieldNames[kGainFields] = {"u", "Kx[0]", "Kx[1]", "Kx[2]", "Kx[3]", "Kref[0]", "Kref[1]", "Kff"};

// "HD_INVALID_SPEED" for HD_INVALID_SPEED: the C name of a status, from the one list.
const char* status_name(int s) {
  switch (s) {
#define HD_FMU_STATUS_CASE(name, c_name, value, message) \
  case value:                                            \
    return "HD_" #c_name;
    HD_STATUS_LIST(HD_FMU_STATUS_CASE)
#undef HD_FMU_STATUS_CASE
    default:
      return "an unknown status";
  }
}

bool is_warning(int s) {
  return s == HD_COMMAND_SATURATED || s == HD_FALLBACK_MEASUREMENT || s == HD_FALLBACK_SPEED ||
         s == HD_MEASUREMENT_REJECTED;
}

using hd_fmu::Mode;

// The tunable parameters: what an instance starts from (and fmi2Reset returns to).
struct Settings {
  double p[kParams];
  double Ts, max_angle, max_rate;
  int n_gain;
  double gain[HD_MAX_SCHEDULE][kGainFields];
};

// The estimator's design, fixed by the export.
struct Design {
  double Ts;
  int n, m, n_points;
  int channel[kMaxMeas];
  double gate[kMaxMeas];
};

struct Instance {
  hd_estimator est;  // first: 64-byte aligned with the instance
  hd_controller ctl;
  hd_estimator_point points[HD_MAX_ESTIMATOR_SCHEDULE];
  fmi2CallbackFunctions cb;
  void* block;  // what allocateMemory returned (the instance is aligned inside it)
  char name[128];
  fmi2Type type;
  bool logging;
  Mode mode;
  Settings start, cur;
  Design design;
  double y[kChannels];
  bool valid[kChannels];
  double delta_f, delta_r_applied, u;
  double delta_r, ref[2], xhat[kMaxStates];
  int ctl_status, est_status;
  double time;
  double t0;            // the start time: the ticks of Model Exchange are at t0 + k Ts
  long long next_tick;  // Model Exchange: k of the next tick
};

struct Probe {  // what the log needs before there is an instance
  fmi2CallbackFunctions cb;
  char name[128];
  bool logging;
};

void fmu_log(const Instance* c, fmi2Status st, const char* category, const char* fmt, ...) __attribute__((format(printf, 4, 5)));
void fmu_log(const Instance* c, fmi2Status st, const char* category, const char* fmt, ...) {
  if (c == nullptr) return;
  va_list ap;
  va_start(ap, fmt);
  hd_fmu::vlog(c->cb, c->name, c->logging, st, category, fmt, ap);
  va_end(ap);
}

void probe_log(const Probe* c, fmi2Status st, const char* fmt, ...) __attribute__((format(printf, 3, 4)));
void probe_log(const Probe* c, fmi2Status st, const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  hd_fmu::vlog(c->cb, c->name, c->logging, st, "logStatusError", fmt, ap);
  va_end(ap);
}

fmi2Status fail(Instance* c, const char* fn, const char* detail) {
  fmu_log(c, fmi2Error, "logStatusError", "%s: %s", fn, detail);
  return fmi2Error;
}

// ---- resources/hitchdyn_controller.txt -----------------------------------------------------------

// A finite number (or +inf where allowed: a gate threshold of inf is no gate).
bool read_number(std::FILE* f, double& v, bool allow_inf = false) {
  char num[64];
  if (std::fscanf(f, "%63s", num) != 1) return false;
  char* end = nullptr;
  v = std::strtod(num, &end);
  return end != num && *end == '\0' && (std::isfinite(v) || (allow_inf && v > 0.0));
}

// Reads the file: the records, in this order,
//   m1 .. Ct 1 v, Ts 1 v, max_angle 1 v, max_rate 1 v,
//   n_gain 1 N, gain 8N v (per point u, Kx[4], Kref[2], Kff),
//   estimator_Ts 1 v, states 1 n, measurements 1 m, points 1 P, channels m c, gate 4 v (inf: no gate),
//   then per point i: point P*(1 + 81 + 18 + 36 + 8 + 576 + 256 + 4) v (the hd_estimator_point fields
//   in their order, padded as the struct is).
// false (with *why) unless each record is there once with its count of finite numbers.
bool read_resources(const char* resources_uri, Instance* c, char* why, std::size_t nwhy) {
  char path[4096];
  if (!hd_fmu::uri_to_path(resources_uri, path, sizeof path - 40)) {
    std::snprintf(why, nwhy, "the resource location '%.200s' is not a local file URI", resources_uri ? resources_uri : "(null)");
    return false;
  }
  std::size_t len = std::strlen(path);
  if (len > 0 && path[len - 1] == '/') path[--len] = '\0';
  std::strcat(path, "/hitchdyn_controller.txt");
  std::FILE* f = std::fopen(path, "r");
  if (f == nullptr) {
    std::snprintf(why, nwhy, "cannot read resources/hitchdyn_controller.txt");
    return false;
  }
  Settings& s = c->start;
  Design& d = c->design;
  bool ok = true;
  char key[64];
  int idx = 0;  // the record expected next
  auto expect = [&](const char* want, int count) -> bool {
    int n = 0;
    if (std::fscanf(f, "%63s %d", key, &n) != 2 || std::strcmp(key, want) != 0 || n != count) {
      std::snprintf(why, nwhy, "resources/hitchdyn_controller.txt: record %d must be '%s' with %d values", idx, want, count);
      return false;
    }
    ++idx;
    return true;
  };
  auto scalars = [&](const char* want, double& v) -> bool {
    if (!expect(want, 1)) return false;
    if (!read_number(f, v)) {
      std::snprintf(why, nwhy, "resources/hitchdyn_controller.txt: the value of %s is not a finite number", want);
      return false;
    }
    return true;
  };
  auto numbers = [&](const char* want, double* out, int count, bool allow_inf = false) -> bool {
    for (int k = 0; k < count; ++k)
      if (!read_number(f, out[k], allow_inf)) {
        std::snprintf(why, nwhy, "resources/hitchdyn_controller.txt: value %d of %s is not a finite number", k, want);
        return false;
      }
    return true;
  };
  auto whole = [&](const char* want, int& out, int lo, int hi) -> bool {
    double v = 0;
    if (!scalars(want, v)) return false;
    if (!(v >= lo && v <= hi && v == std::floor(v))) {
      std::snprintf(why, nwhy, "resources/hitchdyn_controller.txt: %s = %g must be a whole number in [%d, %d]", want, v, lo, hi);
      return false;
    }
    out = static_cast<int>(v);
    return true;
  };
  for (int i = 0; ok && i < kParams; ++i) ok = scalars(kParamNames[i], s.p[i]);
  ok = ok && scalars("Ts", s.Ts) && scalars("max_angle", s.max_angle) && scalars("max_rate", s.max_rate);
  ok = ok && whole("n_gain", s.n_gain, 1, HD_MAX_SCHEDULE);
  ok = ok && expect("gain", kGainFields * s.n_gain) && numbers("gain", &s.gain[0][0], kGainFields * s.n_gain);
  ok = ok && scalars("estimator_Ts", d.Ts) && whole("states", d.n, 4, kMaxStates) && whole("measurements", d.m, 1, kMaxMeas);
  ok = ok && whole("points", d.n_points, 1, HD_MAX_ESTIMATOR_SCHEDULE);
  if (ok && expect("channels", d.m)) {
    for (int j = 0; ok && j < d.m; ++j) {
      double v = -1;
      ok = read_number(f, v) && v >= 0 && v < kChannels && v == std::floor(v);
      if (ok) d.channel[j] = static_cast<int>(v);
      for (int i = 0; ok && i < j; ++i) ok = d.channel[i] != d.channel[j];
      if (!ok) std::snprintf(why, nwhy, "resources/hitchdyn_controller.txt: the channels must be %d distinct channels in 0..3", d.m);
    }
  } else {
    ok = false;
  }
  ok = ok && expect("gate", kMaxMeas) && numbers("gate", d.gate, kMaxMeas, true);
  constexpr int kPoint = static_cast<int>(sizeof(hd_estimator_point) / sizeof(double));
  static_assert(sizeof(hd_estimator_point) % sizeof(double) == 0, "hd_estimator_point holds doubles only");
  ok = ok && expect("point", kPoint * d.n_points);
  for (int i = 0; ok && i < d.n_points; ++i) {
    double* out = reinterpret_cast<double*>(&c->points[i]);
    ok = numbers("point", out, kPoint);
  }
  if (ok && std::fscanf(f, "%63s", key) == 1) {
    std::snprintf(why, nwhy, "resources/hitchdyn_controller.txt: '%s' follows the last record", key);
    ok = false;
  }
  std::fclose(f);
  return ok;
}

// ---- set-up --------------------------------------------------------------------------------------

// The value and name of a refused controller setting, for the log.
void controller_refusal(Instance* c, hd_status s, const hd_controller_check& chk) {
  const char* st = status_name(s);
  const int i = chk.index;
  switch (chk.which) {
    case HD_ITEM_SIZE:
      fmu_log(c, fmi2Error, "logStatusError", "the gain schedule was refused (%s): its length %d must be in [1, %d]", st,
          c->cur.n_gain, HD_MAX_SCHEDULE);
      break;
    case HD_ITEM_SPEED:
      fmu_log(c, fmi2Error, "logStatusError",
          "parameter gain[%d].u = %.17g m/s refused (%s): the schedule's speeds must be strictly increasing and "
          "each at least the model's lowest speed", i, chk.value, st);
      break;
    case HD_ITEM_GAIN: {
      int k = 1;  // the first gain of the point that is not finite
      if (i >= 0 && i < c->cur.n_gain)
        while (k + 1 < kGainFields && std::isfinite(c->cur.gain[i][k])) ++k;
      fmu_log(c, fmi2Error, "logStatusError", "parameter gain[%d].%s = %.17g refused (%s): the gains must be finite", i,
          kGainFieldNames[k], i >= 0 && i < c->cur.n_gain ? c->cur.gain[i][k] : chk.value, st);
      break;
    }
    case HD_ITEM_TS:
      fmu_log(c, fmi2Error, "logStatusError", "parameter Ts = %.17g s refused (%s): it must be finite and > 0", chk.value, st);
      break;
    case HD_ITEM_MAX_ANGLE:
      fmu_log(c, fmi2Error, "logStatusError", "parameter max_angle = %.17g rad refused (%s): it must be in (0, pi/2)",
          chk.value, st);
      break;
    case HD_ITEM_MAX_RATE:
      fmu_log(c, fmi2Error, "logStatusError", "parameter max_rate = %.17g rad/s refused (%s): it must be finite and > 0",
          chk.value, st);
      break;
    case HD_ITEM_PARAMS: {
      const hd_check& p = chk.params;
      fmu_log(c, fmi2Error, "logStatusError", "parameter %s = %.17g refused (%s): it must be %s %.17g",
          hd_field_name(p.field), p.value, st, p.field == HD_FIELD_U ? ">=" : ">", p.bound);
      break;
    }
    case HD_ITEM_REFERENCE:
      fmu_log(c, fmi2Error, "logStatusError",
          "parameter gain[%d].u = %.17g m/s refused (%s): the reference vehicle is not stable at this speed", i,
          chk.value, st);
      break;
    default:
      fmu_log(c, fmi2Error, "logStatusError", "the controller was refused: %s (%s)", st, hd_status_message(s));
  }
}

const char* const kEstItemNames[] = {"none", "the number of points, states or measurements", "a design speed",
                                     "a matrix", "a gate threshold"};

// Sets the controller and the estimator up from the current parameters and the design; logs a refusal.
fmi2Status set_up(Instance* c) {
  const Settings& s = c->cur;
  const hd_params hp{s.p[0], s.p[1], s.p[2], s.p[3], s.p[4], s.p[5], s.p[6], s.p[7], s.p[8], s.p[9], s.p[10], s.p[11]};
  hd_gain_point g[HD_MAX_SCHEDULE];
  for (int i = 0; i < s.n_gain; ++i) {
    g[i].u = s.gain[i][0];
    for (int k = 0; k < 4; ++k) g[i].Kx[k] = s.gain[i][1 + k];
    for (int k = 0; k < 2; ++k) g[i].Kref[k] = s.gain[i][5 + k];
    g[i].Kff = s.gain[i][7];
  }
  const hd_controller_limits lim{s.Ts, s.max_angle, s.max_rate};
  hd_controller_check cc{};
  hd_status st = hd_controller_init(&c->ctl, &hp, g, s.n_gain, &lim, &cc);
  if (st != HD_OK) {
    controller_refusal(c, st, cc);
    return fmi2Error;
  }
  const Design& d = c->design;
  if (!(std::fabs(s.Ts - d.Ts) <= 1e-9 * d.Ts)) {
    fmu_log(c, fmi2Error, "logStatusError",
        "parameter Ts = %.17g s refused (%s): it must be the estimator's design sample time %.17g s (its matrices are "
        "discretized at it)", s.Ts, status_name(HD_INVALID_ARGUMENT), d.Ts);
    return fmi2Error;
  }
  hd_estimator_check ec{};
  st = hd_estimator_init(&c->est, c->points, d.n_points, d.n, d.m, d.gate, &ec);
  if (st != HD_OK) {
    const int w = ec.which >= 0 && ec.which <= HD_EST_ITEM_GATE ? ec.which : 0;
    fmu_log(c, fmi2Error, "logStatusError", "the estimator's design was refused (%s): %s, index %d, value %.17g",
        status_name(st), kEstItemNames[w], ec.index, ec.value);
    return fmi2Error;
  }
  return fmi2OK;
}

Instance* inst(fmi2Component c) { return static_cast<Instance*>(c); }

void reset_to_start(Instance* c) {
  c->cur = c->start;
  for (int k = 0; k < kChannels; ++k) {
    c->y[k] = 0.0;
    c->valid[k] = false;
  }
  c->delta_f = c->delta_r_applied = 0.0;
  c->u = c->start.gain[0][0];
  c->delta_r = c->ref[0] = c->ref[1] = 0.0;
  for (double& v : c->xhat) v = 0.0;
  c->ctl_status = c->est_status = HD_OK;
  c->time = c->t0 = 0.0;
  c->next_tick = 0;
  c->mode = Mode::Instantiated;
}

bool before_init(const Instance* c) { return c->mode == Mode::Instantiated || c->mode == Mode::Initialization; }

// The name of real variable vr for the log ("gain[2].Kx[1]"), into buf.
const char* real_name(fmi2ValueReference vr, char* buf, std::size_t n) {
  if (vr < kParams) return kParamNames[vr];
  if (vr == kVrTs) return "Ts";
  if (vr == kVrMaxAngle) return "max_angle";
  if (vr == kVrMaxRate) return "max_rate";
  if (vr >= kVrGain) {
    std::snprintf(buf, n, "gain[%u].%s", (vr - kVrGain) / kGainFields, kGainFieldNames[(vr - kVrGain) % kGainFields]);
    return buf;
  }
  std::snprintf(buf, n, "value reference %u", vr);
  return buf;
}

bool is_gain(const Instance* c, fmi2ValueReference vr) {
  return vr >= kVrGain && vr < kVrGain + static_cast<fmi2ValueReference>(kGainFields * c->cur.n_gain);
}

fmi2Status get_real(Instance* c, fmi2ValueReference vr, double& out) {
  if (vr < kParams) { out = c->cur.p[vr]; return fmi2OK; }
  if (vr == kVrTs) { out = c->cur.Ts; return fmi2OK; }
  if (vr == kVrMaxAngle) { out = c->cur.max_angle; return fmi2OK; }
  if (vr == kVrMaxRate) { out = c->cur.max_rate; return fmi2OK; }
  if (vr >= kVrY && vr < kVrY + kChannels) { out = c->y[vr - kVrY]; return fmi2OK; }
  if (vr == kVrDeltaF) { out = c->delta_f; return fmi2OK; }
  if (vr == kVrDeltaRApplied) { out = c->delta_r_applied; return fmi2OK; }
  if (vr == kVrU) { out = c->u; return fmi2OK; }
  if (vr == kVrDeltaR) { out = c->delta_r; return fmi2OK; }
  if (vr == kVrRef || vr == kVrRef + 1) { out = c->ref[vr - kVrRef]; return fmi2OK; }
  if (vr >= kVrXhat && vr < kVrXhat + static_cast<fmi2ValueReference>(c->design.n)) { out = c->xhat[vr - kVrXhat]; return fmi2OK; }
  if (is_gain(c, vr)) { out = c->cur.gain[(vr - kVrGain) / kGainFields][(vr - kVrGain) % kGainFields]; return fmi2OK; }
  fmu_log(c, fmi2Error, "logStatusError", "fmi2GetReal: no real variable has value reference %u", vr);
  return fmi2Error;
}

fmi2Status set_real(Instance* c, fmi2ValueReference vr, double v) {
  double* target = nullptr;
  bool parameter = true;
  if (vr < kParams) target = &c->cur.p[vr];
  else if (vr == kVrTs) target = &c->cur.Ts;
  else if (vr == kVrMaxAngle) target = &c->cur.max_angle;
  else if (vr == kVrMaxRate) target = &c->cur.max_rate;
  else if (is_gain(c, vr)) target = &c->cur.gain[(vr - kVrGain) / kGainFields][(vr - kVrGain) % kGainFields];
  else {
    parameter = false;
    if (vr >= kVrY && vr < kVrY + kChannels) target = &c->y[vr - kVrY];
    else if (vr == kVrDeltaF) target = &c->delta_f;
    else if (vr == kVrDeltaRApplied) target = &c->delta_r_applied;
    else if (vr == kVrU) target = &c->u;
  }
  if (target == nullptr) {
    fmu_log(c, fmi2Error, "logStatusError", "fmi2SetReal: value reference %u is not a settable real variable", vr);
    return fmi2Error;
  }
  if (parameter && !before_init(c)) {
    char buf[48];
    fmu_log(c, fmi2Error, "logStatusError", "fmi2SetReal: %s can be set only before fmi2ExitInitializationMode",
        real_name(vr, buf, sizeof buf));
    return fmi2Error;
  }
  *target = v;
  return fmi2OK;
}

fmi2Status wrong_mode(Instance* c, const char* fn) {
  fmu_log(c, fmi2Error, "logStatusError", "%s is not allowed in the current state of the FMU", fn);
  return fmi2Error;
}

// One tick at the inputs held; `fresh`: the valid flags count (the first tick of a step).
fmi2Status tick(Instance* c, bool fresh, bool& warned) {
  const Design& d = c->design;
  double y[kMaxMeas] = {};
  unsigned valid = 0;
  for (int j = 0; j < d.m; ++j) {
    const int ch = d.channel[j];
    if (fresh && c->valid[ch]) {
      y[j] = c->y[ch];
      valid |= 1u << j;
    }
  }
  const double dd[2] = {c->delta_f, c->delta_r_applied};
  double xh[kMaxStates];
  unsigned rejected = 0;
  const hd_status es = hd_estimator_update(&c->est, y, valid, dd, c->u, xh, &rejected);
  if (es != HD_OK && es != HD_MEASUREMENT_REJECTED) {
    c->est_status = es;
    if (es == HD_INVALID_SPEED)
      fmu_log(c, fmi2Error, "logStatusError",
          "fmi2DoStep at t = %.17g s: the estimator refused the tick (%s): the speed u = %.17g m/s is outside its "
          "design speeds [%.17g, %.17g] m/s", c->time, status_name(es), c->u, c->points[0].u, c->points[d.n_points - 1].u);
    else
      fmu_log(c, fmi2Error, "logStatusError", "fmi2DoStep at t = %.17g s: the estimator refused the tick (%s: %s)", c->time,
          status_name(es), hd_status_message(es));
    return fmi2Error;
  }
  double dr = 0.0;
  const hd_status cs = hd_controller_tick(&c->ctl, xh, c->delta_f, c->u, &dr);
  if (cs != HD_OK && !is_warning(cs)) {
    c->ctl_status = cs;
    fmu_log(c, fmi2Error, "logStatusError", "fmi2DoStep at t = %.17g s: the controller refused the tick (%s: %s)", c->time,
        status_name(cs), hd_status_message(cs));
    return fmi2Error;
  }
  // a warning is logged when it begins (not at every tick it lasts)
  if (es != HD_OK && es != c->est_status)
    fmu_log(c, fmi2Warning, "logStatusWarning", "t = %.17g s: estimator %s (%s: mask 0x%x)", c->time, status_name(es),
        hd_status_message(es), rejected);
  if (cs != HD_OK && cs != c->ctl_status)
    fmu_log(c, fmi2Warning, "logStatusWarning", "t = %.17g s: controller %s (%s)", c->time, status_name(cs),
        hd_status_message(cs));
  warned = warned || es != HD_OK || cs != HD_OK;
  c->est_status = es;
  c->ctl_status = cs;
  std::memcpy(c->xhat, xh, sizeof(double) * static_cast<std::size_t>(d.n));
  c->delta_r = dr;
  double ref[2];
  if (hd_controller_reference(&c->ctl, ref) == HD_OK) {
    c->ref[0] = ref[0];
    c->ref[1] = ref[1];
  }
  return fmi2OK;
}

// Model Exchange: the time of tick k.
double tick_time(const Instance* c, long long k) { return c->t0 + static_cast<double>(k) * c->cur.Ts; }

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
  Probe probe{};
  probe.cb = *cb;
  probe.logging = logging != fmi2False;
  std::snprintf(probe.name, sizeof probe.name, "%s", name != nullptr ? name : "hitchdyn_controller");
  if (type != fmi2CoSimulation && type != fmi2ModelExchange) {
    probe_log(&probe, fmi2Error, "fmi2Instantiate: unknown FMU type %d", static_cast<int>(type));
    return nullptr;
  }
  void* block = cb->allocateMemory(1, sizeof(Instance) + 64);
  if (block == nullptr) {
    probe_log(&probe, fmi2Error, "fmi2Instantiate: out of memory");
    return nullptr;
  }
  const std::uintptr_t a = (reinterpret_cast<std::uintptr_t>(block) + 63u) & ~static_cast<std::uintptr_t>(63u);
  Instance* c = ::new (reinterpret_cast<void*>(a)) Instance();  // value-initialized: the storage zeroed
  c->cb = probe.cb;
  c->block = block;
  c->type = type;
  std::memcpy(c->name, probe.name, sizeof c->name);
  c->logging = probe.logging;
  char why[512];
  if (!read_resources(resources, c, why, sizeof why)) {
    probe_log(&probe, fmi2Error, "fmi2Instantiate: %s", why);
    cb->freeMemory(block);
    return nullptr;
  }
  reset_to_start(c);
  fmu_log(c, fmi2OK, "logAll", "instantiated: %d gain points, estimator of %d states and %d measurements, Ts = %.17g s",
      c->cur.n_gain, c->design.n, c->design.m, c->cur.Ts);
  return c;
}

HD_FMI2_EXPORT void fmi2FreeInstance(fmi2Component c) {
  if (c == nullptr) return;
  const fmi2CallbackFreeMemory f = inst(c)->cb.freeMemory;
  f(inst(c)->block);
}

HD_FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean, fmi2Real, fmi2Real t0, fmi2Boolean, fmi2Real) {
  if (c == nullptr) return fmi2Error;
  if (inst(c)->mode != Mode::Instantiated) return wrong_mode(inst(c), "fmi2SetupExperiment");
  if (!std::isfinite(t0)) return fail(inst(c), "fmi2SetupExperiment", "the start time is not finite");
  inst(c)->time = inst(c)->t0 = t0;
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
  i->next_tick = 0;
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
    if (vr[k] > 1) return fail(inst(c), "fmi2GetInteger", "the integer variables are controller_status (0) and estimator_status (1)");
    value[k] = vr[k] == 0 ? inst(c)->ctl_status : inst(c)->est_status;
  }
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference[], size_t n, const fmi2Integer[]) {
  if (c == nullptr) return fmi2Error;
  return n == 0 ? fmi2OK : fail(inst(c), "fmi2SetInteger", "the integer variables are outputs");
}

HD_FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
  if (c == nullptr || (n > 0 && (vr == nullptr || value == nullptr))) return fmi2Error;
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] >= static_cast<fmi2ValueReference>(kChannels)) return fail(inst(c), "fmi2GetBoolean", "value reference out of range");
    value[k] = inst(c)->valid[vr[k]] ? fmi2True : fmi2False;
  }
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
  if (c == nullptr || (n > 0 && (vr == nullptr || value == nullptr))) return fmi2Error;
  Instance* i = inst(c);
  if (i->mode == Mode::Error || i->mode == Mode::Terminated) return wrong_mode(i, "fmi2SetBoolean");
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] >= static_cast<fmi2ValueReference>(kChannels)) return fail(i, "fmi2SetBoolean", "value reference out of range");
    i->valid[vr[k]] = value[k] != fmi2False;
  }
  return fmi2OK;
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
// No continuous state. The ticks are time events at t0 + k Ts: fmi2NewDiscreteStates at such a time
// runs the tick due (on the inputs set for that instant, the valid flags counting) and gives the
// next tick's time; at any other event (one another FMU raised) it runs none.

HD_FMI2_EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) {
  if (c == nullptr) return fmi2Error;
  if (inst(c)->mode != Mode::Continuous && inst(c)->mode != Mode::Event) return wrong_mode(inst(c), "fmi2EnterEventMode");
  inst(c)->mode = Mode::Event;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* info) {
  if (c == nullptr || info == nullptr) return fmi2Error;
  Instance* i = inst(c);
  if (i->mode != Mode::Event) return wrong_mode(i, "fmi2NewDiscreteStates");
  // due: the time has reached the tick's, within the rounding of a time an importer computed
  const double due = tick_time(i, i->next_tick);
  bool warned = false;
  if (i->time >= due - 1e-9 * (std::fabs(due) + i->cur.Ts)) {
    const double now = i->time;
    i->time = due;
    const fmi2Status st = tick(i, true, warned);
    i->time = now;
    if (st != fmi2OK) {
      i->mode = Mode::Error;
      return fmi2Error;
    }
    ++i->next_tick;
    // an importer that went past several ticks without an event: refused, not skipped silently
    if (i->time >= tick_time(i, i->next_tick) - 1e-9 * (std::fabs(i->time) + i->cur.Ts)) {
      fmu_log(i, fmi2Error, "logStatusError",
          "fmi2NewDiscreteStates at t = %.17g s: the tick at %.17g s was missed (the time events are every Ts = %.17g s)",
          i->time, due, i->cur.Ts);
      i->mode = Mode::Error;
      return fmi2Error;
    }
  }
  info->newDiscreteStatesNeeded = fmi2False;
  info->terminateSimulation = fmi2False;
  info->nominalsOfContinuousStatesChanged = fmi2False;
  info->valuesOfContinuousStatesChanged = fmi2False;
  info->nextEventTimeDefined = fmi2True;
  info->nextEventTime = tick_time(i, i->next_tick);
  return warned ? fmi2Warning : fmi2OK;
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
  Instance* i = inst(c);
  if (!std::isfinite(t)) return fail(i, "fmi2SetTime", "the time is not finite");
  if (i->mode == Mode::Continuous && i->next_tick > 0) {
    const double due = tick_time(i, i->next_tick);
    if (t > due + 1e-9 * (std::fabs(due) + i->cur.Ts)) {
      fmu_log(i, fmi2Error, "logStatusError",
          "fmi2SetTime: t = %.17g s passes the time event of the tick at %.17g s (the importer must stop there)", t, due);
      return fmi2Error;
    }
  }
  i->time = t;
  return fmi2OK;
}

HD_FMI2_EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real[], size_t nx) {
  if (c == nullptr) return fmi2Error;
  return nx == 0 ? fmi2OK : fail(inst(c), "fmi2SetContinuousStates", "the FMU has no continuous states");
}

HD_FMI2_EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real[], size_t nx) {
  if (c == nullptr) return fmi2Error;
  return nx == 0 ? fmi2OK : fail(inst(c), "fmi2GetDerivatives", "the FMU has no continuous states");
}

HD_FMI2_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real[], size_t ni) {
  if (c == nullptr) return fmi2Error;
  return ni == 0 ? fmi2OK : fail(inst(c), "fmi2GetEventIndicators", "the FMU has no event indicators");
}

HD_FMI2_EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real[], size_t nx) {
  if (c == nullptr) return fmi2Error;
  return nx == 0 ? fmi2OK : fail(inst(c), "fmi2GetContinuousStates", "the FMU has no continuous states");
}

HD_FMI2_EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real[], size_t nx) {
  if (c == nullptr) return fmi2Error;
  return nx == 0 ? fmi2OK : fail(inst(c), "fmi2GetNominalsOfContinuousStates", "the FMU has no continuous states");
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

// The communication step h covers h / Ts ticks (a whole number, else fmi2Error): each updates the
// estimator and ticks the controller at the inputs set before the call (held over the step; the
// valid flags count at the first tick only, a sample being new once). The outputs are the last
// tick's. A refusal of the estimator or the controller is fmi2Error (the instance then only
// resets or frees); a warning status (saturated or fallback command, rejected measurement) is
// fmi2Warning, the outputs usable.
HD_FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean) {
  if (c == nullptr) return fmi2Error;
  Instance* i = inst(c);
  if (i->mode != Mode::StepComplete) return wrong_mode(i, "fmi2DoStep");
  const double Ts = i->cur.Ts;
  const double ticks = std::isfinite(h) && h > 0.0 ? std::round(h / Ts) : 0.0;
  if (!std::isfinite(t) || !(ticks >= 1.0) || !(std::fabs(h - ticks * Ts) <= 1e-9 * Ts) || ticks > 1e9) {
    fmu_log(i, fmi2Error, "logStatusError",
        "fmi2DoStep at t = %.17g s: the communication step %.17g s is not a whole multiple of the sample time Ts = %.17g s",
        t, h, Ts);
    return fmi2Error;
  }
  i->time = t;
  bool warned = false;
  const long n = static_cast<long>(ticks);
  for (long k = 0; k < n; ++k) {
    if (tick(i, k == 0, warned) != fmi2OK) {
      i->mode = Mode::Error;
      return fmi2Error;
    }
    i->time = t + static_cast<double>(k + 1) * Ts;
  }
  i->time = t + h;
  return warned ? fmi2Warning : fmi2OK;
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
