// Bindings: the batched closed loop (cases.hpp): N independent cases on C++ threads, GIL released,
// into caller-owned arrays.
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>

#include <hitchdyn/cases.hpp>

#include "common.hpp"
#include "controller_setup.hpp"

namespace py = pybind11;
using namespace hitchdyn;
using namespace hitchdyn::py_bind;

namespace {

constexpr const char* kRunCasesDoc = R"doc(Run N independent closed-loop cases on C++ threads (GIL released).

run_cases(controller, params, u, manoeuvre, road="dry", tyre="saturating", seeds=None, dt=1e-3,
          ratio=10, duration=5.0, threads=0, model="exact", out=None) -> dict

Each case i starts at straight running at rest and runs round(duration / dt) RK4 steps of the
plant at dt [s] with the controller ticking every ratio * dt, from its parameter set params[i], speed
u[i] [m/s], the manoeuvre, the road, the tyre and its seed seeds[i] (docs/manoeuvres.md).

Arguments
---------
controller : ControllerCore or None
    The controller, copied for every case and reset (the design held at its own nominal set); None
    runs the open loop (rear steer 0). Actuator and latency: the closed loop's defaults.
params : float64 array (N, 12)
    One parameter set per row, in the order m1, Iz1, a1, b1, c, m2, Iz2, a2, b2, Cf, Cr, Ct (SI).
u : float64 array (N,)
    Forward speed of each case [m/s].
manoeuvre : "step" | "pulse" | "sine" | "lane_change" | "gust"
road : "dry" | "wet"
    The saturating tyre's road friction: mu = ROAD_FRICTION_DRY or ROAD_FRICTION_WET.
tyre : "linear" | "saturating"
    The exact model's tyre: linear, or Pacejka's magic formula with B C D = the axle's stiffness.
seeds : uint64 array (N,) or None
    Each case's seed (drives its randomness: the gust's onset); None gives 0 for every case.
dt : float
    Plant step [s], > 0.
ratio : int
    Controller sample time Ts = ratio * dt, >= 1; with a controller, ratio * dt must be its Ts.
duration : float
    Run length [s], > 0, at most 1e8 steps.
threads : int
    Threads to use, >= 0; 0 = the hardware's concurrency.
model : "exact" | "nonlinear"
    The plant: the exact planar model, or the paper's nonlinear model (linear tyre only, no gust).
out : dict or None
    Caller-owned output arrays by key (below), each 1-D of length N, C-contiguous, writeable, of the
    key's dtype; they are written in place. A key left out is allocated.

Returns
-------
dict of arrays of length N (out's own arrays where given):
    "status" int32                 hitchdyn.Status of the case: Ok for a run to the end; else why it
                                   was refused (rows 0: InvalidParameter, InvalidSpeed, ...) or stopped
                                   (StepTooLong, HitchAngleLimit, NonFinite, ...).
    "rows" int64                   rows run (the start is row 0).
    "t_stop" float64               time of the last row run [s].
    "peak_hitch_angle" float64     max |theta| [rad].
    "peak_lateral_acceleration"    max |v' + u r| at the car's CG [m/s^2].
    "peak_rear_steer" float64      max |applied rear steer| [rad].
    "hitch_damping" float64        "pulse": damping ratio of the hitch-angle oscillation after the pulse
                                   (logarithmic decrement of successive extrema; NaN with fewer than 2);
                                   NaN for the other manoeuvres.
    "max_path_error" float64       "lane_change": max lateral distance of the car's CG from the path [m];
                                   NaN otherwise.
Metrics are over the rows run; NaN when no row was run. A bad case (a parameter set that fails
validation, a speed below MIN_SPEED) gets its status and does not stop the others. The results do not
depend on threads (nor on how the cases are split between calls).

Raises hitchdyn.ParameterError naming the argument and its bound for a bad argument.)doc";

[[noreturn]] void bad_arg(const std::string& field, const py::object& value, const std::string& bound) {
  raise_parameter_error(field + " = " + std::string(py::repr(value)) + " is invalid: must be " + bound, field, value, bound);
}

Manoeuvre manoeuvre_arg(const std::string& s) {
  if (s == "step") return Manoeuvre::Step;
  if (s == "pulse") return Manoeuvre::Pulse;
  if (s == "sine") return Manoeuvre::Sine;
  if (s == "lane_change") return Manoeuvre::LaneChange;
  if (s == "gust") return Manoeuvre::Gust;
  bad_arg("manoeuvre", py::str(s), "one of 'step', 'pulse', 'sine', 'lane_change', 'gust'");
}

Road road_arg(const std::string& s) {
  if (s == "dry") return Road::Dry;
  if (s == "wet") return Road::Wet;
  bad_arg("road", py::str(s), "one of 'dry', 'wet'");
}

