// Bindings: the sensor models (and, beside them, the estimator).
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <memory>

#include <hitchdyn/closed_loop_estimated.hpp>
#include <hitchdyn/estimator.hpp>
#include <hitchdyn/sensors.hpp>

#include "common.hpp"
#include "controller_setup.hpp"

namespace py = pybind11;
using namespace hitchdyn;
using namespace hitchdyn::py_bind;

namespace {

const char* const kChannelNames[kNumSensors] = {"yaw_rate", "lateral_acc", "hitch_angle", "trailer_yaw_rate",
                                                "rear_steer", "speed", "front_steer"};

std::string sensor_check_message(const SensorCheck& c) {
  using Item = SensorCheck::Item;
  const std::string ch = c.channel >= 0 ? std::string(kChannelNames[c.channel]) + " " : std::string();
  switch (c.which) {
    case Item::Ts: return "Ts = " + num(c.value) + " s is invalid: must be finite and > 0 s";
    case Item::Position: return "the accelerometer position acc_x, acc_y must be finite [m], got " + num(c.value);
    case Item::Rate:
      return ch + "rate = " + num(c.value) + " Hz is invalid: must be the tick rate 1/Ts divided by a whole number >= 1";
    case Item::Noise: return ch + "noise_density = " + num(c.value) + " is invalid: must be finite and >= 0";
    case Item::Bias: return ch + "bias = " + num(c.value) + " is invalid: must be finite";
    case Item::BiasWalk: return ch + "bias_walk = " + num(c.value) + " is invalid: must be finite and >= 0";
    case Item::Quantum: return ch + "quantum = " + num(c.value) + " is invalid: must be finite and >= 0";
    case Item::Latency:
      return ch + "latency = " + num(c.value) + " is invalid: must be in [0, " + std::to_string(kMaxSensorLatency) + "] samples";
    case Item::Dropout: return ch + "dropout = " + num(c.value) + " is invalid: must be in [0, 1)";
    case Item::None: break;
  }
  return status_message(c.status);
}

struct PySensors {
  Sensors<> s;
};

PySensors* make_sensors(const py::object& enabled, const py::object& rate, const py::object& noise, const py::object& bias,
                        const py::object& walk, const py::object& quantum, const py::object& latency,
                        const py::object& dropout, double acc_x, double acc_y, double Ts, std::uint64_t seed) {
  // finiteness and bounds are the core's check (it names the channel); only shapes here
  auto arr = [](const py::object& o, const char* name) {
    const Array a = real_array(o, name);
    if (a.ndim() != 1 || a.shape(0) != kNumSensors)
      throw py::value_error(std::string(name) + " must have shape (" + std::to_string(kNumSensors) + ",)");
    return a;
  };
  const Array en = arr(enabled, "enabled"), ra = arr(rate, "rate"), no = arr(noise, "noise_density"),
              bi = arr(bias, "bias"), wa = arr(walk, "bias_walk"), qu = arr(quantum, "quantum"),
              la = arr(latency, "latency"), dr = arr(dropout, "dropout");
  SensorConfig<> cfg;
  for (int i = 0; i < kNumSensors; ++i) {
    SensorSpec<>& s = cfg.spec[i];
    s.enabled = en.data()[i] != 0.0;
    s.rate = ra.data()[i];
    s.noise_density = no.data()[i];
    s.bias = bi.data()[i];
    s.bias_walk = wa.data()[i];
    s.quantum = qu.data()[i];
    const double l = la.data()[i];
    if (!(l >= 0.0 && l <= double(kMaxSensorLatency)) || l != std::floor(l))
      throw py::value_error(std::string(kChannelNames[i]) + " latency = " + num(l) + " is invalid: must be a whole number in [0, " +
                            std::to_string(kMaxSensorLatency) + "] samples");
    s.latency = int(l);
    s.dropout = dr.data()[i];
  }
  cfg.acc_x = acc_x;
  cfg.acc_y = acc_y;
  cfg.Ts = Ts;
  cfg.seed = seed;
  auto* ps = new PySensors();
  SensorCheck chk;
  if (ps->s.init(cfg, &chk) != Status::Ok) {
    delete ps;
    throw py::value_error(sensor_check_message(chk));
  }
  return ps;
}

// n ticks of truth -> measurements (n, 7) (NaN where no sample was delivered) and masks (n,)
py::tuple sample_many(PySensors& ps, const py::object& X, const py::object& Xdot, const py::object& u,
                      const py::object& delta_f, const py::object& delta_r) {
  const Array xa = as_array(X, "x", {-1, 4});
  const py::ssize_t n = xa.shape(0);
  const Array xda = as_array(Xdot, "xdot", {n, 4});
  const Array ua = as_array(u, "u", {n});
  const Array fa = as_array(delta_f, "delta_f", {n});
  const Array ra = as_array(delta_r, "delta_r", {n});
  py::array_t<double> Y({n, py::ssize_t(kNumSensors)});
  py::array_t<std::uint32_t> M(n);
  double* y = Y.mutable_data();
  std::uint32_t* m = M.mutable_data();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (py::ssize_t k = 0; k < n; ++k) {
    SensorTruth<> t;
    for (int j = 0; j < 4; ++j) {
      t.x[j] = xa.data()[4 * k + j];
      t.xdot[j] = xda.data()[4 * k + j];
    }
    t.u = ua.data()[k];
    t.delta_f = fa.data()[k];
    t.delta_r = ra.data()[k];
    double row[kNumSensors];
    for (double& v : row) v = nan;
    std::uint32_t mask = 0;
    const Status s = ps.s.sample(t, row, mask);
    if (s != Status::Ok) raise_status(s, "Sensors.sample at row " + std::to_string(k));
    for (int j = 0; j < kNumSensors; ++j) y[kNumSensors * k + j] = row[j];
    m[k] = mask;
  }
  return py::make_tuple(Y, M);
}

py::dict default_specs() {
  py::array_t<double> en(kNumSensors), ra(kNumSensors), no(kNumSensors), bi(kNumSensors), wa(kNumSensors),
      qu(kNumSensors), la(kNumSensors), dr(kNumSensors);
  for (int i = 0; i < kNumSensors; ++i) {
    const SensorSpec<> s = default_sensor_spec<double>(static_cast<SensorChannel>(i));
    en.mutable_data()[i] = s.enabled ? 1.0 : 0.0;
    ra.mutable_data()[i] = s.rate;
    no.mutable_data()[i] = s.noise_density;
    bi.mutable_data()[i] = s.bias;
    wa.mutable_data()[i] = s.bias_walk;
    qu.mutable_data()[i] = s.quantum;
    la.mutable_data()[i] = s.latency;
    dr.mutable_data()[i] = s.dropout;
  }
  return py::dict(py::arg("enabled") = en, py::arg("rate") = ra, py::arg("noise_density") = no, py::arg("bias") = bi,
                  py::arg("bias_walk") = wa, py::arg("quantum") = qu, py::arg("latency") = la, py::arg("dropout") = dr);
}


// ---- estimator ----------------------------------------------------------------------------------
struct PyEstimator {
  Estimator<> e;
};

std::string estimator_check_message(const EstimatorCheck& c) {
  using Item = EstimatorCheck::Item;
  switch (c.which) {
    case Item::Size: return "estimator sizes invalid: " + num(c.value) + " (states 1.." + std::to_string(kMaxEstimatorStates) +
                            ", measurements 1.." + std::to_string(kMaxEstimatorMeasurements) + ", speeds 1.." +
                            std::to_string(kMaxEstimatorSchedule) + ")";
    case Item::Speed: return "speeds[" + std::to_string(c.index) + "] = " + num(c.value) + " m/s is invalid: speeds must be finite, > 0 and strictly increasing";
    case Item::Matrix: return "the filter matrices at schedule index " + std::to_string(c.index) + " must be finite, S_diag > 0, and a subset's gain zero outside it";
    case Item::Gate: return "gate[" + std::to_string(c.index) + "] = " + num(c.value) + " is invalid: must be > 0";
    case Item::None: break;
  }
  return status_message(c.status);
}

PyEstimator* make_estimator(const py::object& speeds, int n, int m, const py::object& Ad, const py::object& Bd,
                            const py::object& C, const py::object& D, const py::object& K, const py::object& Sinv,
                            const py::object& S_diag, const py::object& gate) {
  if (n < 1 || n > kMaxEstimatorStates) throw py::value_error("n = " + std::to_string(n) + " states is invalid: must be in [1, " + std::to_string(kMaxEstimatorStates) + "]");
  if (m < 1 || m > kMaxEstimatorMeasurements) throw py::value_error("m = " + std::to_string(m) + " measurements is invalid: must be in [1, " + std::to_string(kMaxEstimatorMeasurements) + "]");
  const Array sa = as_array(speeds, "speeds", {-1});
  const py::ssize_t np_ = sa.shape(0);
  if (np_ < 1 || np_ > kMaxEstimatorSchedule)
    throw py::value_error("speeds must hold between 1 and " + std::to_string(kMaxEstimatorSchedule) + " values, got " + std::to_string(np_));
  const py::ssize_t ns = py::ssize_t(1) << m;
  const Array ad = as_array(Ad, "Ad", {np_, n, n}), bd = as_array(Bd, "Bd", {np_, n, 2}), c = as_array(C, "C", {np_, m, n}),
              dd = as_array(D, "D", {np_, m, 2}), k = as_array(K, "K", {np_, ns, n, m}), si = as_array(Sinv, "Sinv", {np_, ns, m, m}),
              sd = as_array(S_diag, "S_diag", {np_, m});
  const Array g = real_array(gate, "gate");  // +inf allowed (no gate); the core refuses NaN and <= 0
  if (g.ndim() != 1 || g.shape(0) != kMaxEstimatorMeasurements)
    throw py::value_error("gate must have shape (" + std::to_string(kMaxEstimatorMeasurements) + ",)");
  auto pts = std::make_unique<EstimatorPoint<>[]>(static_cast<std::size_t>(np_));
  for (py::ssize_t i = 0; i < np_; ++i) {
    EstimatorPoint<>& q = pts[static_cast<std::size_t>(i)];
    q.u = sa.data()[i];
    for (int r = 0; r < n; ++r) {
      for (int j = 0; j < n; ++j) q.Ad(r, j) = ad.data()[(i * n + r) * n + j];
      for (int j = 0; j < 2; ++j) q.Bd(r, j) = bd.data()[(i * n + r) * 2 + j];
    }
    for (int r = 0; r < m; ++r) {
      for (int j = 0; j < n; ++j) q.C(r, j) = c.data()[(i * m + r) * n + j];
      for (int j = 0; j < 2; ++j) q.D(r, j) = dd.data()[(i * m + r) * 2 + j];
      q.S_diag[r] = sd.data()[i * m + r];
    }
    for (py::ssize_t s = 1; s < ns; ++s) {
      for (int r = 0; r < n; ++r)
        for (int j = 0; j < m; ++j) q.K[s](r, j) = k.data()[((i * ns + s) * n + r) * m + j];
      for (int r = 0; r < m; ++r)
        for (int j = 0; j < m; ++j) q.Sinv[s](r, j) = si.data()[((i * ns + s) * m + r) * m + j];
    }
  }
  EstimatorOptions<> opt;
  for (int j = 0; j < kMaxEstimatorMeasurements; ++j) opt.gate[j] = g.data()[j];
  auto pe = std::make_unique<PyEstimator>();
  EstimatorCheck chk;
  if (pe->e.init(pts.get(), int(np_), n, m, opt, &chk) != Status::Ok) throw py::value_error(estimator_check_message(chk));
  return pe.release();
}

// N ticks: Y (N, m) (NaN allowed), valid (N,), d (N, 2), u (N,) -> X (N, n), status (N,), rejected (N,)
py::tuple estimator_run(PyEstimator& pe, const py::object& Y, const py::object& valid, const py::object& d, const py::object& u) {
  const int n = pe.e.states(), m = pe.e.measurements();
  const Array ya = real_array(Y, "y");
  if (ya.ndim() != 2 || ya.shape(1) != m) throw py::value_error("y must have shape (N, " + std::to_string(m) + ")");
  const py::ssize_t N = ya.shape(0);
  const Array va = as_array(valid, "valid", {N});
  const Array da = real_array(d, "d");
  if (da.ndim() != 2 || da.shape(0) != N || da.shape(1) != 2) throw py::value_error("d must have shape (N, 2)");
  const Array ua = real_array(u, "u");
  if (ua.ndim() != 1 || ua.shape(0) != N) throw py::value_error("u must have shape (N,)");
  py::array_t<double> X({N, py::ssize_t(n)});
  py::array_t<std::int32_t> S(N);
  py::array_t<std::uint32_t> R(N);
  double* x = X.mutable_data();
  for (py::ssize_t k = 0; k < N; ++k) {
    const double v = va.data()[k];
    if (!(v >= 0.0 && v < 16.0) || v != std::floor(v)) throw py::value_error("valid[" + std::to_string(k) + "] must be a mask in [0, 16)");
    double xh[kMaxEstimatorStates];
    for (int j = 0; j < n; ++j) xh[j] = pe.e.state()[j];
    std::uint32_t rej = 0;
    const Status s = pe.e.update(ya.data() + k * m, static_cast<std::uint32_t>(v), da.data() + 2 * k, ua.data()[k], xh, &rej);
    for (int j = 0; j < n; ++j) x[k * n + j] = xh[j];
    S.mutable_data()[k] = static_cast<std::int32_t>(s);
    R.mutable_data()[k] = rej;
  }
  return py::make_tuple(X, S, R);
}


// The closed loop on measurements: fresh copies of the sensors and the estimator (the Python
// objects are not advanced), a controller built from the gain arrays.
py::dict closed_loop_estimated_py(const Params<>& p, double u, const PySensors& ps, const PyEstimator& pe,
                                  const py::object& meas, const py::object& speeds, const py::object& Kx,
                                  const py::object& Kref, const py::object& Kff, double max_angle, double max_rate,
                                  const py::object& x0, double dt, int ratio, const py::object& delta_f,
                                  const std::string& model, double tau, double act_max_angle, double act_max_rate,
                                  int latency) {
  const State<> xs = as_state(x0, "x0");
  const Array da = as_array(delta_f, "delta_f", {-1});
  const py::ssize_t n = da.shape(0);
  if (n < 1) throw py::value_error("delta_f must hold at least 1 sample");
  if (!std::isfinite(dt) || !(dt > 0.0)) throw py::value_error("dt = " + num(dt) + " s is invalid: must be > 0 s");
  if (ratio < 1) throw py::value_error("ratio = " + std::to_string(ratio) + " is invalid: must be >= 1 (Ts = ratio dt)");
  const Array ma = as_array(meas, "meas", {pe.e.measurements()});
  int mi[kMaxEstimatorMeasurements] = {};
  for (int i = 0; i < pe.e.measurements(); ++i) mi[i] = int(ma.data()[i]);
  auto ctl = std::make_unique<Controller<>>();
  init_controller(*ctl, p, speeds, Kx, Kref, Kff, ControllerLimits<>{ratio * dt, max_angle, max_rate});
  ClosedLoopOptions<> opt;
  opt.actuator.tau = tau;
  opt.actuator.max_angle = act_max_angle;
  opt.actuator.max_rate = act_max_rate;
  opt.latency = latency;
  if (validate(opt.actuator) != Status::Ok) throw py::value_error("actuator tau, max_angle or max_rate is invalid");
  if (latency < 0 || latency > kMaxLatency) throw py::value_error("latency = " + std::to_string(latency) + " is invalid");
  auto sens = std::make_unique<Sensors<>>(ps.s);
  sens->reset();
  auto est = std::make_unique<Estimator<>>(pe.e);
  est->reset();
  py::array_t<double> X({n, py::ssize_t(4)}), XH({n, py::ssize_t(4)}), Y({n, py::ssize_t(kNumSensors)}), DR(n), DA(n);
  py::array_t<std::uint32_t> V(n);
  py::array_t<std::int32_t> CS(n), ES(n);
  ClosedLoopResult r = with_model(model_kind(model), p, u, [&](const auto& m) {
    double* xo = X.mutable_data();
    double* xho = XH.mutable_data();
    double* yo = Y.mutable_data();
    std::uint32_t* vo = V.mutable_data();
    double* dro = DR.mutable_data();
    double* dao = DA.mutable_data();
    std::int32_t* cso = CS.mutable_data();
    std::int32_t* eso = ES.mutable_data();
    const double* df = da.data();
    py::gil_scoped_release nogil;
    return simulate_closed_loop_estimated(m, *ctl, *sens, *est, mi, xs, dt, ratio, static_cast<std::size_t>(n), df, xo, xho,
                                          yo, vo, dro, cso, eso, dao, opt);
  });
  if (r.rows == 0 && r.plant_status != Status::Ok) raise_status(r.plant_status, "simulate_closed_loop_estimated");
  py::dict out = first_rows(r.rows, {{"x", X}, {"x_hat", XH}, {"y", Y}, {"valid", V}, {"delta_r", DR},
                                     {"delta_r_applied", DA}, {"tick_status", CS}, {"estimator_status", ES}});
  put_loop_summary(out, r);
  return out;
}

}  // namespace