TyreKind tyre_arg(const std::string& s) {
  if (s == "linear") return TyreKind::Linear;
  if (s == "saturating") return TyreKind::Saturating;
  bad_arg("tyre", py::str(s), "one of 'linear', 'saturating'");
}

ModelKind case_model_arg(const std::string& s) {
  if (s == "exact") return ModelKind::Exact;
  if (s == "nonlinear") return ModelKind::Nonlinear;
  bad_arg("model", py::str(s), "one of 'exact', 'nonlinear'");
}

// The seeds as uint64: an integer array of shape (N,), no negative entry.
py::array_t<std::uint64_t> seeds_arg(const py::object& obj, py::ssize_t n) {
  py::array_t<std::uint64_t> out(n);
  std::uint64_t* o = out.mutable_data();
  if (obj.is_none()) {
    for (py::ssize_t i = 0; i < n; ++i) o[i] = 0;
    return out;
  }
  const py::array raw = py::array::ensure(obj);
  if (!raw || (raw.dtype().kind() != 'u' && raw.dtype().kind() != 'i'))
    raise_parameter_error("seeds must be an array of unsigned integers (uint64) or None", "seeds", obj, "integers >= 0");
  if (raw.ndim() != 1 || raw.shape(0) != n)
    raise_parameter_error("seeds must have shape (" + std::to_string(n) + ",)", "seeds", obj, "shape (N,)");
  if (raw.dtype().kind() == 'i') {
    const auto s = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>::ensure(raw);
    for (py::ssize_t i = 0; i < n; ++i) {
      if (s.data()[i] < 0)
        raise_parameter_error("seeds[" + std::to_string(i) + "] = " + std::to_string(s.data()[i]) + " is invalid: must be >= 0",
                              "seeds", py::int_(s.data()[i]), ">= 0");
      o[i] = static_cast<std::uint64_t>(s.data()[i]);
    }
  } else {
    const auto s = py::array_t<std::uint64_t, py::array::c_style | py::array::forcecast>::ensure(raw);
    for (py::ssize_t i = 0; i < n; ++i) o[i] = s.data()[i];
  }
  return out;
}

// out[key]: the caller's array if given (1-D, length n, dtype T, C-contiguous, writeable), else a new one.
template <typename T>
py::array_t<T> out_array(const py::dict& out, const char* key, py::ssize_t n, const char* dtype_name) {
  if (out.contains(key)) {
    const py::object obj = out[key];
    const std::string field = std::string("out['") + key + "']";
    if (!py::isinstance<py::array>(obj))
      raise_parameter_error(field + " must be a numpy array", field, obj, std::string("a ") + dtype_name + " array of shape (N,)");
    const py::array a = py::reinterpret_borrow<py::array>(obj);
    if (!a.dtype().is(py::dtype::of<T>()))
      raise_parameter_error(field + " must have dtype " + dtype_name + ", got " + std::string(py::str(a.dtype())), field, obj,
                            std::string("dtype ") + dtype_name);
    if (a.ndim() != 1 || a.shape(0) != n)
      raise_parameter_error(field + " must have shape (" + std::to_string(n) + ",)", field, obj, "shape (N,)");
    if (!(a.flags() & py::array::c_style) || !a.writeable())
      raise_parameter_error(field + " must be C-contiguous and writeable", field, obj, "C-contiguous and writeable");
    return py::reinterpret_borrow<py::array_t<T>>(obj);
  }
  return py::array_t<T>(n);
}