void bind_estimation(py::module_& m) {
  py::list names;
  for (const char* n : kChannelNames) names.append(n);
  m.attr("SENSOR_NAMES") = py::tuple(names);
  m.attr("MAX_SENSOR_LATENCY") = kMaxSensorLatency;
  m.def("default_sensor_specs", &default_specs, "The default error model of every channel (C++ default_sensor_spec).");
  py::class_<PySensors>(m, "SensorsCore", "The C++ sensor models (see hitchdyn.estimation.Sensors).")
      .def(py::init(&make_sensors), py::arg("enabled"), py::arg("rate"), py::arg("noise_density"), py::arg("bias"),
           py::arg("bias_walk"), py::arg("quantum"), py::arg("latency"), py::arg("dropout"), py::arg("acc_x"),
           py::arg("acc_y"), py::arg("Ts"), py::arg("seed"))
      .def("sample_many", &sample_many, py::arg("x"), py::arg("xdot"), py::arg("u"), py::arg("delta_f"), py::arg("delta_r"))
      .def("reset", [](PySensors& ps) { ps.s.reset(); })
      .def("bias", [](const PySensors& ps) {
        py::array_t<double> b(kNumSensors);
        for (int i = 0; i < kNumSensors; ++i) b.mutable_data()[i] = ps.s.bias(i);
        return b;
      })
      .def("dividers", [](const PySensors& ps) {
        py::array_t<int> d(kNumSensors);
        for (int i = 0; i < kNumSensors; ++i) d.mutable_data()[i] = ps.s.divider(i);
        return d;
      });

  m.attr("MAX_ESTIMATOR_STATES") = kMaxEstimatorStates;
  m.attr("MAX_ESTIMATOR_MEASUREMENTS") = kMaxEstimatorMeasurements;
  m.attr("MAX_ESTIMATOR_SCHEDULE") = kMaxEstimatorSchedule;
  {
    EstimatorOptions<> o;
    py::list g;
    for (double v : o.gate) g.append(v);
    m.attr("ESTIMATOR_GATE") = py::tuple(g);
  }
  py::class_<PyEstimator>(m, "EstimatorCore", "The C++ real-time estimator (see hitchdyn.estimation.Estimator).")
      .def(py::init(&make_estimator), py::arg("speeds"), py::arg("n"), py::arg("m"), py::arg("Ad"), py::arg("Bd"), py::arg("C"),
           py::arg("D"), py::arg("K"), py::arg("Sinv"), py::arg("S_diag"), py::arg("gate"))
      .def("run", &estimator_run, py::arg("y"), py::arg("valid"), py::arg("d"), py::arg("u"))
      .def("reset", [](PyEstimator& pe) { pe.e.reset(); })
      .def("reset_to", [](PyEstimator& pe, const py::object& x0) {
        const Array a = as_array(x0, "x0", {pe.e.states()});
        if (pe.e.reset(a.data()) != Status::Ok) throw py::value_error("x0 must be finite");
      }, py::arg("x0"))
      .def_property_readonly("state", [](const PyEstimator& pe) {
        py::array_t<double> x(pe.e.states());
        for (int j = 0; j < pe.e.states(); ++j) x.mutable_data()[j] = pe.e.state()[j];
        return x;
      })
      .def_property_readonly("nis", [](const PyEstimator& pe) { return pe.e.nis(); })
      .def_property_readonly("sizeof", [](const PyEstimator&) { return sizeof(Estimator<>); });
  m.def("simulate_closed_loop_estimated", &closed_loop_estimated_py, py::arg("params"), py::arg("u"), py::arg("sensors"),
        py::arg("estimator"), py::arg("meas"), py::arg("speeds"), py::arg("Kx"), py::arg("Kref"), py::arg("Kff"),
        py::arg("max_angle"), py::arg("max_rate"), py::arg("x0"), py::arg("dt"), py::arg("ratio"), py::arg("delta_f"),
        py::arg("model") = "nonlinear", py::arg("tau") = kActuatorTau, py::arg("actuator_max_angle") = kActuatorMaxAngle,
        py::arg("actuator_max_rate") = kActuatorMaxRate, py::arg("latency") = 0,
        "Closed loop on measurements: plant -> sensors -> estimator -> controller -> actuator; GIL released.");
}