py::dict run_cases_py(const py::object& controller, const py::object& params, const py::object& u, const std::string& manoeuvre,
                      const std::string& road, const std::string& tyre, const py::object& seeds, double dt, int ratio,
                      double duration, int threads, const std::string& model, const py::object& out) {
  const Manoeuvre mv = manoeuvre_arg(manoeuvre);
  const Road rd = road_arg(road);
  const TyreKind ty = tyre_arg(tyre);
  const ModelKind mk = case_model_arg(model);
  if (mk == ModelKind::Nonlinear && ty == TyreKind::Saturating)
    bad_arg("tyre", py::str(tyre), "'linear' with model='nonlinear' (the saturating tyre is the exact model's)");
  if (mk == ModelKind::Nonlinear && mv == Manoeuvre::Gust)
    bad_arg("manoeuvre", py::str(manoeuvre), "other than 'gust' with model='nonlinear' (its side force acts in the exact model)");
  if (!std::isfinite(dt) || !(dt > 0.0)) bad_arg("dt", py::float_(dt), "finite and > 0 s");
  if (ratio < 1) bad_arg("ratio", py::int_(ratio), ">= 1 (Ts = ratio dt)");
  if (!std::isfinite(duration) || !(duration > 0.0)) bad_arg("duration", py::float_(duration), "finite and > 0 s");
  if (!(duration / dt <= kMaxCaseSteps)) bad_arg("duration", py::float_(duration), "at most 1e8 steps of dt (duration / dt <= 1e8)");
  if (threads < 0) bad_arg("threads", py::int_(threads), ">= 0 (0: the hardware's concurrency)");
  Controller<> ctl;
  const bool closed = !controller.is_none();
  if (closed) {
    if (!py::isinstance<PyController>(controller))
      raise_parameter_error("controller must be a ControllerCore or None", "controller", controller, "a ControllerCore or None");
    const PyController& pc = controller.cast<const PyController&>();
    std::lock_guard<std::mutex> lk(pc.mu);  // a short copy with the GIL held: see PyController
    ctl = pc.c;
  }
  if (closed && !controller_matches(ctl, CaseConfig<>{dt, ratio, duration, {}}))
    raise_parameter_error("ratio = " + std::to_string(ratio) + " is invalid: the controller's sample time Ts = " + num(ctl.limits().Ts) +
                              " s must be ratio * dt = " + num(ratio * dt) + " s",
                          "ratio", py::int_(ratio), "ratio * dt = the controller's Ts");
  const Array pa = shaped_array(params, "params", {-1, 12});
  const py::ssize_t n = pa.shape(0);
  const Array ua = shaped_array(u, "u", {n});
  const py::array_t<std::uint64_t> sa = seeds_arg(seeds, n);
  py::dict res;
  if (!out.is_none() && !py::isinstance<py::dict>(out))
    raise_parameter_error("out must be a dict of arrays or None", "out", out, "a dict or None");
  const py::dict od = out.is_none() ? py::dict() : py::reinterpret_borrow<py::dict>(out);
  auto st = out_array<std::int32_t>(od, "status", n, "int32");
  auto rows = out_array<std::int64_t>(od, "rows", n, "int64");
  auto ts = out_array<double>(od, "t_stop", n, "float64");
  auto pth = out_array<double>(od, "peak_hitch_angle", n, "float64");
  auto pay = out_array<double>(od, "peak_lateral_acceleration", n, "float64");
  auto pdr = out_array<double>(od, "peak_rear_steer", n, "float64");
  auto hd = out_array<double>(od, "hitch_damping", n, "float64");
  auto pe = out_array<double>(od, "max_path_error", n, "float64");
  CaseConfig<> cfg;
  cfg.dt = dt;
  cfg.ratio = ratio;
  cfg.duration = duration;
  {
    const double* P = pa.data();
    const double* U = ua.data();
    const std::uint64_t* S = sa.data();
    std::int32_t* o_st = st.mutable_data();
    std::int64_t* o_rows = rows.mutable_data();
    double* o_ts = ts.mutable_data();
    double* o_th = pth.mutable_data();
    double* o_ay = pay.mutable_data();
    double* o_dr = pdr.mutable_data();
    double* o_hd = hd.mutable_data();
    double* o_pe = pe.mutable_data();
    py::gil_scoped_release nogil;
    run_cases<double>(
        static_cast<std::size_t>(n),
        [&](std::size_t i, CaseSpec<>& c) noexcept {
          const double* r = P + 12 * i;
          c.p = Params<>{r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11]};
          c.u = U[i];
          c.manoeuvre = mv;
          c.road = rd;
          c.tyre = ty;
          c.seed = S[i];
        },
        [&](std::size_t i, const CaseResult& r) noexcept {
          o_st[i] = static_cast<std::int32_t>(r.status);
          o_rows[i] = r.rows;
          o_ts[i] = r.t_stop;
          o_th[i] = r.peak_hitch_angle;
          o_ay[i] = r.peak_lateral_acceleration;
          o_dr[i] = r.peak_rear_steer;
          o_hd[i] = r.hitch_damping;
          o_pe[i] = r.max_path_error;
        },
        cfg, closed ? &ctl : nullptr, mk, threads, 0);
  }
  res["status"] = st;
  res["rows"] = rows;
  res["t_stop"] = ts;
  res["peak_hitch_angle"] = pth;
  res["peak_lateral_acceleration"] = pay;
  res["peak_rear_steer"] = pdr;
  res["hitch_damping"] = hd;
  res["max_path_error"] = pe;
  return res;
}

}  // namespace

void bind_cases(py::module_& m) {
  m.def("run_cases", &run_cases_py, py::arg("controller"), py::arg("params"), py::arg("u"), py::arg("manoeuvre"),
        py::arg("road") = "dry", py::arg("tyre") = "saturating", py::arg("seeds") = py::none(), py::arg("dt") = 1e-3,
        py::arg("ratio") = 10, py::arg("duration") = 5.0, py::arg("threads") = 0, py::arg("model") = "exact",
        py::arg("out") = py::none(), kRunCasesDoc);
  m.attr("ROAD_FRICTION_DRY") = kMuDry;
  m.attr("ROAD_FRICTION_WET") = kMuWet;
  m.attr("MAGIC_FORMULA_C") = kMagicC;
  m.attr("MAGIC_FORMULA_E") = kMagicE;
}
